"""compare.sh as the README shows it: without --out, a new results/<time>/ per comparison."""
import re
import subprocess

from rclpy.serialization import serialize_message

from contibot_bag.bag import BagWriter
from contibot_common.conversions import forces_msg, joint_state_msg, reference_msg, time_to_msg
from contibot_control.closed_loop import simulate
from contibot_control.reference import Reference
from contibot_control.registry import build, defaults
from graph import ROOT

STAMP = re.compile(r"^\d{8}-\d{6}(-\d+)?$")     # run.sh's results/<date +%Y%m%d-%H%M%S>


def offline_bag(folder) -> None:
    """A 4 s PD run of the offline loop, written as the recorder writes a lockstep bag
    (with run.sh's custom_data)."""
    reference = Reference()
    trace = simulate(build("pd", defaults("pd")), reference, duration=4.0)
    writer = BagWriter(folder, custom_data={"controller": "pd", "disturbance_level": "0.0",
                                            "disturbance_mode": "additive", "seed": "1", "mode": "lockstep"})
    for topic, kind in (("/joint_states", "sensor_msgs/msg/JointState"),
                        ("/reference", "contibot_msgs/msg/Reference"),
                        ("/actuator_forces", "contibot_msgs/msg/ActuatorForces")):
        writer.add_topic(topic, kind, "")
    for k, t in enumerate(trace.t):
        sample = reference.sample(float(t))
        stamp = int(round(t * 1e9))
        for topic, msg in (("/joint_states", joint_state_msg(t, trace.q[k], trace.q_dot[k], [0.0] * 6)),
                           ("/reference", reference_msg(t, sample.q_ref, sample.q_ref_dot, sample.q_ref_ddot)),
                           ("/actuator_forces", forces_msg(trace.u[k], time_to_msg(t)))):
            writer.write(topic, serialize_message(msg), stamp, stamp)
    writer.close()


def test_compare_sh_without_out_writes_a_new_timestamped_folder(tmp_path):
    offline_bag(tmp_path / "bag")
    root = tmp_path / "results"
    made = []
    for _ in range(2):     # two comparisons, maybe within one second: two folders
        done = subprocess.run([str(ROOT / "scripts" / "compare.sh"), "--results-root", str(root),
                               str(tmp_path / "bag")], capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr
        last = done.stdout.strip().splitlines()[-1]
        assert last.startswith("compare: results in "), done.stdout
        made.append(last.removeprefix("compare: results in "))
    folders = sorted(p for p in root.iterdir())
    assert [str(p) for p in folders] == sorted(made)
    for folder in folders:
        assert folder.is_dir() and STAMP.match(folder.name), folder.name
        assert (folder / "report.md").is_file() and (folder / "metrics.json").is_file()
        assert len(list(folder.glob("*.png"))) >= 4

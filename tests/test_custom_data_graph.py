"""A recorded lockstep run carries what it was started with in metadata.yaml custom_data,
and the comparison reads the run from it (no run.yaml)."""
import json
import subprocess

from contibot_bag.bag import read_metadata
from graph import ROOT


def test_launch_records_custom_data_and_compare_reads_it(tmp_path):
    bag = tmp_path / "bag"
    done = subprocess.run([str(ROOT / "scripts" / "launch.sh"), "--mode", "lockstep", "--controller", "pd_fsmc",
                           "--disturbance", "0.4", "--seed", "3", "--sim-duration", "2.2", "--record", str(bag),
                           "--logs", str(tmp_path / "logs"), "--ready-timeout", "180",
                           "--custom-data", "controller=pd_fsmc", "--custom-data", "disturbance_level=0.4",
                           "--custom-data", "seed=3", "--custom-data", 'note=a "quoted", {braced} text'],
                          capture_output=True, text=True, timeout=400)
    assert done.returncode == 0, done.stdout + done.stderr
    meta = read_metadata(bag / "metadata.yaml")
    custom = meta["custom_data"]
    # Lockstep: recorded on the plant's /clock (--record-time sim by default), so the bag's
    # time is robot time: from 0, over the 2.2 s of the run.
    assert meta["starting_time"]["nanoseconds_since_epoch"] == 0, meta["starting_time"]
    assert 2.1e9 <= meta["duration"]["nanoseconds"] <= 2.3e9, meta["duration"]
    assert custom == {"controller": "pd_fsmc", "disturbance_level": "0.4", "seed": "3",
                      "note": 'a "quoted", {braced} text'}
    out = tmp_path / "out"
    done = subprocess.run([str(ROOT / "scripts" / "compare.sh"), "--out", str(out), str(bag)],   # as the README
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    case = json.loads((out / "metrics.json").read_text())[0]
    assert (case["controller"], case["disturbance"], case["seed"]) == ("pd_fsmc", 0.4, 3.0)


def test_custom_data_without_record_is_refused():
    done = subprocess.run([str(ROOT / "scripts" / "launch.sh"), "--custom-data", "a=b"],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and "--custom-data needs --record" in done.stderr, done.stderr
    done = subprocess.run([str(ROOT / "scripts" / "launch.sh"), "--record", "x", "--custom-data", "novalue"],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and "KEY=VALUE" in done.stderr, done.stderr
    done = subprocess.run([str(ROOT / "scripts" / "launch.sh"), "--record-time", "sim"],
                          capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and "--record-time needs --record" in done.stderr, done.stderr
    done = subprocess.run([str(ROOT / "scripts" / "launch.sh"), "--record", "x", "--robots", "2",
                           "--record-time", "sim"], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2 and "no plant publishes with --robots > 1" in done.stderr, done.stderr

"""The parameters of contibot_viz's nodes (``arm_markers``, ``foxglove_bridge``), ROS-free.

The one place they are written: the nodes declare them (``ParameterSet``), and
``python -m contibot_bringup.params_doc --write`` writes ``config/<node>.yaml`` and the
README's tables from them.
"""
from __future__ import annotations

from contibot_common.params import Spec
from contibot_model.dynamics import ContinuumParams

MARKERS = [
    Spec("publish_rate", 30.0, "largest marker array rate [Hz]", 0.0, 1000.0, open_lo=True),
    Spec("l", ContinuumParams().l, "actuator spacing drawn [m] (the plant's l)", 0.0, 1.0, open_lo=True),
    Spec("publish_tf", True, "also the module frames on tf (base -> module_1..3, with each marker "
         "array) and world_frame -> base on tf_static", runtime=False),
    Spec("world_frame", "world", "the parent of base on tf_static (the arm's mount): a frame "
         "name (letters, digits, _), not base or module_N", runtime=False),
]

BRIDGE = [
    Spec("host", "127.0.0.1", "address the WebSocket and the panel listen on (not loopback: "
         "needs allow_remote)", runtime=False),
    Spec("port", 8765, "Foxglove WebSocket port (0: any free port, in the log)", 0, 65535,
         runtime=False),
    Spec("allow_remote", False, "allow a host other than loopback (no authentication!)",
         runtime=False),
    Spec("panel", True, "serve the browser panel over HTTP", runtime=False),
    Spec("panel_port", 8080, "panel HTTP port (0: any free port, in the log)", 0, 65535,
         runtime=False),
    Spec("scene_rate", 30.0, "arm scenes and frame transforms per second [Hz]", 0.0, 500.0,
         open_lo=True, runtime=False),
    Spec("topic_rate", 100.0, "most messages per second forwarded per high-rate topic "
         "(joint states, forces, reference, controller states); 0: every one [Hz]",
         0.0, 10000.0, runtime=False),
    Spec("actuator_spacing", ContinuumParams().l, "l of the drawn arm: the plant's l [m]",
         0.0, 1.0, open_lo=True),
    Spec("call_timeout", 2.0, "longest wait for the ROS service a client's request calls [s]",
         0.01, 60.0),
]

NODES: dict[str, list[Spec]] = {"arm_markers": MARKERS, "foxglove_bridge": BRIDGE}

"""The parameters of contibot_bag's nodes (``recorder``, ``player``), ROS-free.

The one place they are written: the nodes declare them (``ParameterSet``), and
``python -m contibot_bringup.params_doc --write`` writes ``config/<node>.yaml`` and the
README's tables from them.
"""
from __future__ import annotations

from contibot_common.params import Spec

RECORDER = [
    Spec("output", "bag", "bag folder to create (must not exist or be empty)", runtime=False),
    Spec("topics", ["all"], "topics to record; 'all' records every topic", runtime=False),
    Spec("namespace", "/", "with 'all': only topics under this namespace (and /clock)", runtime=False),
    Spec("compression", "zstd", "chunk compression", runtime=False, choices=("zstd", "lz4", "none")),
    Spec("chunk_size", 262144, "chunk size [bytes]", 1024, 64 * 1024 * 1024, runtime=False),
    Spec("max_bag_size", 0, "start a new file of the bag beyond this size (0: never) [bytes]",
         0, 2**62, runtime=False),
    Spec("max_bag_duration", 0.0, "start a new file after this much log time (0: never) [s]",
         0.0, 1e9, runtime=False),
    Spec("max_queue_bytes", 256 * 1024 * 1024, "bound on received bytes waiting to be written [bytes]",
         1024, 2**40, runtime=False),
    Spec("depth", 10000, "subscription history depth: messages DDS holds for the recorder while it "
         "is not scheduled (the publishers' own depth bounds reliable re-delivery too)", 1, 1000000,
         runtime=False),
    Spec("take_batch", 1000, "most messages taken from one subscription per callback", 1, 100000,
         runtime=False),
    Spec("take_interval", 0.005, "the receiving thread wakes at most this often and then takes "
         "what every subscription holds (one wake-up for many messages; a log time is up to "
         "this late); 0: each callback takes its own subscription's messages at once [s]",
         0.0, 0.1, runtime=False),
    Spec("writer_thread", True, "write on a thread of its own (false: on the receiving thread, "
         "the old recorder, kept as the bench's baseline)", runtime=False),
    Spec("discovery_period", 0.2, "how often new topics are looked for [s]", 0.01, 10.0, runtime=False),
    Spec("custom_data", "", "JSON or YAML mapping of strings written into metadata.yaml's custom_data "
         "(what the run was started with, as ros2 bag record --custom-data does)", runtime=False),
]

PLAYER = [
    Spec("bag", "", "bag folder (or .mcap file) to play", runtime=False),
    Spec("rate", 1.0, "playback speed factor", 0.01, 100.0, open_lo=True, runtime=False),
    Spec("loop", False, "start again at the end", runtime=False),
    Spec("topics", ["all"], "topics to play; 'all' plays every topic", runtime=False),
    Spec("start_offset", 0.0, "skip this much bag time at the start [s]", 0.0, 1e9, runtime=False),
    Spec("remap", "", "topic renames 'from:=to', comma separated (e.g. "
         "'/joint_states:=/replay/joint_states')", runtime=False),
    Spec("clock_rate", 0.0, "publish /clock from the bag time at this rate (0: off) [Hz]",
         0.0, 1000.0, runtime=False),
    Spec("start_paused", False, "wait for ~/resume before the first message", runtime=False),
    Spec("wait_for_all_acked", 0.0, "after each publish, wait until every reliable subscriber "
         "acknowledged it, at most this long; on expiry warn and go on (0: off) [s]",
         0.0, 3600.0, runtime=False),
    Spec("wait_for_subscribers", 0, "hold the first message until every played topic has this "
         "many subscribers (0: off)", 0, 1000, runtime=False),
]

NODES: dict[str, list[Spec]] = {"recorder": RECORDER, "player": PLAYER}

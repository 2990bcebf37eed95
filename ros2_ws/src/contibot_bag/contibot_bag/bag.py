"""Bags laid out as rosbag2 writes them (MCAP storage), without rclpy: the package's API.

Profile ``ros2``; one ``ros2msg`` schema per type holding the type's .msg text followed by
every message it depends on, each after a line of 80 '=' and ``MSG: pkg/Type`` (the way
rosbag2 concatenates them); ``cdr`` messages; channel metadata ``offered_qos_profiles``
and ``topic_type_hash``; the ``rosbag2`` metadata record; ``metadata.yaml`` beside the file.

Where each part lives, and which library does the work:

- ``schema``: .msg texts and type hashes of the installed types; which types a definition
  depends on comes from rosidl's installed type description.
- ``writer``: BagWriter (mcap's Writer), metadata.yaml, custom_data.
- ``layout``: a bag's files and its checked metadata.yaml.
- ``reading``: iter_records, summarize, read_messages: mcap's reader (``get_summary``,
  ``iter_messages``) and mcap_ros2's decoder.
- ``records``: hand-written, only for what mcap's readers do not do: CRC and structure
  checks before any message is used, files that a killed recorder left without a summary.
- ``recovery``: recover, hand-written (mcap needs an intact summary or stops at damage).
"""
from .errors import RECOVER_HINT, BagError, one_line
from .layout import BagLayout, bag_file, bag_files, bag_layout, read_metadata
from .reading import BagSummary, TopicInfo, iter_records, read_messages, summarize
from .recovery import recover
from .schema import SEPARATOR, msg_text, schema_text, type_description, type_hash
from .writer import BagWriter, TopicStats, parse_custom_data

__all__ = ["RECOVER_HINT", "SEPARATOR", "BagError", "BagLayout", "BagSummary", "BagWriter", "TopicInfo",
           "TopicStats", "bag_file", "bag_files", "bag_layout", "iter_records", "msg_text", "one_line",
           "parse_custom_data", "read_messages", "read_metadata", "recover", "schema_text", "summarize",
           "type_description", "type_hash"]

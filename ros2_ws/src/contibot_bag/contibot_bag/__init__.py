"""Bags in rosbag2's MCAP layout: the format (write, read, check, recover), the recorder and
player nodes, and bag_cli."""

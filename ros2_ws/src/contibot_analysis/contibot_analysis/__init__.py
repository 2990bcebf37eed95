"""Offline analysis of contibot runs: metrics, bag comparison and report, the batched robustness sweep."""

"""Starting and supervising a contibot graph (scripts/launch.sh): every node, readiness, supervision, clean stop."""

"""contibot_sim: the continuum-robot plant, its ROS 2 node and the experiment tooling."""

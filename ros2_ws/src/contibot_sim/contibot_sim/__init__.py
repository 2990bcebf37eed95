"""contibot_sim: the plant node (the model of contibot_model on ROS 2) and the lossy relay."""

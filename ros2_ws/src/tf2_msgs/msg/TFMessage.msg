# The transforms of a tf tree at one or more instants (topics /tf and /tf_static).
geometry_msgs/TransformStamped[] transforms

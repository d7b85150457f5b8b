# The transforms of one /tf or /tf_static message.
geometry_msgs/TransformStamped[] transforms

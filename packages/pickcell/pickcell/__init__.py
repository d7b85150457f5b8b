"""pickcell: ROS 2 nodes of the parcel-picking cell and its command line."""

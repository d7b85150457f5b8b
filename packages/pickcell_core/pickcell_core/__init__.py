"""pickcell_core: the simulated picking cell and its learning, without ROS."""

# Parameters of the expert node (the scripted policy as an actor): none; it reads the
# image size and intrinsics from the camera's camera_info.
/**/expert:
  ros__parameters: {}

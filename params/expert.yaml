# Parameters of the expert node (the scripted policy as an actor).
/**/expert:
  ros__parameters:
    obs_size: 160                           # as the camera's

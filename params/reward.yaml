# Parameters of the reward node (task reward f; the style term comes with learning).
/**/reward:
  ros__parameters:
    lambda1: 1.0                            # weight of f in r_tot (paper: 1)

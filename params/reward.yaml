# Parameters of the reward node (r_tot = lambda1 * f + lambda2 * style).
/**/reward:
  ros__parameters:
    lambda1: 1.0                            # weight of f in r_tot (paper: 1)
    lambda2: 0.0                            # weight of the style term; the trainer sets it (URSfO schedule)
    style_on: all                           # transitions that earn the style term: all, or success (f > 0); the trainer sets it
    use_discriminator: false                # ask the discriminator for the style term (URSfO)
    discriminator_service: /discriminator/score_transitions

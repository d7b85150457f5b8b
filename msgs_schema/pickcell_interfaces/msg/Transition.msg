# One step of experience (s, a, f, s', done) for the learner.
sensor_msgs/Image state       # observation the pick was chosen on (rgb8)
PickPoint action              # the pick
float32 task_reward           # f(s, a)
sensor_msgs/Image next_state  # observation after the attempt (rgb8)
bool done                     # the episode ended with this step
uint32 episode                # episode counter of the cell
uint16 step                   # attempt index within the episode

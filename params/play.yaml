# Parameters of the play node (a recorded episode bag published as its cell did).
/**/play:
  ros__parameters:
    bag: ""                                 # required: the episode bag (rosbag2 folder)
    pace: recorded                          # recorded (the recorded gaps / rate) or consumer (each frame once answered)
    rate: 1.0                               # recorded pace: speed factor
    answer_topic: policy/pick               # consumer pace: the consumer's PickPoint answers
    frame_wait_s: 30.0                      # consumer pace: wait at most this long for an answer, s
    match_wait_s: 10.0                      # wait at most this long for a reader of the colour topic, s
    linger_s: 1.0                           # after the last message, stay this long, s

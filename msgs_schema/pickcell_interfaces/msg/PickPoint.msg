# A pick chosen as a pixel of an observation.
std_msgs/Header header   # stamp and frame_id (camera_color_optical_frame) of the frame it was chosen on
uint16 row               # pixel row in the observation, 0 = top
uint16 col               # pixel column in the observation, 0 = left

# Start and end of an episode of one cell (latched: transient-local QoS).
uint8 STARTED=0
uint8 ENDED=1

std_msgs/Header header  # stamp of the event; frame_id: base_link
uint8 event             # STARTED or ENDED
uint32 episode          # episode counter of this cell
uint32 seed             # the episode's seed
string mode             # "side" or "side_top"
uint16 attempts         # attempts made (0 at STARTED)
uint16 picked           # parcels delivered (0 at STARTED)

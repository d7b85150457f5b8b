# How one pick attempt ended, as the executor reports it.
uint8 SUCCESS=0           # the parcel reached the conveyor
uint8 OUT_OF_WORKSPACE=1  # the point lies outside the safety workspace (refused before any motion)
uint8 NO_CONTACT=2        # the guarded approach touched no parcel
uint8 UNREACHABLE=3       # a waypoint has no inverse-kinematics solution within the joint limits
uint8 DROPPED=4           # the parcel was lost before it reached the conveyor
uint8 TIMEOUT=5           # a motion's step budget was spent
uint8 REJECTED=6          # the goal was refused (bad pixel, stale frame, episode over); nothing moved

uint8 SIDE=0              # pick types
uint8 TOP=1

std_msgs/Header header    # stamp: when the attempt ended; frame_id: base_link
uint32 episode            # episode counter of this cell (increments at every reset)
uint16 step               # attempt index within the episode, from 0
uint32 seed               # the episode's seed
uint16 row                # the pick pixel
uint16 col
builtin_interfaces/Time frame_stamp  # header.stamp of the colour frame the pick was chosen on
geometry_msgs/Point point # the pick point in base_link (m)
uint8 outcome             # one of the outcome constants above
uint8 pick_type           # SIDE or TOP
float32 accuracy_error_m  # distance from the suction point to the gripped face's centre; NaN without a grip
int32 parcel_id           # the gripped parcel, -1 if none
uint16 picked             # parcels delivered so far in this episode
uint16 parcels_left       # parcels still in the world
float32 task_reward       # f = 1 - 2 * accuracy_error_m on success, else 0
uint64 sim_steps          # simulation steps this attempt took
bool done                 # the episode is over after this attempt

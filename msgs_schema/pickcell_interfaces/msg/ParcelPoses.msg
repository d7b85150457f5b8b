# Simulation only (privileged, for the scripted expert): the true pose of every parcel.
std_msgs/Header header          # stamp of the camera frame these poses belong to; frame_id: base_link
int32[] ids                     # parcel ids, as in the segmentation image
geometry_msgs/Pose[] poses      # parcel centre poses in base_link, one per id

"""The camera's topic names, relative to a cell's namespace: a depth-camera driver's.

As realsense-ros and the Orbbec driver name them (colour, and depth aligned to the colour
image, each with its camera_info), so that a real driver's topics take their place by
remapping alone (``--ros-args -r camera/color/image_raw:=/camera/camera/color/image_raw``).
The segmentation image exists only in simulation (the scripted expert's).
"""

COLOR_TOPIC = "camera/color/image_raw"
COLOR_INFO_TOPIC = "camera/color/camera_info"
DEPTH_TOPIC = "camera/aligned_depth_to_color/image_raw"
DEPTH_INFO_TOPIC = "camera/aligned_depth_to_color/camera_info"
SEGMENTATION_TOPIC = "camera/segmentation/image_raw"

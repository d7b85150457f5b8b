"""Recorded data: rosbag2 directories of observations and demonstrations."""

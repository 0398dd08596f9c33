"""rosbag2 files (MCAP and sqlite3) read and written without a ROS install, through ``rosbags``."""

"""rosbag2 bags through the rosbags library: our message types, a splitting writer (no rclpy)."""

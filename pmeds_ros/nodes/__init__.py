"""One thin rclpy node per executable: parameters, topics, timers, conversions."""

"""Motor-controller CAN protocol codec and bus handling (python-can, no rclpy)."""

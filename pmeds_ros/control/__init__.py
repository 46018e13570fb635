"""Supervisor logic: modes, rpm allocation, speed and heave controllers (no rclpy)."""

"""The car over the plate: rigid-body dynamics, motors, height sensors and contact (no rclpy)."""

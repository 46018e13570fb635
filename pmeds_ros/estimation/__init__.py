"""Air-gap and chassis-attitude estimation from four height sensors (no rclpy)."""

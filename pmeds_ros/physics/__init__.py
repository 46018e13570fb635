"""EDW force models, car rigid-body dynamics, motor and sensor models (numpy/scipy, no rclpy)."""

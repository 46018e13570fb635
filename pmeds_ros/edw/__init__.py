"""The electrodynamic wheel's force laws and maps: lift, thrust and power of one EDW (no rclpy)."""

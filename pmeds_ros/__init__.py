"""pmeds_ros: ROS 2 software for the permanent-magnet electrodynamic-wheel maglev car."""

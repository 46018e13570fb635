"""Live view: the graph served to the Foxglove app, and the car drawn as a 3D scene (no rclpy).

- :mod:`pmeds_ros.live.definitions`: a ROS 2 message type's full ``ros2msg`` definition, read
  from the installed ``.msg`` files as ``foxglove_bridge`` does.
- :mod:`pmeds_ros.live.cdr`: CDR encoding and decoding through rosbags (scene, Twist, services).
- :mod:`pmeds_ros.live.scene`: the car, its wheels, gaps and plate as MarkerArray + TF.
- :mod:`pmeds_ros.live.channels`: which topics and services the server offers, under which
  names and schemas, and the screening of what a client sends.
- :mod:`pmeds_ros.live.server`: the Foxglove WebSocket server around them.
"""

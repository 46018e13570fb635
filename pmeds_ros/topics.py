"""The interface contract's topics and their types (DESIGN.md §3), as data (no rclpy).

Names are relative, so a namespace (``--ros-args -r __ns:=/car1``) applies to all of them.
"""

from __future__ import annotations

import importlib

from pmeds_ros.conventions import HEIGHT_TOPICS

CMD_VEL = 'cmd_vel'
WHEEL_RPM_COMMAND = 'wheel_rpm/command'
WHEEL_RPM_MEASURED = 'wheel_rpm/measured'
GAP = 'gap'
ODOM = 'odom'
SUPERVISOR_STATUS = 'supervisor/status'
GAP_TRUTH = 'sim/gap_truth'
DIAGNOSTICS = 'diagnostics'
CLOCK = 'clock'
JOINT_STATES = 'joint_states'
#: Lockstep participants' READY and DONE to physics_sim (pmeds_msgs/LockstepAck): not part of
#: the contract's data, the simulation's own handshake (docs/lockstep.md).
LOCKSTEP = 'sim/lockstep'
#: The car drawn as a 3D scene (visualization_msgs/MarkerArray) and its odom -> base_link
#: transform (tf2_msgs/TFMessage): not on DDS, served by ``live_view`` and written into bags by
#: the recorder (pmeds_ros.live.scene).
SCENE = 'scene'
SCENE_TF = 'tf'
LEVITATE_SERVICE = 'supervisor/levitate'
ESTOP_SERVICE = 'supervisor/estop'

#: topic -> ROS type name, for every topic of the contract.
CONTRACT_TOPICS: dict[str, str] = {
    CMD_VEL: 'geometry_msgs/msg/Twist',
    WHEEL_RPM_COMMAND: 'pmeds_msgs/msg/WheelRpm',
    WHEEL_RPM_MEASURED: 'pmeds_msgs/msg/WheelRpm',
    **{topic: 'sensor_msgs/msg/Range' for topic in HEIGHT_TOPICS},
    GAP: 'pmeds_msgs/msg/GapState',
    ODOM: 'nav_msgs/msg/Odometry',
    SUPERVISOR_STATUS: 'pmeds_msgs/msg/SupervisorStatus',
    GAP_TRUTH: 'pmeds_msgs/msg/GapState',
    DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
    CLOCK: 'rosgraph_msgs/msg/Clock',
    JOINT_STATES: 'sensor_msgs/msg/JointState',
}


def message_class(type_name: str) -> type:
    """Import a message class from its ROS name, ``pkg/msg/Name`` or ``pkg/Name``.

    :raises ValueError: for a malformed name or one that cannot be imported.
    """
    parts = type_name.split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or not all(parts):
        raise ValueError(f'not a ROS message type name: {type_name!r}')
    try:
        return getattr(importlib.import_module(f'{parts[0]}.{parts[1]}'), parts[2])
    except (ImportError, AttributeError) as err:
        raise ValueError(f'cannot import message type {type_name!r}: {err}') from err

"""Parameters of the live view and of the scene in bags, as data (no rclpy)."""

from __future__ import annotations

from dataclasses import replace

from pmeds_ros.edw.model import EDW_PARAMS
from pmeds_ros.params import ParamSpec
from pmeds_ros.physics.car_specs import CAR_PARAMS

#: The car's values the scene draws to scale (read from the car params file's ``/**``).
GEOMETRY_KEYS = ('car.wheelbase_m', 'car.track_m', 'edw.outer_radius_m', 'edw.width_m',
                 'plate.width_m', 'plate.thickness_m')
GEOMETRY_PARAMS: tuple[ParamSpec, ...] = tuple(
    s for s in CAR_PARAMS + EDW_PARAMS if s.name in GEOMETRY_KEYS)

#: How the scene is drawn: shared by live_view and the recorder, so a bag shows what was seen.
SCENE_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec('scene_rate_hz', 10.0, 'rate of the 3D scene (scene, tf), Hz: wall clock in '
              'live_view, the node clock (sim time) in the recorder', 0.5, 60.0,
              read_only=True),
    ParamSpec('gap_magnification', 5.0, 'the scene draws every air gap this many times its '
              'size (heights, pitch and roll; the labels give the true mm)', 1.0, 100.0),
    ParamSpec('spin_scale', 0.01, 'the scene\'s wheels turn at this fraction of their measured '
              'rpm (at the scene\'s rate a wheel drawn at 3500 rpm would only flicker; 1: '
              'true speed)', 0.0, 1.0),
)

LIVE_VIEW_NODE_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec('port', 8765, 'TCP port of the Foxglove WebSocket server (8765: the Foxglove '
              'app\'s default; 0: any free port, logged at start)', 0, 65535, read_only=True),
    ParamSpec('address', '127.0.0.1', 'address the server listens on; 127.0.0.1 serves this '
              'machine only, 0.0.0.0 every network it is on (whoever reaches it sees the car '
              'and, with client_publish, drives it)', read_only=True),
    ParamSpec('client_publish', False, 'let Foxglove clients publish Twists on cmd_vel (the '
              'Teleop panel); off: the server refuses every client publication',
              read_only=True),
    ParamSpec('client_twist_rate_hz', 50.0, 'most client Twists forwarded per second, all '
              'clients together; more are refused and counted', 1.0, 1000.0, read_only=True),
    ParamSpec('service_timeout_s', 5.0, 'wall seconds a service call from a client waits for '
              'the supervisor before it fails', 0.1, 60.0, read_only=True),
    ParamSpec('diagnostics_rate_hz', 1.0, 'diagnostics rate, Hz (wall clock)', 0.1, 10.0,
              read_only=True),
)

LIVE_VIEW_PARAMS = LIVE_VIEW_NODE_PARAMS + SCENE_PARAMS + GEOMETRY_PARAMS

#: The recorder's: whether it writes the scene, and how (with the car's geometry); all fixed
#: while it runs (a bag's scene is drawn one way from start to end).
RECORDER_SCENE_PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec('scene', True, 'write the car\'s 3D scene (scene: MarkerArray, tf) into the bag '
              'from odom, gap, wheel_rpm/measured and supervisor/status, so that Foxglove '
              'shows the car in a recorded run', read_only=True),
) + tuple(replace(s, read_only=True) for s in SCENE_PARAMS) + GEOMETRY_PARAMS

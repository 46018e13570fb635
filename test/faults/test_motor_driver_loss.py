"""motor_driver (virtual CAN bus, emulated VESCs) when its command source dies, and its death.

- The commands stop (the supervisor died): after ``command_timeout_s`` the driver ramps every
  wheel down at ``ramp_down_rpm_per_s`` (a controlled landing, not an instant brake), then brakes;
  ``diagnostics`` says ``ramp_down`` then ``braked`` and counts the timeout.  Here
  ``command_timeout_s`` is 2 s, not the default 0.5 s: a driver held off longer than its timeout
  while commands flow counts a timeout of its own (beside two busy loops one was held off past
  0.5 s and the count came out 2), and the ramp is the same from whichever timeout.
- motor_driver itself killed (SIGKILL) and restarted: it comes back idle (braking), the
  wheels at rest, and follows commands again.  On the car the VESCs' own timeout (0.5-1 s,
  brake current) covers the time the driver is gone; the emulation dies with the process.
"""

from __future__ import annotations

import time

from pmeds_msgs.msg import WheelRpm

from graph_harness import Graph, Observer, rpm_of

HOVER = (-3000.0, -3000.0, 3000.0, 3000.0)
RAMP_DOWN_RPM_PER_S = 1000.0   # motor_driver default
TIMEOUT_S = 2.0                # motor_driver's command_timeout_s here (default 0.5 s)
BUS = 'motor_driver: CAN bus'
MEASURED = 'wheel_rpm/measured'


def _command(obs: Observer, rpm, seconds: float, until=None) -> bool:
    """Publish ``rpm`` at 50 Hz for ``seconds``, or less once ``until()``; return ``until()``."""
    pub = obs.publisher('wheel_rpm/command', WheelRpm)
    end = time.monotonic() + seconds
    while time.monotonic() < end and not (until and until()):
        msg = WheelRpm()
        msg.left_front, msg.right_front, msg.left_rear, msg.right_rear = rpm
        pub.publish(msg)
        obs.spin(0.02)
    return bool(until and until())


def _magnitude(obs: Observer) -> float:
    return max(abs(x) for x in rpm_of(obs.latest(MEASURED)))


def test_command_loss_ramps_down_and_a_restart_comes_back_idle(ros_env, ros_context, tmp_path):
    params = {'motor_driver': {'interface': 'virtual', 'channel': f'loss{id(tmp_path)}',
                               'emulate_controllers': 'true',
                               'command_timeout_s': str(TIMEOUT_S)}}
    with Graph(ros_env, tmp_path, params=params) as g:
        g.start('motor_driver')
        obs = Observer(ros_context)
        try:
            assert obs.spin_until(lambda: BUS in obs.diag, 30.0), g.logs()
            _command(obs, HOVER, 3.0)
            # The emulated VESCs run the firmware's speed PID at the prototype's gains, 60 A
            # and ramp (with the firmware's default gains at 20 A it overshot a step by ~9 %
            # and settled over seconds).
            assert abs(_magnitude(obs) - 3000.0) < 300.0, obs.latest('wheel_rpm/measured')
            at_stop = _magnitude(obs)

            stopped = time.monotonic()          # the command source is gone from here on
            obs.spin(TIMEOUT_S + 1.0)
            halfway = _magnitude(obs)           # ~1 s into the ramp: ~2000 rpm
            assert 1000.0 < halfway < 2800.0, f'{halfway:.0f} rpm: not a ramp'
            # ~TIMEOUT_S + 3 s; the deadline is for a driver that never stops
            assert obs.spin_until(lambda: _magnitude(obs) < 100.0, TIMEOUT_S + 30.0), 'no stop'
            took = time.monotonic() - stopped
            assert took >= TIMEOUT_S + 0.8 * 3000.0 / RAMP_DOWN_RPM_PER_S - 0.5, took
            measured = [max(abs(x) for x in rpm_of(m))
                        for w, _, m in obs.since('wheel_rpm/measured', stopped)]
            assert max(measured) < at_stop + 50.0, 'an rpm rose after the commands stopped'
            # braked by now: its diagnostics come at 1 Hz, and later from a driver held off
            assert obs.spin_until(lambda: obs.diag[BUS].get('driver_mode') == 'braked', 30.0), \
                f'driver_mode {obs.diag[BUS].get("driver_mode")}: {obs.diag[BUS]}'
            timeouts = int(obs.diag[BUS]['command_timeouts'])
            assert timeouts == 1, f'{timeouts} command timeouts: {obs.diag[BUS]}'

            _command(obs, HOVER, 1.0)
            g.kill('motor_driver')
            restarted = time.monotonic()
            g.start('motor_driver')
            assert obs.spin_until(lambda: obs.records['diagnostics'][-1][0] > restarted
                                  and obs.diag.get(BUS, {}).get('driver_mode') == 'idle', 30.0), \
                g.logs()
            assert int(obs.diag[BUS]['commands_accepted']) == 0
            # Until it follows: the restarted driver can take seconds under load to match
            # this publisher (2.6 s once), though it is heard at once; the motors take ~0.5 s.
            follows = _command(obs, HOVER, 15.0,
                               until=lambda: abs(_magnitude(obs) - 3000.0) < 150.0)
            assert follows, f'the restarted driver does not follow: {obs.latest(MEASURED)}'
            assert g.alive('motor_driver'), g.logs()
        finally:
            obs.close()

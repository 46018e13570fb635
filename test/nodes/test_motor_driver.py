"""motor_driver node on a virtual bus with emulated VESCs, in its own rclpy Context."""

import math
import time
import uuid

import can
import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from pmeds_msgs.msg import WheelRpm
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from sensor_msgs.msg import JointState

from pmeds_ros.can import vesc
from pmeds_ros.can.vesc import CanPacket
from pmeds_ros.conventions import JOINT_NAMES, rpm_to_rad_s, WHEELS
from pmeds_ros.nodes.common import COMMAND_QOS
from pmeds_ros.nodes.motor_driver import MotorDriver

HOVER = [-3500.0, -3500.0, 3500.0, 3500.0]


def lifecycle_state(node):
    return node._state_machine.current_state[1]   # rclpy has no public getter in Jazzy


class Rig:
    """The driver plus a probe node that commands it and records what it publishes."""

    def __init__(self, ctx, log, **params):
        # At 20 A (the emulated VESCs' l_current_max is the current_limit) the firmware's
        # default motor (flux linkage 2.45 mWb: 0.51 N m) accelerates the 2.5e-3 kg m^2
        # rotor at 13700 ERPM/s, behind the default ramp of 25000 ERPM/s; at 60 A (the
        # prototype's, and the firmware's own) it follows the ramp.
        amps = {f'wheels.{w}.current_limit': 60.0 for w in WHEELS}
        overrides = {'interface': 'virtual', 'channel': f'md-{uuid.uuid4().hex[:8]}',
                     'emulate_controllers': True, 'can_log': str(log),
                     'command_timeout_s': 0.3, 'ramp_down_rpm_per_s': 10000.0,
                     'diagnostics_rate_hz': 10.0, **amps, **params}
        self.log = log
        self.driver = MotorDriver(context=ctx, parameter_overrides=[
            Parameter(k, value=v) for k, v in overrides.items()])
        self.probe = Node('probe', context=ctx)
        self.command_pub = self.probe.create_publisher(WheelRpm, 'wheel_rpm/command', COMMAND_QOS)
        self.measured, self.joints, self.diagnostics = [], [], []
        self.probe.create_subscription(WheelRpm, 'wheel_rpm/measured', self.measured.append,
                                       COMMAND_QOS)
        self.probe.create_subscription(JointState, 'joint_states', self.joints.append,
                                       COMMAND_QOS)
        self.probe.create_subscription(DiagnosticArray, 'diagnostics', self.diagnostics.append,
                                       COMMAND_QOS)
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.driver)
        self.executor.add_node(self.probe)

    def run(self, seconds, command=None, rate=20.0):
        end = time.monotonic() + seconds
        next_cmd = time.monotonic()
        while time.monotonic() < end:
            if command is not None and time.monotonic() >= next_cmd:
                self.command_pub.publish(WheelRpm(**dict(zip(WHEELS, command))))
                next_cmd += 1.0 / rate
            self.executor.spin_once(timeout_sec=0.005)

    def sent_frames(self):
        """(controller id, packet, value) of every frame the driver sent, from the log."""
        if self.driver.bus is not None:
            self.driver.bus.flush_log()
        out = []
        for line in self.log.read_text().splitlines():
            if line.endswith(' T'):
                ident, data = line.split()[2].split('#')
                f = vesc.decode(can.Message(arbitration_id=int(ident, 16),
                                            data=bytes.fromhex(data)))
                value = getattr(f.payload, 'value', getattr(f.payload, 'sender_id', None))
                out.append((f.controller_id, f.packet, value))
        return out

    def close(self):
        self.executor.shutdown()
        self.driver.destroy_node()
        self.probe.destroy_node()


@pytest.fixture
def rig_factory(ros_context, tmp_path):
    rigs = []

    def make(**params):
        rigs.append(Rig(ros_context, tmp_path / f'can{len(rigs)}.log', **params))
        return rigs[-1]

    yield make
    for rig in rigs:
        rig.close()


def test_command_in_exact_frames_out_and_measured_back(rig_factory):
    rig = rig_factory()
    assert lifecycle_state(rig.driver) == 'active'
    rig.run(2.5, command=HOVER)     # the firmware's ramp: ~1 s, its default PID overshoots
    last = rig.measured[-1]
    np.testing.assert_allclose([getattr(last, w) for w in WHEELS], HOVER, rtol=0.05)
    assert last.header.frame_id == 'base_link'
    joints = rig.joints[-1]
    assert list(joints.name) == list(JOINT_NAMES)
    np.testing.assert_allclose(joints.velocity, [rpm_to_rad_s(getattr(last, w)) for w in WHEELS],
                               rtol=0.02)
    assert len(joints.position) == 4
    log_lines = {line.split(' ', 1)[1] for line in rig.log.read_text().splitlines()}
    channel = rig.driver.values['channel']
    # -3500 rpm x 7 pole pairs = -24500 ERPM, mirrored on the right side (direction -1).
    for frame in ('00000301#FFFFA04C', '00000302#00005FB4', '00000303#00005FB4',
                  '00000304#FFFFA04C', '00001101#FE', '00001104#FE'):
        assert f'{channel} {frame} T' in log_lines
    ok = [s for s in rig.diagnostics[-1].status if s.level == DiagnosticStatus.OK]
    assert len(ok) == 5


def test_timeout_ramps_down_then_brakes(rig_factory):
    rig = rig_factory()
    rig.run(1.0, command=HOVER)
    rig.run(4.0)                       # no commands: 0.3 s timeout, then 10000 rpm/s
    assert rig.driver.core.mode == 'braked' and rig.driver.core.timeouts == 1
    to_lf = [(p, v) for cid, p, v in rig.sent_frames() if cid == 1 and p in
             (CanPacket.SET_RPM, CanPacket.SET_CURRENT_BRAKE)]
    first_rpm = [p for p, _ in to_lf].index(CanPacket.SET_RPM)
    after = to_lf[first_rpm:]
    rpms = [v for p, v in after if p is CanPacket.SET_RPM]
    ramp = [v for v in rpms if v != -24500.0]
    assert len(ramp) >= 5 and all(b > a for a, b in zip(ramp, ramp[1:]))
    last_rpm = max(i for i, (p, _) in enumerate(after) if p is CanPacket.SET_RPM)
    assert {p for p, _ in after[last_rpm + 1:]} == {CanPacket.SET_CURRENT_BRAKE}
    bus = next(s for s in rig.diagnostics[-1].status if s.name.endswith('CAN bus'))
    assert 'braked' in bus.message
    # Brake current 5 A on the emulated bench rotor: ~4 s from ~3000 rpm to rest.
    assert max(abs(getattr(rig.measured[-1], w)) for w in WHEELS) < 200.0


def test_lifecycle_transitions(rig_factory):
    rig = rig_factory(autostart=False)
    driver = rig.driver
    assert lifecycle_state(driver) == 'unconfigured' and driver.bus is None
    driver.trigger_configure()
    assert lifecycle_state(driver) == 'inactive' and driver.bus.is_open
    rig.run(0.3, command=HOVER)         # inactive: commands ignored, nothing commanded
    assert driver.core.commands_accepted == 0
    assert [p for _, p, _ in rig.sent_frames()] == [CanPacket.PING] * 4
    driver.trigger_activate()
    rig.run(0.5, command=HOVER)
    assert lifecycle_state(driver) == 'active' and driver.core.mode == 'running'
    driver.trigger_deactivate()
    assert lifecycle_state(driver) == 'inactive'
    frames = rig.sent_frames()
    assert [p for _, p, _ in frames[-4:]] == [CanPacket.SET_CURRENT_BRAKE] * 4
    rig.run(0.3, command=HOVER)
    assert len(rig.sent_frames()) == len(frames)        # deactivated: silent
    driver.trigger_cleanup()
    assert lifecycle_state(driver) == 'unconfigured' and driver.bus is None
    driver.trigger_configure()
    driver.trigger_activate()
    rig.run(0.3, command=HOVER)
    assert driver.core.mode == 'running'
    driver.trigger_shutdown()
    assert lifecycle_state(driver) == 'finalized' and driver.bus is None


def test_silent_controller_and_refused_commands_in_diagnostics(rig_factory):
    rig = rig_factory(emulate_silent_id=4)
    rig.run(0.6, command=HOVER)
    rig.run(0.3, command=[math.nan, 0.0, 0.0, 0.0])
    assert math.isnan(rig.measured[-1].right_rear)
    statuses = {s.name.split(': ', 1)[1]: s for s in rig.diagnostics[-1].status}
    assert statuses['right_rear (VESC 4)'].level == DiagnosticStatus.ERROR
    assert 'no STATUS' in statuses['right_rear (VESC 4)'].message
    assert statuses['left_front (VESC 1)'].level == DiagnosticStatus.OK
    values = {kv.key: kv.value for kv in statuses['CAN bus'].values}
    assert int(values['refused.nan']) >= 3
    assert statuses['CAN bus'].level == DiagnosticStatus.WARN


def test_emulated_alarms_name_the_wheel_and_measure_it_nan(rig_factory):
    # A controller at 10 V (STATUS_5) and a motor that stops while STATUS continues, set on
    # the emulated VESCs at run time; the firmware's ramp takes ~1 s to 3500 rpm.
    rig = rig_factory(command_timeout_s=1.0)
    rig.run(2.5, command=HOVER)
    assert all(math.isfinite(getattr(rig.measured[-1], w)) for w in WHEELS)
    result = rig.driver.set_parameters([
        Parameter('emulate.v_in_v', value=[24.0, 10.0, 24.0, 24.0]),
        Parameter('emulate.motor_open', value=[False, False, True, False])])
    assert all(r.successful for r in result)
    rig.run(1.0, command=HOVER)
    last = rig.measured[-1]
    assert math.isnan(last.right_front) and math.isfinite(last.left_rear)
    assert abs(last.left_rear) < 3000.0                    # coasting down, still reported
    statuses = {s.name.split(': ', 1)[1]: s for s in rig.diagnostics[-1].status}
    rf, lr = statuses['right_front (VESC 2)'], statuses['left_rear (VESC 3)']
    assert rf.level == DiagnosticStatus.ERROR and 'input voltage 10.0 V below' in rf.message
    assert lr.level == DiagnosticStatus.ERROR and 'commanded 3500 rpm' in lr.message
    assert statuses['left_front (VESC 1)'].level == DiagnosticStatus.OK
    bad = rig.driver.set_parameters([Parameter('emulate.temp_fet_c', value=[30.0, 90.0])])
    assert not bad[0].successful and 'needs 4 values' in bad[0].reason


@pytest.mark.parametrize('params, match', [
    ({'interface': 'socketcan', 'emulate_controllers': True}, 'needs interface:=virtual'),
    ({'wheels.left_front.direction': 0}, 'must be \\+1 or -1'),
    ({'wheels.left_rear.controller_id': 1}, 'shared with another wheel'),
])
def test_bad_configuration_is_refused(ros_context, params, match):
    overrides = [Parameter(k, value=v) for k, v in
                 {'interface': 'virtual', 'channel': 'bad', **params}.items()]
    with pytest.raises(ValueError, match=match):
        MotorDriver(context=ros_context, parameter_overrides=overrides)


def test_a_bus_that_cannot_open_stops_autostart_with_a_clear_error(ros_context):
    overrides = [Parameter('interface', value='no_such_interface'),
                 Parameter('configure_retry_period_s', value=0.0)]
    with pytest.raises(OSError, match='cannot open CAN no_such_interface'):
        MotorDriver(context=ros_context, parameter_overrides=overrides)


def test_autostart_retries_until_the_bus_can_be_opened(rig_factory):
    rig = rig_factory(interface='no_such_interface', emulate_controllers=False,
                      configure_retry_period=0.1)
    rig.run(0.3)
    assert lifecycle_state(rig.driver) == 'unconfigured'
    bus = rig.diagnostics[-1].status[0]
    assert bus.level == DiagnosticStatus.ERROR and 'not configured' in bus.message
    # Refused together: emulated controllers need the virtual bus.
    assert not rig.driver.set_parameters([Parameter('emulate_controllers', value=True)])[0] \
        .successful
    assert rig.driver.set_parameters([Parameter('interface', value='virtual')])[0].successful
    rig.run(0.5, command=HOVER)
    assert lifecycle_state(rig.driver) == 'active' and rig.driver.core.mode == 'running'


def test_hardware_timing_runs_on_the_steady_clock_under_use_sim_time(rig_factory):
    rig = rig_factory(use_sim_time=True)      # nobody publishes clock here
    rig.run(2.0, command=HOVER)               # the firmware's ramp: ~1 s to 3500 rpm
    assert rig.driver.core.commands_accepted > 10
    assert rig.measured and abs(rig.measured[-1].left_front - HOVER[0]) < 0.05 * 3500.0


def test_a_bus_that_goes_bus_off_twice_shows_error_both_times(rig_factory):
    # Nothing else on the bus; each bus-off is restarted at once (restart-ms), long before
    # the next diagnostics (2 Hz): each report after one must still say ERROR.
    from pmeds_ros.can.bus import CAN_ERR_BUSOFF, CAN_ERR_RESTARTED
    rig = rig_factory(emulate_controllers=False, diagnostics_rate_hz=2.0)
    peer = can.Bus(interface='virtual', channel=rig.driver.values['channel'])

    def bus_entries():
        return [s for array in rig.diagnostics for s in array.status
                if s.name.endswith('CAN bus')]
    try:
        rig.run(0.6, command=HOVER)
        for round_ in (1, 2):
            seen = len(bus_entries())
            for err_class in (CAN_ERR_BUSOFF, CAN_ERR_RESTARTED):
                peer.send(can.Message(arbitration_id=err_class, is_error_frame=True,
                                      data=bytes(8)))
            end = time.monotonic() + 5.0
            while len(bus_entries()) < seen + 2 and time.monotonic() < end:
                rig.run(0.05, command=HOVER)
            first, second = bus_entries()[seen:seen + 2]
            values = {kv.key: kv.value for kv in first.values}
            assert first.level == DiagnosticStatus.ERROR, first.message
            assert values['error_class.bus_off'] == str(round_)
            # (seldom a report falls between the two frames: then it saw the bus-off itself)
            assert values['state'] == 'bus_off' or \
                'went bus-off 1 time since the last report' in first.message, first.message
            if values['state'] == 'active':
                assert second.level != DiagnosticStatus.ERROR, second.message  # said once
    finally:
        peer.shutdown()

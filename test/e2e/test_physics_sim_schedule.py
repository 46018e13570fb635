"""physics_sim as a process flies the paper's schedule 4.2, commanded on sim time, in lockstep.

A driver node with ``use_sim_time`` (a process of its own) takes part in the lockstep as the
commander (docs/lockstep.md): it answers each of the sim's clock instants with the schedule's
rpm at that instant (``pmeds_ros.paper.schedules``), stamped with it; the test process records
the commands, odom and measured rpm.  The car must lift off near 600 rpm, hover, and reach the
paper's steady 1.1 m/s (tolerances of issue 4: +-15 %), at real_time_factor 1 (about 20 s of
wall time) with config/prototype.yaml, and as fast as the graph answers (0) started bare: its
defaults are the prototype's.  The same commands replayed offline through
the physics core are the reference that the node must reproduce: in lockstep each command acts
from its own instant, so node and core fly the same flight (to float rounding), whatever the
load of the machine; a failure says whether the node or the physics calibration is off.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

from nav_msgs.msg import Odometry
import numpy as np
from pmeds_msgs.msg import WheelRpm
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from pmeds_ros.nodes.common import LockstepReady
from pmeds_ros.paper.schedules import get_schedule
from pmeds_ros.params import load_params_file
from pmeds_ros.physics.car import CarSim
from rosproc import executable, NodeProcess

REPO = Path(__file__).resolve().parents[2]
CONFIG = REPO / 'config' / 'prototype.yaml'
SCHEDULE = get_schedule('4.2')
DEPTH = 5000   # the whole run: a stalled test process must not lose samples
LIFTOFF_RISE_M = 2e-4
#: The test process's name in the lockstep: physics_sim starts once it is READY.
PARTICIPANT = 'flight_recorder'


def _installed() -> bool:
    """True when physics_sim is in setup.py EXECUTABLES and installed (a stale script left
    in lib/ by an older build is not enough: its entry point would not resolve)."""
    sys.path.insert(0, str(REPO))
    from setup import EXECUTABLES
    try:
        return 'physics_sim' in EXECUTABLES and bool(executable('physics_sim'))
    except FileNotFoundError:
        return False


class SimProcess(NodeProcess):
    """physics_sim as a process: the installed executable, else ``python -m`` on the module."""

    def __init__(self, args: list[str], env: dict) -> None:
        if _installed():
            super().__init__('physics_sim', args, env)
        else:
            self.name = 'physics_sim'
            self.output = ''
            self.proc = subprocess.Popen(
                [sys.executable, '-m', 'pmeds_ros.nodes.physics_sim', *args], env=env,
                cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                start_new_session=True)


#: The commander: a process of its own with use_sim_time that says READY as the lockstep's
#: commander and answers each clock instant with the schedule's rpm at it, stamped with it.
DRIVER = textwrap.dedent('''
    import sys
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from rosgraph_msgs.msg import Clock
    from pmeds_msgs.msg import WheelRpm
    from pmeds_ros.nodes.common import LockstepReady, stamp_ns
    from pmeds_ros.paper.schedules import get_schedule
    from pmeds_ros.sim.lockstep import COMMANDER

    rclpy.init()
    node = Node('schedule_driver', parameter_overrides=[Parameter('use_sim_time', value=True)])
    # reliable and deep: the sim and the test process get every command; transient local: a
    # test process discovered after READY still gets the first ones
    reliable = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    pub = node.create_publisher(WheelRpm, 'wheel_rpm/command', QoSProfile(
        depth=5000, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    schedule, start = get_schedule(sys.argv[1]), []

    def answer(clock):
        instant = stamp_ns(clock.clock)
        start[:] = start or [instant]
        rpm = [float(v) for v in schedule.rpm((instant - start[0]) * 1e-9)]
        msg = WheelRpm(left_front=rpm[0], right_front=rpm[1], left_rear=rpm[2],
                       right_rear=rpm[3])
        msg.header.stamp = clock.clock
        pub.publish(msg)

    clock_sub = node.create_subscription(Clock, 'clock', answer, reliable)
    ready = LockstepReady(node, COMMANDER, True, [pub, clock_sub])
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
''')


def _stamp_s(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def _fail_if_exited(sim: NodeProcess) -> None:
    """Fail the test at once, with the sim's output, when its process has exited."""
    if not sim.alive():
        code = sim.stop()
        pytest.fail(f'physics_sim exited with {code}:\n{sim.output}')


class FlightRecorder:
    """Records the commands sent, odom and measured rpm, in schedule time (from 1st command)."""

    def __init__(self, ctx) -> None:
        # on sim time only to take part in the lockstep (stamps are read off the messages)
        self.node = Node('flight_recorder', context=ctx,
                         parameter_overrides=[Parameter('use_sim_time', value=True)])
        self.t0: float | None = None   # sim time of the first command: schedule time 0
        # (sim stamp, values...) of odom and measured rpm from the first heard on: the car's
        # rest is recorded even if this process stalls as the schedule starts
        self.sent: list[tuple[float, np.ndarray]] = []
        # odom alone gives heave (the base_link origin's height is the heave) and speed
        self.rows: dict[str, list] = {'odom': [], 'rpm': []}
        self.heard: set[str] = set()   # topics heard from at all, before the schedule too
        # transient local, as the driver's writer: every command from the first, even when
        # the driver discovered this process only after its READY
        self.node.create_subscription(WheelRpm, 'wheel_rpm/command', self._on_command,
                                      QoSProfile(depth=DEPTH,
                                                 reliability=ReliabilityPolicy.RELIABLE,
                                                 durability=DurabilityPolicy.TRANSIENT_LOCAL))
        odom = self.node.create_subscription(Odometry, 'odom', self._on('odom', lambda m: (
            m.twist.twist.linear.x, m.pose.pose.position.z)), DEPTH)
        rpm = self.node.create_subscription(WheelRpm, 'wheel_rpm/measured', self._on(
            'rpm', lambda m: (m.left_front, m.right_front, m.left_rear, m.right_rear)), DEPTH)
        # the sim's first instant waits until its odom and rpm writers matched these readers
        # (on a loaded machine they matched 2.4 s of sim time late)
        self.ready = LockstepReady(self.node, PARTICIPANT, False, [odom, rpm])
        self.executor = SingleThreadedExecutor(context=ctx)
        self.executor.add_node(self.node)

    def _on_command(self, msg: WheelRpm) -> None:
        if self.t0 is None:
            self.t0 = _stamp_s(msg)
        self.sent.append((_stamp_s(msg) - self.t0, np.array(
            [msg.left_front, msg.right_front, msg.left_rear, msg.right_rear])))

    def _on(self, key: str, values):
        def store(msg) -> None:
            self.heard.add(key)
            self.rows[key].append((_stamp_s(msg), *values(msg)))
        return store

    def wait_for(self, sim: NodeProcess, wall_limit: float = 60.0) -> None:
        """Spin until the sim's odom and measured rpm arrive here.

        The sim starts once the driver and this node said READY: the driver once its command
        writer has matched every reader it has discovered, which on a loaded machine may not
        include this one yet (this node gets the commands from the first on anyway: transient
        local); this node once the sim's odom and rpm writers have matched its readers.
        """
        deadline = time.monotonic() + wall_limit
        while self.heard != set(self.rows):
            _fail_if_exited(sim)
            assert time.monotonic() < deadline, f'heard only {sorted(self.heard)} from the sim'
            self.executor.spin_once(timeout_sec=0.05)

    def flown(self) -> bool:
        """Whether odom and the commands taken here both reached the schedule's end."""
        return (self.t0 is not None and bool(self.sent) and
                self.rows['odom'][-1][0] - self.t0 >= SCHEDULE.duration_s and
                self.sent[-1][0] >= SCHEDULE.duration_s - 1e-9)

    def fly(self, wall_limit: float, sim: NodeProcess, driver: subprocess.Popen) -> None:
        """Spin until odom and the commands taken here reached the schedule's end on sim time
        (fail at once if a process exits).

        Odom alone is not enough: each wait of the executor takes one message per ready
        subscription, and the commands come at every 5 ms instant, twice odom's rate, so a
        saturated test process (beside two busy loops the world runs as fast as the driver
        answers) takes them ever later than odom: recordings that stopped once odom had ended
        held the commands to 15.4 s and to 16.99 s of the schedule's 17 s.  The world runs on
        meanwhile (the driver answers each instant), so the rest of the commands come; the
        deep reliable queues hold them.
        """
        deadline = time.monotonic() + wall_limit
        checked_graph = False
        while not self.flown():
            _fail_if_exited(sim)
            assert driver.poll() is None, 'the schedule driver died'
            if self.t0 is not None and not checked_graph:
                checked_graph = True   # a second sim or commander: another test's graph
                assert self.node.count_publishers('clock') <= 1, 'two clocks in this domain'
                assert self.node.count_publishers('wheel_rpm/command') <= 1, \
                    'someone else commands the wheels in this domain'
            assert time.monotonic() < deadline, (
                f'schedule did not finish on sim time: first command at {self.t0}, '
                f'{len(self.sent)} commands (to {self.sent[-1][0] if self.sent else None} s), '
                f'{len(self.rows["odom"])} odom messages')
            self.executor.spin_once(timeout_sec=0.05)

    def arrays(self) -> dict[str, np.ndarray]:
        """The records as arrays, column 0 the schedule time (negative before it started)."""
        arrays = {k: np.array(v) for k, v in self.rows.items()}
        for a in arrays.values():
            a[:, 0] -= self.t0
        return arrays


def offline_reference(sent: list[tuple[float, np.ndarray]]) -> dict[str, float]:
    """The commands the driver sent, replayed through the physics core directly.

    Each command is held from its sim time to the next one's, as the node holds it, so a test
    process that stalls (and sends a jerky ramp) is replayed as it was; what remains between
    the node and this reference is transport latency.

    :param sent: (schedule time, rpm) of every command published.
    """
    sim = CarSim(load_params_file(CONFIG))
    liftoff_rpm, v = None, []
    ends = [t for t, _ in sent[1:]] + [SCHEDULE.duration_s]
    step = int(round(0.005 / sim.dt_s))   # sample every 5 ms: each instant
    for (t, rpm), t_end in zip(sent, ends):
        n = int(round((t_end - t) / sim.dt_s))
        while n > 0:
            sim.step(None, rpm, min(n, step))
            n -= step
            s = sim.state
            if liftoff_rpm is None and s.heave > sim.values['car.resting_gap_m'] + \
                    LIFTOFF_RISE_M:
                liftoff_rpm = float(np.mean(np.abs(s.wheel_rpm)))
            if s.time_s >= 15.0:
                v.append((round(s.time_s * 1e3), float(s.velocity_base[0])))
    return {'liftoff_rpm': liftoff_rpm, 'steady_speed': float(np.mean([x for _, x in v])),
            'speed_at_ms': dict(v)}


def fly_once(ctx, env: dict, args: list[str], factor: float) -> FlightRecorder:
    """Start the sim and the driver, fly the schedule, stop both (the sim must exit cleanly).

    The sim publishes nothing before the driver's READY, which comes once the driver's
    command writer has matched this process's reader too.
    """
    recorder = FlightRecorder(ctx)
    with SimProcess(args, env) as sim:
        driver = subprocess.Popen([sys.executable, '-c', DRIVER, SCHEDULE.name], env=env,
                                  cwd=REPO)
        try:
            recorder.wait_for(sim)
            # generous: the sim runs only as fast as the driver answers, a loaded machine
            # slows the flight and changes nothing in it
            recorder.fly(3.0 * SCHEDULE.duration_s / max(factor, 0.5) + 120.0, sim, driver)
            # the sim first: a driver stopped before it is a participant gone silent
            code = sim.stop()
        finally:
            driver.send_signal(signal.SIGINT)
            driver.wait(timeout=15)
        recorder.executor.shutdown()
        recorder.node.destroy_node()
        assert code == 0, f'physics_sim did not stop cleanly on SIGINT:\n{sim.output}'
        assert 'lockstep: world starts' in sim.output and 'going on without' not in \
            sim.output, f'not a lockstep flight with the driver:\n{sim.output}'
    return recorder


@pytest.mark.parametrize('factor, params_file', [(1.0, True), (0.0, False)],
                         ids=['1.0-prototype.yaml', '0.0-bare'])
def test_schedule_42_lifts_hovers_and_cruises(factor, params_file, ros_context, ros_env):
    # the driver commands every clock instant and the sim waits for each of its commands, so
    # neither a stalled test process nor a loaded machine moves a command off its instant;
    # bare, the sim is the prototype of config/prototype.yaml all the same (the reference)
    args = ['--ros-args', *(['--params-file', str(CONFIG)] if params_file else []),
            '-p', f'real_time_factor:={factor}',
            '-p', 'odom_rate_hz:=100.0', '-p', 'measured_rate_hz:=100.0',
            '-p', f'lockstep_wait_for:=wheel_rpm/command,{PARTICIPANT}']
    flight = fly_once(ros_context, ros_env, args, factor)
    times = np.array([t for t, _ in flight.sent])
    assert np.allclose(np.diff(times), 0.005, atol=1e-9), 'a command for every 5 ms instant'
    # to the schedule's end: the replay below holds the last command it has to the end, so a
    # recording that stopped early would fail there as 'node != core'
    assert times[0] == 0.0 and times[-1] >= SCHEDULE.duration_s - 1e-9, \
        f'commands recorded from {times[0]:.3f} s to {times[-1]:.3f} s of {SCHEDULE.duration_s} s'
    np.testing.assert_allclose(np.array([rpm for _, rpm in flight.sent]),
                               SCHEDULE.rpm(times), atol=1e-9)
    rows = flight.arrays()
    t, heave = rows['odom'][:, 0], rows['odom'][:, 2]
    # recorded from before the schedule started: the car at rest on its auxiliary wheels
    # (the ramp lifts it at 600 rpm near 2.2 s)
    assert t[0] < 1.5, f'first odom only at {t[0]:.2f} s of sim time'
    rest = heave[t < max(0.9, t[0] + 0.2)].mean()
    assert rest == pytest.approx(0.005, abs=3e-4), 'car must start on its auxiliary wheels'
    # lift-off lies between the last sample on the aux wheels and the first one clear of them
    # (10 or 20 ms apart; a stalled test process makes the rpm ramp jerky)
    assert np.any(heave > rest + LIFTOFF_RISE_M), 'the car never lifted off'
    first = int(np.argmax(heave > rest + LIFTOFF_RISE_M))
    rpm_t, rpm_abs = rows['rpm'][:, 0], np.abs(rows['rpm'][:, 1:]).mean(axis=1)
    below, above = (float(rpm_abs[np.searchsorted(rpm_t, t[i])]) for i in (first - 1, first))
    liftoff_rpm = 0.5 * (below + above)
    # (this process takes no part in the lockstep, and the contract's depth-10 reliable
    # writers drop samples a stalled reader never acked: hence windows rather than instants)
    hover = heave[(t > 8.2) & (t < 9.0)]
    assert len(hover) >= 5, f'only {len(hover)} gap samples at 8.2-9.0 s'
    # airborne all along; EDS heave is nearly undamped, so a millimetre or two of ringing is
    # still hover
    assert hover.min() > rest + 1e-3 and np.ptp(hover) < 3e-3, 'no steady hover at 3500 rpm'
    odom_t, vx = rows['odom'][:, 0], rows['odom'][:, 1]
    assert np.all(np.abs(vx[(odom_t > 8.5) & (odom_t < 9.0)]) < 0.05), 'hover must not drive'
    steady = float(vx[odom_t >= 15.0].mean())

    ref = offline_reference(flight.sent)
    assert 0.95 * below <= ref['liftoff_rpm'] <= 1.05 * above, \
        f'node lifts off between {below:.0f} and {above:.0f} rpm, the physics core at ' \
        f'{ref["liftoff_rpm"]:.0f}'
    # each command acts from its own instant in the node as in the replay: the same flight,
    # sample for sample (this process may miss an odom sample; the world misses nothing)
    cruise = (odom_t >= 15.0) & (odom_t <= SCHEDULE.duration_s)
    node_v = vx[cruise]
    core_v = np.array([ref['speed_at_ms'][round(ms)] for ms in odom_t[cruise] * 1e3])
    assert len(node_v) > 150, f'only {len(node_v)} odom samples of the cruise'
    np.testing.assert_allclose(node_v, core_v, rtol=0, atol=1e-6, err_msg='node != core')
    # the paper's figures, tolerances of issue 4
    assert liftoff_rpm == pytest.approx(600.0, rel=0.15), \
        f'lift-off at {liftoff_rpm:.0f} rpm ({below:.0f}-{above:.0f})'
    assert steady == pytest.approx(1.1, rel=0.15), f'steady speed {steady:.3f} m/s'

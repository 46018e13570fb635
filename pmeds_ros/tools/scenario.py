"""scenario: fly a named or YAML-described scenario in simulation, and record it.

Usage: ``scenario <name-or-yaml> [--namespace car1] [--bag DIR] [--real-time-factor N]
[--no-bringup] [--run-dir DIR] [--bringup-arg name:=value ...]``.  Named scenarios live in
``config/scenarios``: ``paper_4_1``, ``paper_4_2``, ``paper_4_3`` (open loop),
``paper_closed_loop``, ``turn``.

By default it starts ``bringup use_sim:=true record:=true`` itself (output in
``<run>/bringup.log``, bag in ``<run>/bag``, run folder ``runs/<scenario>_<date>_<time>``),
steps through the scenario on sim time with a progress bar on stderr, stops the bring-up and
prints the run folder.  Exit 0 when every step finished, 1 when one failed, 2 on bad use.

It takes part in physics_sim's lockstep (docs/lockstep.md): the world starts when it is
ready, and each step acts at the same sim instant in every run.  Closed loop it acts on an
instant once the supervisor's command of that instant is out and then says DONE; open loop
it is the commander and answers each instant with its wheel_rpm/command.  A scenario's
``faults`` are set on physics_sim through its parameter services at their instant, and that
instant's DONE waits for physics_sim's answer, so a fault acts from the same instant in every
run.
"""

from __future__ import annotations

import argparse
from datetime import datetime
from pathlib import Path
import signal
import subprocess
import sys
import time

from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.signals import SignalHandlerOptions
from rclpy.time import Time
from std_srvs.srv import SetBool, Trigger

from pmeds_msgs.msg import GapState, SupervisorStatus, WheelRpm
from rosgraph_msgs.msg import Clock
from pmeds_ros import topics
from pmeds_ros.conventions import WHEELS
from pmeds_ros.nodes.common import (COMMAND_OUT_QOS, COMMAND_QOS, executor_choice, LATCHED_QOS,
                                    LockstepReady, make_executor, matched, stamp_ns)
from pmeds_ros.sim.faults import WHEEL_LIST_PARAMS
from pmeds_ros.sim.lockstep import COMMANDER, InstantWait
from pmeds_ros.tools.graph import (default_graph, GraphError, load_graph, namespace_of,
                                   parse_launch_args, plan)
from pmeds_ros.tools.scenario_steps import load_scenario, Scenario, ScenarioError
from pmeds_ros.tools.sequencer import Observed, Output, Progress, Sequencer

TWIST_PERIOD_NS = 50_000_000   # sim time between cmd_vel messages (supervisor timeout 0.5 s)
STALL_S = 20.0            # wall seconds without sim time before giving up
CHECK_PERIOD_S = 0.1      # wall seconds between checks of the stall, the bring-up and progress
CALL_RETRY_S = 2.0        # wall seconds before an unanswered service request is sent again
CALL_TRIES = 5
COMMAND_WAIT_S = 0.4      # wall seconds an instant waits for the supervisor's command
#: The supervisor's commands, as it publishes them: a reader matched late still gets the last.
COMMANDS_SEEN_QOS = COMMAND_OUT_QOS


class ScenarioRunner(Node):
    """Publish what the sequencer asks for and feed it what the car reports."""

    def __init__(self, namespace: str = '', closed_loop: bool = True, **kwargs) -> None:
        cli = ['--ros-args', '-r', f'/clock:={namespace}/clock'] if namespace else None
        super().__init__('scenario', namespace=namespace or '', cli_args=cli,
                         parameter_overrides=[Parameter('use_sim_time', value=True)], **kwargs)
        self.seen = Observed()
        self.gap_seen = False
        self.status_seen = False
        self.closed_loop = closed_loop
        self.on_instant = None            # set by the flight: called with each instant (ns)
        # closed loop an instant is ours once the supervisor's command for it is out
        self.instants = InstantWait(COMMAND_WAIT_S if closed_loop else 0.0, waiting=False)
        self.cmd_pub = self.create_publisher(Twist, topics.CMD_VEL, COMMAND_QOS)
        # closed loop the supervisor commands the wheels (and a second writer would not match
        # the transient-local reader of its commands)
        self.rpm_pub = None if closed_loop else self.create_publisher(
            WheelRpm, topics.WHEEL_RPM_COMMAND, COMMAND_QOS)
        self.clock_sub = self.create_subscription(Clock, topics.CLOCK, self._on_clock,
                                                  COMMAND_QOS)
        self.command_sub = self.create_subscription(
            WheelRpm, topics.WHEEL_RPM_COMMAND, self._on_command, COMMANDS_SEEN_QOS) \
            if closed_loop else None
        self.create_subscription(SupervisorStatus, topics.SUPERVISOR_STATUS, self._on_status,
                                 LATCHED_QOS)
        self.create_subscription(Odometry, topics.ODOM, self._on_odom, COMMAND_QOS)
        self.create_subscription(GapState, topics.GAP, self._on_gap, COMMAND_QOS)
        self.create_subscription(GapState, topics.GAP_TRUTH, self._on_gap_truth, COMMAND_QOS)
        self.levitate = self.create_client(SetBool, topics.LEVITATE_SERVICE)
        self.estop = self.create_client(Trigger, topics.ESTOP_SERVICE)
        # the scenario's `faults`: physics_sim's fault.* parameters, set between two instants
        self.sim_params = AsyncParameterClient(
            self, f'{namespace.rstrip("/")}/physics_sim' if namespace else 'physics_sim')
        self.pending: dict[int, tuple] = {}
        self.settings_pending: list = []
        self.settings_failure: str | None = None
        self.ready_check = lambda: False          # set by fly(): the scenario's own readiness
        self.lockstep = LockstepReady(
            self, 'scenario' if closed_loop else COMMANDER, True,
            [self.clock_sub, self.cmd_pub if closed_loop else self.rpm_pub],
            ready_when=lambda: self.ready_check(), on_ready=self.instants.engage)
        self._done_due: int | None = None
        self._sequencer: Sequencer | None = None
        self.create_timer(0.05, self._on_wall_timer, clock=self.lockstep.wall)

    def _on_wall_timer(self) -> None:
        # on wall time: sim time stands still while the world waits for our answers
        if self.pending and self._sequencer is not None:
            self.retry_calls(self._sequencer)
        self.run_due()

    def _on_clock(self, msg: Clock) -> None:
        self.instants.due(stamp_ns(msg.clock), time.monotonic())
        self.run_due()

    def _on_command(self, msg: WheelRpm) -> None:
        stamp = stamp_ns(msg.header.stamp)
        if self.instants.waiting:
            self.instants.due(stamp, time.monotonic())     # the command names its instant
        self.instants.input(stamp)
        self.run_due()

    def run_due(self) -> None:
        """Handle the instant that is due, if its command is in (or waited for long enough)."""
        if self.on_instant is None:
            return                           # the flight has not begun: the instant waits
        instant = self.instants.take(time.monotonic())
        if instant is None:
            return
        commanded = self.on_instant(instant)
        if self.closed_loop or not commanded:
            self._done_due = instant         # a commander that sent no command says DONE
        self.say_done()

    def say_done(self) -> None:
        """Say DONE for the instant handled last, once no service call waits for its answer.

        A call made at an instant is answered before the world moves on, so the answer is
        seen at the next instant in every run.
        """
        if self._done_due is not None and not self.pending and not self.settings_pending:
            self.lockstep.done(self._done_due)
            self._done_due = None

    def _on_status(self, msg: SupervisorStatus) -> None:
        self.seen.mode = int(msg.mode)
        self.seen.faults = tuple(msg.faults)
        self.status_seen = True

    def _on_odom(self, msg: Odometry) -> None:
        self.seen.speed = float(msg.twist.twist.linear.x)

    def _on_gap(self, msg: GapState) -> None:
        self.gap_seen = True
        self.seen.heave = float(msg.heave)

    def _on_gap_truth(self, msg: GapState) -> None:
        if not self.gap_seen:               # the estimate wins once there is one
            self.seen.heave = float(msg.heave)

    def now_s(self) -> float:
        """Return the node's (sim) time in seconds."""
        return self.get_clock().now().nanoseconds * 1e-9

    def ready(self, scenario: Scenario, recording: bool = False) -> bool:
        """Return True once the nodes the scenario talks to are up and matched.

        Before the clock runs this is what the READY to physics_sim waits for (a world in
        lockstep starts only then); a world already running is flown from where it is.

        :param recording: also wait for the recorder to subscribe to what we publish, so
            that the bag holds the whole flight.
        """
        extra = 1 if recording else 0
        if scenario.faults and not self.sim_params.services_are_ready():
            return False
        if scenario.needs_supervisor:
            return (self.levitate.service_is_ready() and self.estop.service_is_ready()
                    and self.cmd_pub.get_subscription_count() >= 1 + extra
                    and self.status_seen
                    and matched(self, [self.command_sub], at_least_one=False))
        return self.rpm_pub.get_subscription_count() >= 1 + extra

    def publish(self, out: Output) -> None:
        """Publish the output's twist or rpm (callers keep the rate)."""
        if out.twist is not None:
            msg = Twist()
            msg.linear.x, msg.angular.z = float(out.twist[0]), float(out.twist[1])
            self.cmd_pub.publish(msg)

    def publish_rpm(self, out: Output, instant_ns: int) -> bool:
        """Publish the output's four rpm on wheel_rpm/command, stamped with the instant."""
        if out.rpm is None or self.rpm_pub is None:
            return False
        msg = WheelRpm()
        msg.header.stamp = Time(nanoseconds=instant_ns).to_msg()
        for name, value in zip(WHEELS, out.rpm):
            setattr(msg, name, float(value))
        self.rpm_pub.publish(msg)
        return True

    def set_faults(self, settings: dict) -> None:
        """Set physics_sim's ``fault.*`` parameters; DONE waits for the answer."""
        params = [fault_parameter(name, value) for name, value in settings.items()]
        future = self.sim_params.set_parameters(params)
        self.settings_pending.append(future)

        def done(f) -> None:
            self.settings_pending.remove(f)
            result = f.result()
            refused = [r.reason for r in (result.results if result else []) if not r.successful]
            if result is None or refused:
                self.settings_failure = ('physics_sim refused the faults '
                                         f'{settings}: {"; ".join(refused) or "no answer"}')
            self.say_done()
        future.add_done_callback(done)

    def call(self, sequencer: Sequencer, call, tries: int = 1) -> None:
        """Call a supervisor service; its answer goes back to the sequencer.

        A request can be lost while discovery is still matching the reply path, so one
        unanswered for ``CALL_RETRY_S`` is sent again (levitate and estop are idempotent).
        """
        if call.service == 'levitate':
            client, request = self.levitate, SetBool.Request(data=bool(call.value))
        else:
            client, request = self.estop, Trigger.Request()
        future = client.call_async(request)
        self.pending[call.id] = (future, call, time.monotonic(), tries, client)

        def done(f, call_id=call.id) -> None:
            if self.pending.get(call_id, (None,))[0] is not f:
                return                        # an answer to a request sent again since
            del self.pending[call_id]
            result = f.result()
            sequencer.answer(call_id, bool(result and result.success),
                             result.message if result else 'no answer')
            self.say_done()
        future.add_done_callback(done)
        self._sequencer = sequencer

    def retry_calls(self, sequencer: Sequencer) -> None:
        """Send again the calls left unanswered too long; give up after ``CALL_TRIES``."""
        now = time.monotonic()
        for call_id, (future, call, sent, tries, client) in list(self.pending.items()):
            if now - sent < CALL_RETRY_S:
                continue
            client.remove_pending_request(future)
            if tries >= CALL_TRIES:
                del self.pending[call_id]
                sequencer.answer(call_id, False, f'no answer from {call.service} after '
                                 f'{tries} requests')
                self.say_done()
            else:
                self.call(sequencer, call, tries + 1)


def fault_parameter(name: str, value) -> Parameter:
    """Return a physics_sim ``fault.*`` setting as a typed parameter."""
    if name in WHEEL_LIST_PARAMS:
        names = [v.strip() for v in value.split(',') if v.strip()] \
            if isinstance(value, str) else [str(v) for v in (value or [])]
        return Parameter(name, Parameter.Type.STRING_ARRAY, names)
    if isinstance(value, (list, tuple)):
        return Parameter(name, Parameter.Type.DOUBLE_ARRAY, [float(v) for v in value])
    return Parameter(name, Parameter.Type.DOUBLE, float(value))


def fly(node: ScenarioRunner, executor, scenario: Scenario, startup_timeout: float,
        alive=lambda: True, recording: bool = False) -> str | None:
    """Fly the scenario on sim time; return None on success, else why it failed."""
    deadline = time.monotonic() + startup_timeout
    node.ready_check = lambda: node.ready(scenario, recording)
    while not (node.ready(scenario, recording) and
               (node.now_s() > 0.0 or node.instants.due_ns is not None)):
        if time.monotonic() > deadline:
            what = 'supervisor services' if scenario.needs_supervisor else \
                'a wheel_rpm/command subscriber (physics_sim)'
            what += ' and recorder' if recording else ''
            return f'not ready after {startup_timeout:g} s: no sim clock or no {what}'
        if not alive():
            return 'the bring-up exited before the car was ready'
        executor.spin_once(timeout_sec=0.05)
    return _steps(node, executor, scenario, alive)


class _Flight:
    """The sequencer driven instant by instant: what to publish and call at each."""

    def __init__(self, node: ScenarioRunner, scenario: Scenario) -> None:
        self.node = node
        self.sequencer = Sequencer(scenario)
        self.t0_ns: int | None = None
        self.last_twist_ns = -TWIST_PERIOD_NS
        self.out = Output(twist=None, rpm=None)
        self.t = 0.0

    def __call__(self, instant_ns: int) -> bool:
        """Advance the sequencer to the instant, publish what it asks for.

        :returns: whether a wheel_rpm/command went out (open loop).
        """
        if self.out.done or self.out.failure:
            return False
        if self.t0_ns is None:
            self.t0_ns = instant_ns
        elapsed_ns = instant_ns - self.t0_ns
        self.t = elapsed_ns * 1e-9
        out = self.out = self.sequencer.update(self.t, self.node.seen)
        for call in out.calls:
            self.node.call(self.sequencer, call)
        for settings in out.faults:
            self.node.set_faults(dict(settings))
        if self.node.settings_failure and self.sequencer.failure is None:
            self.sequencer.failure = self.out.failure = self.node.settings_failure
            return False
        if out.twist is not None and elapsed_ns - self.last_twist_ns >= TWIST_PERIOD_NS:
            self.node.publish(out)
            self.last_twist_ns = elapsed_ns
        return self.node.publish_rpm(out, instant_ns)   # the commander answers each instant


def _steps(node: ScenarioRunner, executor, scenario: Scenario, alive) -> str | None:
    flight = _Flight(node, scenario)
    node.on_instant = flight
    node.run_due()                            # the first instant may be in already
    progress = Progress(len(scenario.steps))
    last_t, last_advance = 0.0, time.monotonic()
    next_check = 0.0
    try:
        while not (flight.out.done or flight.out.failure):
            executor.spin_once(timeout_sec=0.05)
            now = time.monotonic()
            if now < next_check:      # each spin takes one message: check 10 times a second
                continue
            next_check = now + CHECK_PERIOD_S
            t = flight.t
            if t > last_t:
                last_t, last_advance = t, now
            elif now - last_advance > STALL_S:
                return f'sim time stopped at {t:.2f} s (is physics_sim running?)'
            if not alive():
                return f'the bring-up exited at t={t:.2f} s'
            progress.show(flight.out, t)
        progress.show(flight.out, flight.t, force=True)
    finally:
        node.on_instant = None
        progress.end()
    return flight.out.failure


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog='scenario', description=__doc__.split('\n')[0])
    p.add_argument('scenario', help='a named scenario (config/scenarios) or a YAML file')
    p.add_argument('--namespace', default='', help='namespace of the car, e.g. car1')
    p.add_argument('--bag', default=None, help='bag folder (default: <run>/bag)')
    p.add_argument('--run-dir', default=None,
                   help='run folder (default: runs/<scenario>_<date>_<time>)')
    p.add_argument('--real-time-factor', type=float, default=1.0,
                   help='physics_sim speed against the wall clock')
    p.add_argument('--no-bringup', action='store_true',
                   help='fly a car that is already running (no recording of our own)')
    p.add_argument('--bringup-arg', action='append', default=[], metavar='NAME:=VALUE',
                   help='extra bring-up argument (repeatable), e.g. config:=full_size.yaml')
    p.add_argument('--startup-timeout', type=float, default=60.0,
                   help='wall seconds to wait for the car to be ready')
    return p


def _start_bringup(scenario: Scenario, args, bag: Path, run_dir: Path) -> subprocess.Popen:
    """Start bringup for the scenario.

    :raises GraphError: for arguments bringup would refuse (said here, not only in its log).
    """
    from pmeds_ros.tools.bringup import resolve_executable
    argv = {'use_sim': 'true', 'record': 'true', 'bag': str(bag),
            'real_time_factor': repr(float(args.real_time_factor))}
    if args.namespace:
        argv['namespace'] = args.namespace
    argv.update({k: (str(v).lower() if isinstance(v, bool) else str(v))
                 for k, v in scenario.bringup.items()})
    given = parse_launch_args(args.bringup_arg)
    graph_file = given.get('graph')
    if 'lockstep_with' in (load_graph(graph_file) if graph_file else default_graph()).arguments:
        # the world starts once we are ready; open loop we are its commander
        argv['lockstep_with'] = 'scenario' if scenario.needs_supervisor else COMMANDER
    argv.update(given)
    graph_args = {k: v for k, v in argv.items() if k != 'graph'}
    # e.g. can_in_the_loop with a real-time factor other than 1
    plan(load_graph(graph_file) if graph_file else default_graph(), graph_args)
    command = [resolve_executable('bringup'), *(f'{k}:={v}' for k, v in argv.items())]
    log = (run_dir / 'bringup.log').open('w')
    return subprocess.Popen(command, stdout=log, stderr=subprocess.STDOUT,
                            stdin=subprocess.DEVNULL)


def _stop(proc: subprocess.Popen | None) -> int | None:
    if proc is None:
        return None
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
    try:
        return proc.wait(timeout=40.0)
    except subprocess.TimeoutExpired:
        proc.terminate()
        return proc.wait()


def main(argv: list[str] | None = None) -> int:
    """Fly one scenario; see the module docstring."""
    args = _parser().parse_args(argv)
    try:
        scenario = load_scenario(args.scenario)
        parse_launch_args(args.bringup_arg)
        executor_choice()
    except (ScenarioError, GraphError, ValueError) as err:
        print(f'scenario: {err}', file=sys.stderr)
        return 2
    stamp = datetime.now().strftime('%Y%m%d_%H%M%S')
    run_dir = Path(args.run_dir) if args.run_dir else (
        Path(args.bag).resolve().parent if args.bag else Path('runs') / f'{scenario.name}_{stamp}')
    bag = Path(args.bag) if args.bag else run_dir / 'bag'
    namespace = namespace_of(args.namespace)
    proc = None
    if not args.no_bringup:
        run_dir.mkdir(parents=True, exist_ok=True)
        try:
            proc = _start_bringup(scenario, args, bag, run_dir)
        except GraphError as err:
            print(f'scenario {scenario.name}: {err}', file=sys.stderr)
            return 2
    print(f'scenario {scenario.name}: {scenario.description}', file=sys.stderr)
    # our own Ctrl-C/SIGTERM handling: KeyboardInterrupt, then a clean stop of node and bring-up
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    rclpy.init(args=None, signal_handler_options=SignalHandlerOptions.NO)
    node = ScenarioRunner(namespace, closed_loop=scenario.needs_supervisor)
    executor = make_executor()
    executor.add_node(node)
    failure = 'interrupted'
    try:
        failure = fly(node, executor, scenario, args.startup_timeout,
                      alive=lambda: proc is None or proc.poll() is None,
                      recording=proc is not None)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
        rclpy.try_shutdown()
        code = _stop(proc)
    if proc is not None:
        print(f'bring-up exited with code {code}; log {run_dir / "bringup.log"}',
              file=sys.stderr)
    if failure:
        print(f'scenario {scenario.name} FAILED: {failure}', file=sys.stderr)
    else:
        print(f'scenario {scenario.name} finished', file=sys.stderr)
    if proc is not None:
        print(f'run folder: {run_dir.resolve()}\nbag: {bag.resolve()}\n'
              f'figures and summary: report {bag.resolve()}')
    return 1 if failure else 0


if __name__ == '__main__':
    raise SystemExit(main())

"""scenario: fly a named or YAML-described scenario in simulation, and record it.

Usage: ``scenario <name-or-yaml> [--namespace car1] [--bag DIR] [--real-time-factor N]
[--no-bringup] [--run-dir DIR] [--bringup-arg name:=value ...]``.  Named scenarios live in
``config/scenarios``: ``paper_4_1``, ``paper_4_2``, ``paper_4_3`` (open loop),
``paper_closed_loop``, ``turn``.

By default it starts ``bringup use_sim:=true record:=true`` itself (output in
``<run>/bringup.log``, bag in ``<run>/bag``, run folder ``runs/<scenario>_<date>_<time>``),
steps through the scenario on sim time with a progress bar on stderr, stops the bring-up and
prints the run folder.  Exit 0 when every step finished, 1 when one failed, 2 on bad use.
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
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from std_srvs.srv import SetBool, Trigger

from pmeds_msgs.msg import GapState, SupervisorStatus, WheelRpm
from pmeds_ros.conventions import WHEELS
from pmeds_ros.nodes.common import COMMAND_QOS, executor_choice, LATCHED_QOS, make_executor
from pmeds_ros.tools.graph import GraphError, namespace_of, parse_launch_args
from pmeds_ros.tools.scenario_steps import load_scenario, Scenario, ScenarioError
from pmeds_ros.tools.sequencer import Observed, Output, Progress, Sequencer
from pmeds_ros import topics

TWIST_PERIOD_S = 0.05     # sim seconds between cmd_vel messages (supervisor timeout 0.5 s)
RPM_PERIOD_S = 0.02       # sim seconds between wheel_rpm/command messages (50 Hz)
STALL_S = 20.0            # wall seconds without sim time before giving up
CALL_RETRY_S = 2.0        # wall seconds before an unanswered service request is sent again
CALL_TRIES = 5
ACK_TIMEOUT_S = 5.0       # wall seconds to wait for the readers to acknowledge the first output


class ScenarioRunner(Node):
    """Publish what the sequencer asks for and feed it what the car reports."""

    def __init__(self, namespace: str = '', **kwargs) -> None:
        cli = ['--ros-args', '-r', f'/clock:={namespace}/clock'] if namespace else None
        super().__init__('scenario', namespace=namespace or '', cli_args=cli,
                         parameter_overrides=[Parameter('use_sim_time', value=True)], **kwargs)
        self.seen = Observed()
        self.gap_seen = False
        self.status_seen = False
        self.cmd_pub = self.create_publisher(Twist, topics.CMD_VEL, COMMAND_QOS)
        self.rpm_pub = self.create_publisher(WheelRpm, topics.WHEEL_RPM_COMMAND, COMMAND_QOS)
        self.create_subscription(SupervisorStatus, topics.SUPERVISOR_STATUS, self._on_status,
                                 LATCHED_QOS)
        self.create_subscription(Odometry, topics.ODOM, self._on_odom, COMMAND_QOS)
        self.create_subscription(GapState, topics.GAP, self._on_gap, COMMAND_QOS)
        self.create_subscription(GapState, topics.GAP_TRUTH, self._on_gap_truth, COMMAND_QOS)
        self.levitate = self.create_client(SetBool, topics.LEVITATE_SERVICE)
        self.estop = self.create_client(Trigger, topics.ESTOP_SERVICE)
        self.pending: dict[int, tuple] = {}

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
        """Return True once the clock runs and the nodes the scenario talks to are up.

        :param recording: also wait for the recorder to subscribe to what we publish, so
            that the bag holds the whole flight.
        """
        if self.now_s() <= 0.0:
            return False
        extra = 1 if recording else 0
        if scenario.needs_supervisor:
            return (self.levitate.service_is_ready() and self.estop.service_is_ready()
                    and self.cmd_pub.get_subscription_count() >= 1 + extra)
        return self.rpm_pub.get_subscription_count() >= 1 + extra

    def publish(self, out: Output) -> None:
        """Publish the output's twist or rpm (callers keep the rate)."""
        if out.twist is not None:
            msg = Twist()
            msg.linear.x, msg.angular.z = float(out.twist[0]), float(out.twist[1])
            self.cmd_pub.publish(msg)

    def publish_rpm(self, out: Output) -> None:
        """Publish the output's four rpm on wheel_rpm/command."""
        if out.rpm is None:
            return
        msg = WheelRpm()
        msg.header.stamp = self.get_clock().now().to_msg()
        for name, value in zip(WHEELS, out.rpm):
            setattr(msg, name, float(value))
        self.rpm_pub.publish(msg)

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
        future.add_done_callback(done)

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
            else:
                self.call(sequencer, call, tries + 1)


def fly(node: ScenarioRunner, executor, scenario: Scenario, startup_timeout: float,
        alive=lambda: True, recording: bool = False) -> str | None:
    """Fly the scenario on sim time; return None on success, else why it failed."""
    deadline = time.monotonic() + startup_timeout
    while not node.ready(scenario, recording):
        if time.monotonic() > deadline:
            what = 'supervisor services' if scenario.needs_supervisor else \
                'a wheel_rpm/command subscriber (physics_sim)'
            what += ' and recorder' if recording else ''
            return f'not ready after {startup_timeout:g} s: no sim clock or no {what}'
        if not alive():
            return 'the bring-up exited before the car was ready'
        executor.spin_once(timeout_sec=0.05)
    return _steps(node, executor, scenario, alive, recording)


class _Tick:
    """The sequencer's beat, run by a timer on sim time.

    So the work per clock message is only rclpy's own: at 1 kHz of sim time and a real-time
    factor above 1, that matters.
    """

    def __init__(self, node: ScenarioRunner, scenario: Scenario) -> None:
        self.node = node
        self.sequencer = Sequencer(scenario)
        self.t0 = node.now_s()
        self.last_twist = self.last_rpm = -1e9
        self.out = self._update(0.0)

    def _update(self, t: float) -> Output:
        out = self.sequencer.update(t, self.node.seen)
        for call in out.calls:
            self.node.call(self.sequencer, call)
        self.node.retry_calls(self.sequencer)
        return out

    def first(self) -> None:
        """Publish the first output and wait until every matched reader acknowledged it.

        A publisher counts a subscriber once it has matched it; the subscriber may match the
        publisher later, and a volatile reader drops what came before (once in CI the
        recorder missed the first ~100 commands).  An acknowledgement needs both sides.
        """
        self()                                   # the first tick publishes what is due
        for pub, published_at in ((self.node.cmd_pub, self.last_twist),
                                  (self.node.rpm_pub, self.last_rpm)):
            if published_at >= 0.0 and \
                    not pub.wait_for_all_acked(Duration(seconds=ACK_TIMEOUT_S)):
                self.node.get_logger().warning(
                    f'{pub.topic_name}: not acknowledged after {ACK_TIMEOUT_S:g} s; '
                    'the bag may miss the start')

    def __call__(self) -> None:
        """Advance the sequencer to now and publish what it asks for."""
        if self.out.done or self.out.failure:
            return
        t = self.node.now_s() - self.t0
        out = self.out = self._update(t)
        if out.twist is not None and t - self.last_twist >= TWIST_PERIOD_S - 1e-6:
            self.node.publish(out)
            self.last_twist = t
        if out.rpm is not None and t - self.last_rpm >= RPM_PERIOD_S - 1e-6:
            self.node.publish_rpm(out)
            self.last_rpm = t


def _steps(node: ScenarioRunner, executor, scenario: Scenario, alive,
           recording: bool = False) -> str | None:
    tick = _Tick(node, scenario)
    if recording:
        tick.first()
    timer = node.create_timer(RPM_PERIOD_S, tick)       # the node's clock: sim time
    progress = Progress(len(scenario.steps))
    last_t, last_advance = 0.0, time.monotonic()
    try:
        while not (tick.out.done or tick.out.failure):
            executor.spin_once(timeout_sec=0.05)
            t = node.now_s() - tick.t0
            if t > last_t:
                last_t, last_advance = t, time.monotonic()
            elif time.monotonic() - last_advance > STALL_S:
                return f'sim time stopped at {t:.2f} s (is physics_sim running?)'
            if not alive():
                return f'the bring-up exited at t={t:.2f} s'
            progress.show(tick.out, t)
        progress.show(tick.out, node.now_s() - tick.t0, force=True)
    finally:
        node.destroy_timer(timer)
        progress.end()
    return tick.out.failure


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
    from pmeds_ros.tools.bringup import resolve_executable
    argv = {'use_sim': 'true', 'record': 'true', 'bag': str(bag),
            'real_time_factor': repr(float(args.real_time_factor))}
    if args.namespace:
        argv['namespace'] = args.namespace
    argv.update({k: (str(v).lower() if isinstance(v, bool) else str(v))
                 for k, v in scenario.bringup.items()})
    argv.update(parse_launch_args(args.bringup_arg))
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
        proc = _start_bringup(scenario, args, bag, run_dir)
    print(f'scenario {scenario.name}: {scenario.description}', file=sys.stderr)
    # our own Ctrl-C/SIGTERM handling: KeyboardInterrupt, then a clean stop of node and bring-up
    signal.signal(signal.SIGINT, signal.default_int_handler)
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    rclpy.init(args=None, signal_handler_options=SignalHandlerOptions.NO)
    node = ScenarioRunner(namespace)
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

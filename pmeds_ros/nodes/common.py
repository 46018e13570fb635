"""What every pmeds_ros node shares: parameter declaration, QoS choices, diagnostics, main()."""

from __future__ import annotations

import os
import signal
import sys
import threading

from typing import Any, Callable, Iterable, Mapping, Sequence

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
import rclpy
from rclpy._rclpy_pybind11 import RCLError
from rclpy.context import Context
from rclpy.exceptions import ParameterException
from rclpy.executors import Executor, ExternalShutdownException, SingleThreadedExecutor
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy,
                       qos_profile_sensor_data)
from rclpy.signals import SignalHandlerOptions
from rclpy.subscription import Subscription

from pmeds_msgs.msg import LockstepAck
from pmeds_ros import topics
from pmeds_ros.params import ParamSpec
from pmeds_ros.params_files import (load_sections, params_file_paths, ParamsFileError,
                                    unknown_keys)
from pmeds_ros.sim.lockstep import WorldLock
from pmeds_ros.timing import stamp_seconds

#: Height sensors: best effort like ``qos_profile_sensor_data``, but a deeper queue: four
#: sensors at 200 Hz (more on sim time faster than real time) arrive in bursts when a process
#: is descheduled, and a reading dropped from a 5-deep queue looks like a dead sensor.
SENSOR_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=20,
                        reliability=qos_profile_sensor_data.reliability,
                        durability=qos_profile_sensor_data.durability)
#: Commands and measured state: reliable, a short queue.
COMMAND_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE)
#: The supervisor's wheel commands: as COMMAND_QOS, and a reader matched late (the scenario
#: tool, which acts on each instant once its command is out) still gets the last ones.
COMMAND_OUT_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: Lockstep handshake (sim/lockstep): reliable, deep enough for every participant's DONE.
LOCKSTEP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                          reliability=ReliabilityPolicy.RELIABLE)
#: Latched state (supervisor status): a late joiner gets the last message.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: Longest wait of the spin loop: how soon a node notices Ctrl-C when it has nothing to do.
STOP_POLL_S = 0.1

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR
STALE = DiagnosticStatus.STALE


def descriptor(spec: ParamSpec) -> ParameterDescriptor:
    """Return the ROS parameter descriptor of a spec (rclpy enforces its range by itself)."""
    text = spec.description
    if spec.choices:
        text += f' (one of: {", ".join(spec.choices)})'
    desc = ParameterDescriptor(description=text, read_only=spec.read_only,
                               dynamic_typing=spec.dynamic_typing)
    if spec.choices:
        desc.additional_constraints = 'one of: ' + ', '.join(spec.choices)
    is_number = isinstance(spec.default, (int, float)) and not isinstance(spec.default, bool)
    if is_number and (spec.min is not None or spec.max is not None):
        lo = spec.min if spec.min is not None else -1e300
        hi = spec.max if spec.max is not None else 1e300
        if isinstance(spec.default, int):
            desc.integer_range = [IntegerRange(from_value=int(max(lo, -2**62)),
                                               to_value=int(min(hi, 2**62)), step=1)]
        else:
            desc.floating_point_range = [FloatingPointRange(from_value=float(lo),
                                                            to_value=float(hi), step=0.0)]
    return desc


def declare_specs(node: Node, specs: Sequence[ParamSpec]) -> dict[str, Any]:
    """Declare every spec on ``node`` and return ``{name: value}`` as configured.

    A configured value outside its range or choices stops the node with a clear message
    (rclpy raises on declaration); later run-time changes are checked by the callback that
    :func:`check_on_set` installs.
    """
    values = {}
    for spec in specs:
        default = list(spec.default) if isinstance(spec.default, tuple) else spec.default
        param = node.declare_parameter(spec.name, default, descriptor(spec))
        value = _from_old_names(node, spec, default, param.value)
        problem = spec.check(value)
        if problem:
            raise ValueError(f'{node.get_name()}: bad parameter: {problem}')
        values[spec.name] = _as_declared(spec, value)
    return values


def _as_declared(spec: ParamSpec, value: Any) -> Any:
    """Return an integer given for a float parameter as a float (``factor:=10`` is 10.0)."""
    if isinstance(spec.default, float) and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    return value


def _from_old_names(node: Node, spec: ParamSpec, default: Any, value: Any) -> Any:
    """Take a value given under a former name of ``spec`` (one release), with a warning.

    The new name wins when both are given (it is no longer at its default).
    """
    for old in spec.old_names:
        given = node.declare_parameter(old, None, ParameterDescriptor(
            description=f'deprecated: use {spec.name}', dynamic_typing=True)).value
        if given is None:
            continue
        node.get_logger().warning(f'parameter {old!r} is deprecated: use {spec.name!r} '
                                  '(the old name is accepted until the next release)')
        if value != default:
            continue
        value = _as_declared(spec, given)
        node.set_parameters([Parameter(spec.name, value=value)])
    return value


def check_on_set(node: Node, specs: Sequence[ParamSpec],
                 apply: Callable[[dict[str, Any]], str | None] | None = None) -> None:
    """Refuse run-time parameter changes that break a spec; hand good ones to ``apply``.

    ``apply`` receives the changed ``{name: value}`` and may return a reason to refuse them
    (checks that span several parameters belong there).
    """
    by_name = {s.name: s for s in specs}

    def on_set(params: list[Parameter]) -> SetParametersResult:
        changed = {}
        for p in params:
            spec = by_name.get(p.name)
            if spec is None:
                continue
            problem = spec.check(p.value)
            if problem:
                node.get_logger().warning(f'refused parameter change: {problem}')
                return SetParametersResult(successful=False, reason=problem)
            changed[p.name] = p.value
        if changed and apply is not None:
            reason = apply(changed)
            if reason:
                node.get_logger().warning(f'refused parameter change: {reason}')
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(on_set)


def diagnostic_status(name: str, level: bytes | int, message: str,
                      values: Mapping[str, Any] | Iterable[tuple[str, Any]] = (),
                      hardware_id: str = '') -> DiagnosticStatus:
    """Build one DiagnosticStatus; values are rendered with ``str``."""
    items = values.items() if isinstance(values, Mapping) else values
    return DiagnosticStatus(level=bytes([level]) if isinstance(level, int) else level,
                            name=name, message=message, hardware_id=hardware_id,
                            values=[KeyValue(key=str(k), value=str(v)) for k, v in items])


def stamp_s(stamp: Time) -> float:
    """Return a ``builtin_interfaces/Time`` (a header stamp) in seconds."""
    return stamp_seconds(stamp.sec, stamp.nanosec)


def stamp_ns(stamp: Time) -> int:
    """Return a ``builtin_interfaces/Time`` (a header stamp) in integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def diagnostic_array(node: Node, statuses: Sequence[DiagnosticStatus]) -> DiagnosticArray:
    """Wrap statuses into a stamped DiagnosticArray."""
    msg = DiagnosticArray(status=list(statuses))
    msg.header.stamp = node.get_clock().now().to_msg()
    return msg


def matched(node: Node, endpoints: Sequence[Publisher | Subscription],
            at_least_one: bool = True) -> bool:
    """Return True when each endpoint has matched every peer in the graph (and one at least).

    A reader that matches a writer late misses what was sent before (sensor data is best
    effort, the rest volatile): a lockstep participant says READY only once matched.
    """
    for endpoint in endpoints:
        if isinstance(endpoint, Publisher):
            have, known = endpoint.get_subscription_count(), node.count_subscribers(
                endpoint.topic_name)
        else:
            have, known = endpoint.get_publisher_count(), node.count_publishers(
                endpoint.topic_name)
        if have < max(1 if at_least_one else 0, known):
            return False
    return True


def take_ack(lock: WorldLock, msg: LockstepAck, wall_s: float) -> None:
    """Hand a participant's READY or DONE to the world's :class:`WorldLock`."""
    if msg.kind == LockstepAck.READY:
        lock.on_ready(msg.participant, msg.answers_each_instant, wall_s,
                      list(msg.heard) if msg.lists_heard else None)
    elif msg.kind == LockstepAck.DONE:
        lock.on_answer(msg.participant, stamp_ns(msg.header.stamp))


class LockstepReady:
    """A lockstep participant's READY and DONE on ``sim/lockstep`` (docs/lockstep.md).

    On sim time only: until the first clock message it says READY every
    :data:`READY_PERIOD_S` of wall time once ``endpoints`` are matched, so that physics_sim
    starts the world only when this node will not miss its first instant.  On the wall clock
    (the real car) it does nothing.

    :param participant: the name physics_sim knows it by (``lockstep_wait_for``).
    :param answers_each_instant: whether physics_sim holds every instant until this node
        answers it (with DONE, or as the commander with its wheel_rpm/command).
    :param ready_when: a further condition of READY (the scenario tool's own readiness).
    :param on_ready: called once, when READY is first said (the world will be in lockstep).
    :param at_least_one: whether each endpoint needs a peer (False: those the graph knows, so
        a recorder's subscription to a topic nobody publishes does not hold the world).
    :param heard: for a node that records the others: the participants whose READY it has
        heard, said in its READY (physics_sim waits until it names every other one).
    """

    READY_PERIOD_S = 0.1

    def __init__(self, node: Node, participant: str, answers_each_instant: bool,
                 endpoints: Sequence[Publisher | Subscription],
                 ready_when: Callable[[], bool] = lambda: True,
                 on_ready: Callable[[], None] = lambda: None,
                 at_least_one: bool = True,
                 heard: Callable[[], Sequence[str]] | None = None) -> None:
        self.node = node
        self.heard = heard
        self.at_least_one = at_least_one
        self.participant = participant
        self.answers_each_instant = answers_each_instant
        self.endpoints = [e for e in endpoints if e is not None]
        self.ready_when = ready_when
        self.on_ready = on_ready
        self.said_ready = False
        self.on_sim_time = bool(node.get_parameter('use_sim_time').value)
        self.wall = Clock(clock_type=ClockType.STEADY_TIME)
        self.pub = self.timer = None
        if self.on_sim_time:
            self.pub = node.create_publisher(LockstepAck, topics.LOCKSTEP, LOCKSTEP_QOS)
            self.timer = node.create_timer(self.READY_PERIOD_S, self._say_ready,
                                           clock=self.wall)

    def _say_ready(self) -> None:
        if self.node.get_clock().now().nanoseconds > 0:      # the world has started
            self.node.destroy_timer(self.timer)
            self.timer = None
            return
        if matched(self.node, self.endpoints, self.at_least_one) and \
                matched(self.node, [self.pub]) and self.ready_when():
            msg = LockstepAck(participant=self.participant, kind=LockstepAck.READY,
                              answers_each_instant=self.answers_each_instant)
            if self.heard is not None:
                msg.lists_heard, msg.heard = True, list(self.heard())
            self.pub.publish(msg)
            if not self.said_ready:
                self.said_ready = True
                self.on_ready()

    def done(self, instant_ns: int) -> None:
        """Say that this node finished the sim instant ``instant_ns``."""
        if self.pub is not None:
            msg = LockstepAck(participant=self.participant, kind=LockstepAck.DONE)
            msg.header.stamp = rclpy.time.Time(nanoseconds=instant_ns).to_msg()
            self.pub.publish(msg)


class _StopRequest:
    """Set by SIGINT/SIGTERM; read by the spin loop between callbacks.

    rclpy's own handler shuts the context down at once from another thread, so a callback
    running then fails half-way: a publish, a wait set or a message conversion raises (seen as
    a supervisor exiting 1 on Ctrl-C, a RuntimeError out of ``take_message``).  A flag lets the
    callback at hand finish; the node is then destroyed and the context shut down in order.
    Only a flag: a handler that raised (KeyboardInterrupt) would land at an arbitrary bytecode.
    """

    def __init__(self) -> None:
        self.requested = False

    def __call__(self, signum: int, _frame: object) -> None:
        self.requested = True


#: Environment variable choosing the nodes' executor: ``events`` (default) or ``single``.
EXECUTOR_ENV = 'PMEDS_EXECUTOR'


def executor_choice() -> str:
    """Return the executor :data:`EXECUTOR_ENV` names; ValueError for an unknown one."""
    choice = os.environ.get(EXECUTOR_ENV, 'events')
    if choice not in ('events', 'single'):
        raise ValueError(f'{EXECUTOR_ENV}={choice!r}: expected "events" or "single"')
    return choice


def make_executor(context: Context | None = None) -> Executor:
    """Return the executor a node spins in, as :data:`EXECUTOR_ENV` says.

    ``events`` is rclpy's EventsExecutor (C++, in Jazzy since rclpy 7.1.4): at this graph's
    200 Hz rates a node takes a third to a half less CPU than in the SingleThreadedExecutor (in
    one hover: physics_sim 52 -> 28 %, supervisor 40 -> 22 % of a core; physics_sim alone in
    ``bench/bench_physics_sim.py``: 0.66 of it).  On two cores that is what keeps
    a sim-time timer on time: rclpy's clock subscription holds one message, so a node held off
    for more than a clock period misses a tick (under a 1 kHz cmd_vel flood the supervisor's
    5 ms periods ran late 0.85 % of the time instead of 5.3 %).
    Without it (an older rclpy) or with ``single`` the node spins in SingleThreadedExecutor.
    """
    if executor_choice() == 'events':
        try:
            from rclpy.experimental import EventsExecutor
        except ImportError:
            rclpy.logging.get_logger('pmeds_ros').warning(
                'rclpy has no EventsExecutor (older than 7.1.4): using SingleThreadedExecutor')
        else:
            return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


def spin_node(make_node: Callable[[], Node], args: list[str] | None = None) -> int:
    """Run one node the Jazzy way: init, spin, clean shutdown on Ctrl-C or SIGTERM.

    In the main thread SIGINT/SIGTERM end the spin loop within :data:`STOP_POLL_S` of the
    callback at hand; elsewhere (no signal handlers there) rclpy's default handling applies.

    A node with a ``finish(executor)`` method gets to spin once more after the stop request
    (the recorder drains its queues into the bag).

    A params file that is missing or not valid YAML, or bad ROS arguments, end it at once
    with one line on stderr and exit code 2; a params-file key meant for the node that the
    node does not declare is logged as a warning (:mod:`pmeds_ros.params_files`).

    A node that cannot be built (a bad parameter, an unknown executor) ends with one fatal
    line and exit code 1.  An exception raised by a callback while spinning is a bug, not
    bad configuration: it propagates with its traceback (the interpreter then exits 1).

    :returns: process exit code (1 when the node could not start; 2 for a broken params file
        or bad ROS arguments).
    """
    prog = os.path.basename(sys.argv[0]) or 'pmeds_ros'
    try:     # rcl's own error for these is a traceback; a typo in them, silence
        files = [(path, load_sections(path))
                 for path in params_file_paths(sys.argv if args is None else args)]
    except ParamsFileError as error:
        print(f'{prog}: {error}', file=sys.stderr)
        return 2
    stop = _StopRequest()
    own_signals = threading.current_thread() is threading.main_thread()
    if own_signals:
        for signum in (signal.SIGINT, signal.SIGTERM):
            signal.signal(signum, stop)
    try:
        rclpy.init(args=args, signal_handler_options=(
            SignalHandlerOptions.NO if own_signals else SignalHandlerOptions.ALL))
    except RCLError as error:            # bad ROS arguments: one line, not a traceback
        print(f'{prog}: {str(error).splitlines()[0]}', file=sys.stderr)
        return 2
    node = None
    try:
        try:
            node = make_node()
            executor = make_executor()
        except (ValueError, OSError, ParameterException) as err:   # bad configuration
            rclpy.logging.get_logger('pmeds_ros').fatal(str(err))
            return 1
        for warning in unknown_keys(files, node.get_fully_qualified_name(),
                                    node.list_parameters([], 0).names):
            node.get_logger().warning(warning)
        executor.add_node(node)
        while not stop.requested and executor.context.ok():
            executor.spin_once(timeout_sec=STOP_POLL_S)
        finish = getattr(node, 'finish', None)     # e.g. the recorder takes what is queued
        if finish is not None and executor.context.ok():
            finish(executor)
        executor.remove_node(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RCLError:
        # The context shut down under a running callback (by rclpy's own signal handling,
        # used off the main thread, or by another owner): part of the shutdown, not a failure.
        if node is None or node.context.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()
        try:
            rclpy.try_shutdown()
        except RCLError:   # shut down meanwhile by its other owner
            pass
    return 0

"""The test side of a graph: an observer node, a foreign publisher and flight helpers.

- :class:`Observer`: one rclpy node (own Context, wall time) that records what the graph
  publishes, calls the supervisor's services, sets parameters through
  ``rcl_interfaces/srv/SetParameters`` and publishes inputs.  Sim time is read from the
  messages' header stamps, so the observer never has to follow the 1 kHz ``clock``.
- :class:`ForeignPublisher`: a publisher in a DDS participant of its own.
- ``lift_off``, ``to_idle``, ``set_sim_faults``, ``wait_mode``: flying the simulated car.

Import through :mod:`graph_harness`, which re-exports all of it.
"""

from __future__ import annotations

import math
import time
from collections import deque
from typing import Any, Callable, Iterable

#: Mode numbers of pmeds_msgs/SupervisorStatus.
IDLE, LIFTOFF, HOVER, DRIVE, LANDING, FAULT, ESTOP = range(7)


# --- the observer ---------------------------------------------------------------------------

def stamp_s(msg: Any) -> float:
    """Return the sim (or wall) seconds of a message's header stamp."""
    s = msg.header.stamp
    return s.sec + s.nanosec * 1e-9


def rpm_of(msg: Any) -> tuple[float, float, float, float]:
    """Return the four wheel rpm of a WheelRpm, LF RF LR RR."""
    return (msg.left_front, msg.right_front, msg.left_rear, msg.right_rear)


class Observer:
    """Records the graph's topics, calls its services and sets its parameters.

    Records ``(wall_s, sim_s, msg)`` tuples, the newest ``keep`` of each topic
    (``keep_per_topic`` overrides it per topic).
    """

    TOPICS = ('wheel_rpm/command', 'wheel_rpm/measured', 'supervisor/status', 'gap',
              'sim/gap_truth', 'odom', 'diagnostics')

    def __init__(self, context, name: str = 'fault_observer', keep: int = 100_000,
                 keep_per_topic: dict[str, int] | None = None) -> None:
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import Odometry
        from pmeds_msgs.msg import GapState, SupervisorStatus, WheelRpm
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.node import Node

        # deep, as the recorder's: a stalled test process must not lose what it counts
        from pmeds_ros.nodes.recorder import RECORD_LATCHED_QOS, RECORD_QOS

        self.ctx = context
        self.t0 = time.monotonic()
        self.node = Node(name, context=context)
        sizes = {t: keep for t in self.TOPICS}
        sizes.update(keep_per_topic or {})
        self.records: dict[str, deque] = {t: deque(maxlen=max(1, int(sizes[t])))
                                          for t in self.TOPICS}
        types = {'wheel_rpm/command': WheelRpm, 'wheel_rpm/measured': WheelRpm,
                 'supervisor/status': SupervisorStatus, 'gap': GapState,
                 'sim/gap_truth': GapState, 'odom': Odometry, 'diagnostics': DiagnosticArray}
        for topic, msg_type in types.items():
            qos = RECORD_LATCHED_QOS if topic == 'supervisor/status' else RECORD_QOS
            self.node.create_subscription(msg_type, topic, self._recorder(topic), qos)
        #: (wall s, sim s, mode, faults) at every change of the supervisor's mode
        self.mode_changes: list[tuple[float, float, int, list[str]]] = []
        self.diag: dict[str, dict[str, str]] = {}       # status name -> key/values
        self.diag_level: dict[str, int] = {}
        self.diag_message: dict[str, str] = {}
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self._publishers: dict[tuple[str, type], Any] = {}
        self._clients: dict[tuple[str, type], Any] = {}
        self._steer_timer = None

    def _recorder(self, topic: str) -> Callable[[Any], None]:
        records = self.records[topic]

        def store(msg: Any) -> None:
            sim = stamp_s(msg) if hasattr(msg, 'header') else math.nan
            records.append((time.monotonic(), sim, msg))
            if topic == 'supervisor/status' and (
                    not self.mode_changes or self.mode_changes[-1][2] != msg.mode):
                self.mode_changes.append((time.monotonic(), sim, msg.mode, list(msg.faults)))
            if topic == 'diagnostics':
                for status in msg.status:
                    self.diag[status.name] = {kv.key: kv.value for kv in status.values}
                    self.diag_level[status.name] = status.level[0] if isinstance(
                        status.level, (bytes, bytearray)) else int(status.level)
                    self.diag_message[status.name] = status.message
        return store

    # -- spinning ---------------------------------------------------------------------------
    def spin(self, wall_s: float) -> None:
        """Spin for ``wall_s`` seconds of wall time."""
        end = time.monotonic() + wall_s
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.02, max(0.0, end - time.monotonic())))

    def spin_until(self, condition: Callable[[], bool], timeout: float) -> bool:
        """Spin until ``condition()`` holds or ``timeout`` wall seconds pass; return it."""
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if condition():
                return True
            self.executor.spin_once(timeout_sec=0.02)
        return condition()

    def sim_now(self) -> float:
        """Return the latest sim time seen (from sim/gap_truth, else odom), or -inf."""
        for topic in ('sim/gap_truth', 'odom'):
            if self.records[topic]:
                return self.records[topic][-1][1]
        return -math.inf

    def spin_sim(self, sim_s: float, timeout: float) -> bool:
        """Spin until the sim clock advanced ``sim_s`` seconds (False on wall timeout)."""
        self.spin_until(lambda: self.sim_now() > -math.inf, timeout)
        start = self.sim_now()
        return self.spin_until(lambda: self.sim_now() >= start + sim_s, timeout)

    # -- reading ----------------------------------------------------------------------------
    def latest(self, topic: str) -> Any:
        """Return the newest message of ``topic`` or None."""
        return self.records[topic][-1][2] if self.records[topic] else None

    def mode(self) -> int | None:
        """Return the supervisor's newest mode, or None."""
        status = self.latest('supervisor/status')
        return None if status is None else status.mode

    def since(self, topic: str, wall_s: float) -> list[tuple[float, float, Any]]:
        """Return the records of ``topic`` received after wall time ``wall_s``."""
        return [r for r in self.records[topic] if r[0] >= wall_s]

    def spin_sim_to(self, sim_s: float, timeout: float) -> bool:
        """Spin until the sim clock seen here reached ``sim_s`` (False on wall timeout)."""
        return self.spin_until(lambda: self.sim_now() >= sim_s, timeout)

    def fault_onset(self, since_wall: float, timeout: float) -> float:
        """Return the sim instant from which physics_sim's newly set faults act.

        physics_sim publishes diagnostics at the step after a parameter change, stamped with
        that step, and lists each active fault there: the first such message received after
        ``since_wall`` dates the onset.  A loaded observer takes in data from before it for
        seconds after the service call returned, so its own clock cannot.  Nor can a message
        stamped before the newest supervisor status received by ``since_wall``: that one
        listed the faults of an earlier test (a CI run dated a fault into the lift-off).
        """
        statuses = [s for w, s, _ in self.records['supervisor/status'] if w <= since_wall]
        since_sim = statuses[-1] if statuses else -math.inf

        def onset() -> float | None:
            for wall, sim, msg in self.records['diagnostics']:
                if wall >= since_wall and sim >= since_sim and any(
                        s.name.startswith('physics_sim: fault ') for s in msg.status):
                    return sim
            return None
        assert self.spin_until(lambda: onset() is not None, timeout), \
            'physics_sim reported no active fault'
        return onset()

    def modes_since_sim(self, sim_s: float) -> list[int]:
        """Return the supervisor modes from sim instant ``sim_s`` (the one in force first).

        A mode stamped at ``sim_s`` itself is the one in force then: under lockstep
        physics_sim takes a parameter change while it waits for the supervisor's answer at an
        instant, so a fault set as soon as HOVER was heard is stamped with HOVER's own instant
        (a CI run read that as a fault that came during the lift-off).
        """
        before = [m for _, s, m, _ in self.mode_changes if s <= sim_s][-1:]
        return before + [m for _, s, m, _ in self.mode_changes if s > sim_s]

    def modes_since(self, wall_s: float) -> list[int]:
        """Return the supervisor modes since ``wall_s`` (the one in force then first)."""
        before = [m for w, _, m, _ in self.mode_changes if w < wall_s][-1:]
        return before + [m for w, _, m, _ in self.mode_changes if w >= wall_s]

    def heave(self) -> float:
        """Return the newest true heave from sim/gap_truth in metres, or NaN."""
        truth = self.latest('sim/gap_truth')
        return math.nan if truth is None else truth.heave

    def diag_find(self, pattern: str) -> dict[str, dict[str, str]]:
        """Return the latest key/values of every diagnostic status naming ``pattern``."""
        return {name: kv for name, kv in self.diag.items() if pattern in name}

    # -- acting -----------------------------------------------------------------------------
    def publisher(self, topic: str, msg_type: type, qos: Any = None) -> Any:
        """Return a publisher of the observer node (created once per topic and type)."""
        from pmeds_ros.nodes.common import COMMAND_QOS
        key = (topic, msg_type)
        if key not in self._publishers:
            self._publishers[key] = self.node.create_publisher(msg_type, topic,
                                                               qos or COMMAND_QOS)
        return self._publishers[key]

    def call(self, service: str, srv_type: type, request: Any, timeout: float = 10.0,
             resend_s: float = 2.0) -> Any:
        """Call a service and return its first answer (AssertionError when none arrives).

        A request unanswered for ``resend_s`` is sent again, as the scenario tool does: after
        a restart the DDS graph still shows the SIGKILLed server (until its lease ends), so
        ``service_is_ready`` holds before our request writer has matched the new server, and
        a request sent then is lost (seen beside busy loops: a levitate the restarted
        supervisor never logged).  Only for idempotent services (all of the ones used here).
        """
        key = (service, srv_type)
        if key not in self._clients:
            self._clients[key] = self.node.create_client(srv_type, service)
        client = self._clients[key]
        assert self.spin_until(client.service_is_ready, timeout), f'no service {service}'
        deadline = time.monotonic() + timeout
        sent: list[Any] = []
        answered = None
        while answered is None and time.monotonic() < deadline:
            sent.append(client.call_async(request))
            self.spin_until(lambda: any(f.done() for f in sent),
                            min(resend_s, deadline - time.monotonic()))
            answered = next((f for f in sent if f.done()), None)
        for future in sent:
            if future is not answered:
                client.remove_pending_request(future)
        status = self.records['supervisor/status']
        age = f'{time.monotonic() - status[-1][0]:.1f} s ago' if status else 'never'
        assert answered is not None, \
            f'{service} did not answer {len(sent)} requests in {timeout:.0f} s ' \
            f'(last supervisor/status {age})'
        return answered.result()

    def levitate(self, on: bool, timeout: float = 10.0) -> Any:
        """Call ``supervisor/levitate``; return the SetBool response."""
        from std_srvs.srv import SetBool
        return self.call('supervisor/levitate', SetBool, SetBool.Request(data=on), timeout)

    def estop(self, timeout: float = 10.0) -> Any:
        """Call ``supervisor/estop``; return the Trigger response."""
        from std_srvs.srv import Trigger
        return self.call('supervisor/estop', Trigger, Trigger.Request(), timeout)

    def set_parameters(self, node: str, values: dict[str, Any], timeout: float = 10.0) -> list:
        """Set parameters of ``node`` through its SetParameters service; return the results."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter
        request = SetParameters.Request(parameters=[
            Parameter(name, value=value).to_parameter_msg() for name, value in values.items()])
        return list(self.call(f'/{node}/set_parameters', SetParameters, request,
                              timeout).results)

    def get_parameters(self, node: str, names: Iterable[str], timeout: float = 10.0) -> dict:
        """Read parameters of ``node`` through its GetParameters service."""
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python
        names = list(names)
        response = self.call(f'/{node}/get_parameters', GetParameters,
                             GetParameters.Request(names=names), timeout)
        return {n: parameter_value_to_python(v) for n, v in zip(names, response.values)}

    def steer(self, speed: float | None, yaw_rate: float = 0.0, rate_hz: float = 20.0) -> None:
        """Stream ``cmd_vel`` (wall ``rate_hz``) while spinning; ``None`` stops the stream."""
        from geometry_msgs.msg import Twist
        pub = self.publisher('cmd_vel', Twist)
        if self._steer_timer is not None:
            self.node.destroy_timer(self._steer_timer)
            self._steer_timer = None
        if speed is None:
            return
        msg = Twist()
        msg.linear.x, msg.angular.z = float(speed), float(yaw_rate)
        self._steer_timer = self.node.create_timer(1.0 / rate_hz, lambda: pub.publish(msg))

    def close(self) -> None:
        """Destroy the node and the executor."""
        self.executor.shutdown()
        self.node.destroy_node()


class ForeignPublisher:
    """A publisher in a DDS participant of its own (its own rclpy Context).

    Fast DDS refuses a second type for a topic inside one participant at creation, so a
    wrongly typed publisher must live in another participant, as another program's would.
    """

    def __init__(self, topic: str, msg_type: type, qos: Any = None,
                 domain_id: int | None = None) -> None:
        import rclpy
        from rclpy.context import Context
        from rclpy.node import Node

        from pmeds_ros.nodes.common import COMMAND_QOS
        self.ctx = Context()
        rclpy.init(context=self.ctx, domain_id=domain_id)
        self.node = Node('foreign_publisher', context=self.ctx)
        self.pub = self.node.create_publisher(msg_type, topic, qos or COMMAND_QOS)

    def matched(self) -> int:
        """Return how many subscriptions this publisher is matched with."""
        return self.pub.get_subscription_count()

    def close(self) -> None:
        """Destroy the node and shut the context down."""
        import rclpy
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.ctx)


# --- flying ---------------------------------------------------------------------------------

#: physics_sim's fault parameters at rest (no fault).
NO_SIM_FAULTS = {'fault.sensor_dead': '', 'fault.sensor_stuck': '',
                 'fault.sensor_bias_m': [0.0] * 4, 'fault.sensor_noise_factor': [1.0] * 4,
                 'fault.motor_failed': '', 'fault.motor_cap_rpm': [0.0] * 4}
WHEEL_LISTS = ('fault.sensor_dead', 'fault.sensor_stuck', 'fault.motor_failed')
RESTING_GAP_M = 0.005


def wait_mode(obs: Observer, modes: int | Iterable[int], timeout: float) -> bool:
    """Spin until the supervisor reports one of ``modes``."""
    wanted = {modes} if isinstance(modes, int) else set(modes)
    return obs.spin_until(lambda: obs.mode() in wanted, timeout)


def set_sim_faults(obs: Observer, **faults: Any) -> None:
    """Set physics_sim's ``fault.*`` parameters (names without the prefix); the rest cleared.

    Wheel lists are given as lists of names (the node types them dynamically: an empty
    string clears one, as an empty list has no ROS type).
    """
    values = dict(NO_SIM_FAULTS)
    for key, value in faults.items():
        name = f'fault.{key}'
        values[name] = (list(value) or '') if name in WHEEL_LISTS else [float(v) for v in value]
    results = obs.set_parameters('physics_sim', values)
    problems = [r.reason for r in results if not r.successful]
    assert not problems, problems


def to_idle(obs: Observer, timeout: float, quick: bool = False) -> None:
    """Bring the supervisor to IDLE: land, wait for a fault landing to finish, clear it.

    ``quick`` stops the motors with ``supervisor/estop`` instead (the simulated car drops
    onto its wheels): a fast reset between tests that do not look at the landing.
    """
    deadline = time.monotonic() + timeout
    if quick and obs.mode() not in (None, IDLE):
        obs.estop()
    while obs.mode() != IDLE:
        assert time.monotonic() < deadline, f'supervisor stuck in mode {obs.mode()}'
        if obs.mode() is not None:
            obs.levitate(False)
        obs.spin(0.5)


def lift_off(obs: Observer, timeout: float) -> float:
    """Lift off from IDLE and wait for HOVER with the car clear of its wheels; return wall t."""
    assert obs.spin_until(lambda: obs.mode() is not None and obs.sim_now() > 0.5, timeout), \
        'no supervisor status or no sim time'
    answer = None

    def up() -> bool:
        nonlocal answer
        answer = obs.levitate(True)
        if not answer.success:
            obs.spin(0.25)      # inputs not fresh yet: ask again soon, not in a tight loop
        return answer.success
    # (the supervisor's diagnostics carry the age of each input it holds)
    assert obs.spin_until(up, timeout), (
        f'lift-off refused: {answer.message if answer else ""}; last gap '
        f'{obs.latest("gap")}; {obs.diag_find("gap_estimator")}; '
        f'{obs.diag_find("supervisor")}')
    wait_mode(obs, (HOVER, FAULT, ESTOP), timeout)    # a failed lift-off fails at once
    assert obs.mode() == HOVER, \
        f'no HOVER: modes {obs.modes_since(0.0)}, status {obs.latest("supervisor/status")}'
    assert obs.spin_until(lambda: obs.heave() > RESTING_GAP_M + 0.0015, timeout)
    return time.monotonic()

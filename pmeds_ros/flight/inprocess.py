"""One flight in one process: the car, gap estimator, supervisor and scenario, no middleware.

:func:`fly` flies a scenario file (the ``scenario`` tool's format) with the very cores the
nodes wrap, stepped in the order the lockstep graph steps them (docs/lockstep.md), so that
its ``wheel_rpm/command`` is the graph's at every instant.  One control instant ``t`` (every
``1 / clock_rate_hz`` of sim time, 5 ms by default):

1. physics_sim steps the car from the last instant to ``t`` with the command it holds (the
   answer to the last instant, through its command gate and motor faults), then "publishes"
   what falls due at ``t``: measured rpm, odometry and gap truth at their rates (100 Hz: every
   second instant), then the four height readings (their ranges rounded to float32, as
   sensor_msgs/Range carries them);
2. the supervisor takes the measured rpm and odometry of ``t`` as received at ``t``;
3. the gap estimator fuses the heights of ``t``; the supervisor takes the estimate at ``t``
   and steps ``t``: its command is stamped ``t`` and acts from ``t`` to the next instant;
4. the scenario acts on ``t`` having seen that step's mode, the odometry and the estimate of
   ``t``: its Twist and service calls reach the supervisor at ``t`` (used from the next step;
   a ``levitate`` is judged at the instant of the last step), its fault settings reach
   physics_sim before it steps past ``t``.

Stamps are converted as the messages convert them (``sec + nanosec * 1e-9`` for a header,
``nanoseconds * 1e-9`` for a node's clock), so even the floats agree.  What the graph does
that this does not: its recorder, diagnostics and wall-clock pacing (none of which changes
a flight in lockstep), and the supervisor's wait for a late estimate, which in the graph
gives up only when a node stalls for ``lockstep_gap_wait_s`` (then the flights differ).

Use from a notebook::

    from pmeds_ros.flight import fly
    result = fly('paper_closed_loop', overrides={'car.mass_kg': 11.0}, seed=1)
    result.figures['touchdown_sink_m_s'], result.failure
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from pmeds_ros.control.inputs import GapInput
from pmeds_ros.control.supervisor import Supervisor
from pmeds_ros.control.supervisor_params import CAR_SPECS, SUPERVISOR_PARAMS
from pmeds_ros.edw.model import EDW_PARAMS
from pmeds_ros.estimation.config import EstimatorConfig, SPECS as ESTIMATOR_SPECS
from pmeds_ros.estimation.estimator import GapEstimator, RangeReading
from pmeds_ros.params import load_params_file, merged
from pmeds_ros.physics.car import ALL_CAR_PARAMS
from pmeds_ros.sim.faults import FAULT_PARAMS
from pmeds_ros.sim.runtime import SIM_PARAMS
from pmeds_ros.sim.world import SimWorld
from pmeds_ros.timing import stamp_seconds
from pmeds_ros.tools.bag_series import BagSeries, Series
from pmeds_ros.tools.run_summary import summarize
from pmeds_ros.tools.scenario_steps import load_scenario, Scenario
from pmeds_ros.tools.sequencer import Observed, Sequencer

#: The nodes whose parameters a flight takes, and the specs each declares (their cores').
NODE_SPECS: dict[str, tuple] = {
    'physics_sim': tuple(ALL_CAR_PARAMS) + tuple(SIM_PARAMS) + tuple(FAULT_PARAMS),
    'gap_estimator': tuple(ESTIMATOR_SPECS),
    'supervisor': tuple(SUPERVISOR_PARAMS) + tuple(CAR_SPECS) + tuple(EDW_PARAMS),
}
#: The supervisor node's own rate (it must step every clock instant, as in the graph).
SUPERVISOR_RATE_HZ = 200.0
TWIST_PERIOD_NS = 50_000_000     # the scenario tool re-publishes its Twist every 50 ms
STATUS_PERIOD_NS = 100_000_000   # the supervisor's status at 10 Hz besides every change
SPEED_BAND = 0.05                # time to speed: within 5 % of the target ...
SPEED_HOLD_S = 2.0               # ... held this long (the supervisor issue's definition)


def known_names() -> set[str]:
    """Return every parameter name some node of a flight declares."""
    return {s.name for specs in NODE_SPECS.values() for s in specs}


def node_values(config: str | Path | None = None,
                overrides: Mapping[str, Any] | None = None) -> dict[str, dict[str, Any]]:
    """Return each node's parameter values as the graph's nodes would have them.

    :param config: a params file (the ``config:=`` of ``bringup``); None: every node bare.
    :param overrides: ``{name: value}`` laid over every node that declares ``name``, as a
        ``/**`` key would be were it not for the file's node sections (it wins over those).
    :raises ValueError: for a name no node declares.
    """
    overrides = dict(overrides or {})
    unknown = sorted(set(overrides) - known_names())
    if unknown:
        raise ValueError(f'no node of a flight declares {", ".join(unknown)}')
    out = {}
    for node, specs in NODE_SPECS.items():
        from_file = load_params_file(config, node) if config else {}
        names = {s.name for s in specs}
        values = merged(specs, from_file)
        values.update({k: v for k, v in overrides.items() if k in names})
        out[node] = values
    return out


def _stamp_s(t_ns: int) -> float:
    """Return a header stamp of ``t_ns`` in seconds, as ``nodes.common.stamp_s`` reads it."""
    return stamp_seconds(*divmod(t_ns, 1_000_000_000))


@dataclass
class FlightResult:
    """What one flight did.

    :ivar commands: ``{stamp ns: four rpm}``, the supervisor's (or open loop the scenario's)
        ``wheel_rpm/command`` at every instant it answered.
    :ivar mode_changes: ``(stamp ns, mode)`` at each change of the supervisor's mode.
    :ivar series: the run as a bag's series (what ``report`` reads from a bag).
    :ivar figures: ``report``'s summary figures (None where the run cannot tell), plus
        ``time_to_speed_s``, ``overshoot_pct``, ``target_speed_m_s`` (:func:`speed_figures`)
        and ``completed`` (1: every step finished).
    :ivar failure: why the scenario failed, or None.
    :ivar sim_s: sim seconds flown.
    :ivar faults_seen: every fault the supervisor reported, in order.
    """

    commands: dict[int, np.ndarray]
    mode_changes: list[tuple[int, int]]
    series: BagSeries
    figures: dict[str, float | None]
    failure: str | None
    sim_s: float
    faults_seen: list[str] = field(default_factory=list)


class _Log:
    """Rows of each series as the recorder would take them (stamp ns, values).

    Each series is one flat list (stamp, values, stamp, values ...): one array of floats is
    made of it at the end several times faster than of a list of row tuples.
    """

    def __init__(self) -> None:
        self.rows: dict[str, list] = {k: [] for k in (
            'gap', 'gap_truth', 'rpm_command', 'rpm_measured', 'odom', 'status', 'cmd_vel')}
        self.columns = {
            'gap': ('left_front', 'right_front', 'left_rear', 'right_rear', 'heave',
                    'heave_rate', 'pitch', 'roll', 'valid'),
            'gap_truth': ('left_front', 'right_front', 'left_rear', 'right_rear', 'heave',
                          'heave_rate', 'pitch', 'roll', 'valid'),
            'rpm_command': ('left_front', 'right_front', 'left_rear', 'right_rear'),
            'rpm_measured': ('left_front', 'right_front', 'left_rear', 'right_rear'),
            'odom': ('vx', 'vy', 'wz', 'x', 'y', 'z'),
            'status': ('mode', 'target_speed', 'measured_speed', 'target_yaw_rate', 'faults'),
            'cmd_vel': ('linear_x', 'angular_z'),
        }

    def add(self, kind: str, t_ns: int, values: Sequence[float]) -> None:
        rows = self.rows[kind]
        rows.append(t_ns)
        rows.extend(values)

    def series(self, topics: Mapping[str, str]) -> BagSeries:
        starts = [r[0] for r in self.rows.values() if r]
        t0 = min(starts) if starts else 0
        out = {}
        for kind, rows in self.rows.items():
            names = self.columns[kind]
            if rows:
                arr = np.array(rows, dtype=float).reshape(-1, len(names) + 1)
                t = (arr[:, 0] - t0) * 1e-9
                cols = {n: arr[:, i + 1] for i, n in enumerate(names)}
            else:
                t, cols = np.zeros(0), {}
            out[kind] = Series(topics[kind], t, cols)
        return BagSeries(Path('<in-process>'), out, {}, t0 * 1e-9)


def speed_figures(series: BagSeries) -> dict[str, float | None]:
    """Return time to speed and overshoot of the run's largest forward Twist.

    ``time_to_speed_s``: from the first Twist of that speed to the first time from which the
    speed stays within 5 % of it for 2 s; ``overshoot_pct``: the peak speed over it while it
    is the target (None without such a Twist, or never reached).
    """
    cmd, odom = series.get('cmd_vel'), series.get('odom')
    out: dict[str, float | None] = {'time_to_speed_s': None, 'overshoot_pct': None,
                                    'target_speed_m_s': None}
    if cmd is None or odom is None:
        return out
    target = float(np.max(cmd['linear_x']))
    if not target > 0.0:
        return out
    out['target_speed_m_s'] = target
    on = cmd['linear_x'] == target
    start = float(cmd.t[np.argmax(on)])
    after = cmd.t > start
    off = after & ~on
    end = float(cmd.t[np.argmax(off)]) if off.any() else float(odom.t[-1])
    t, v = odom.t, odom['vx']
    window = (t >= start) & (t <= end)
    if window.any():
        out['overshoot_pct'] = 100.0 * (float(v[window].max()) / target - 1.0)
    ok = np.abs(v - target) <= SPEED_BAND * target
    for i in np.flatnonzero((t >= start) & ok):
        hold = (t >= t[i]) & (t <= t[i] + SPEED_HOLD_S)
        if t[hold][-1] >= t[i] + SPEED_HOLD_S - 0.02 and ok[hold].all():
            out['time_to_speed_s'] = float(t[i] - start)
            break
    return out


class InProcessFlight:
    """The graph's cores wired as the graph wires them; :meth:`run` flies the scenario.

    :param scenario: a parsed scenario, a named one or a YAML file.
    :param values: each node's parameters (:func:`node_values`).
    :param seed: physics_sim's seed (sensor noise); None: the one in ``values``.
    """

    def __init__(self, scenario: Scenario | str, values: Mapping[str, Mapping[str, Any]],
                 seed: int | None = None) -> None:
        self.scenario = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
        sim_v = dict(values['physics_sim'])
        if seed is not None:
            sim_v['seed'] = int(seed)
        self.sim_values = sim_v
        self.world = SimWorld(sim_v)
        self.sim, self.gate = self.world.sim, self.world.gate
        self.instant_ns = self.world.clock_period * self.world.step_ns
        if abs(1e9 / self.instant_ns - SUPERVISOR_RATE_HZ) > 1e-6 and \
                self.scenario.needs_supervisor:
            raise ValueError(f'the supervisor steps at {SUPERVISOR_RATE_HZ:g} Hz: '
                             f'clock_rate_hz must be that too, got {sim_v["clock_rate_hz"]}')
        sensors = self.sim.sensors
        self.min_range = float(np.float32(sensors.min_range))
        self.max_range = float(np.float32(sensors.max_range))
        est_config = EstimatorConfig.from_params(values['gap_estimator'])
        self.estimator = GapEstimator(est_config)
        self.poll_ns = int(round(est_config.sensor_timeout * 1e9))
        self.closed_loop = self.scenario.needs_supervisor
        self.supervisor = Supervisor(dict(values['supervisor'])) if self.closed_loop else None
        self.sequencer = Sequencer(self.scenario)
        self.seen = Observed()
        self.gap_seen = False
        self.log = _Log()
        self.commands: dict[int, np.ndarray] = {}
        self.mode_changes: list[tuple[int, int]] = []
        self._last_status_key: tuple | None = None
        self._last_status_ns = -STATUS_PERIOD_NS
        self._t0_ns: int | None = None
        self._last_twist_ns = -TWIST_PERIOD_NS
        self.faults_seen: list[str] = []
        if self.supervisor is not None:
            self._status(0, force=True)

    # --- physics_sim ----------------------------------------------------------------------
    def set_faults(self, settings: Mapping[str, Any]) -> None:
        """Set physics_sim ``fault.*`` parameters, as a parameter call between instants."""
        self.world.set_faults(settings)

    def _advance_instant(self) -> list[str]:
        """Step to the next instant as physics_sim does; return what is due at it."""
        world = self.world
        if world.push_pending:
            world.push()
        remaining = world.clock_period - world.steps % world.clock_period
        due: list[str] = []
        while remaining > 0:
            n = min(remaining, world.steps_to_event())
            due = world.advance(n)
            remaining -= n
        return due

    # --- the instant ----------------------------------------------------------------------
    def _status(self, t_ns: int, force: bool = False, status: Any = None) -> None:
        status = self.supervisor.status() if status is None else status
        key = (status.mode, status.phase, tuple(status.faults))
        changed = key != self._last_status_key
        if not (force or changed or t_ns - self._last_status_ns >= STATUS_PERIOD_NS):
            return
        if changed and (not self.mode_changes or self.mode_changes[-1][1] != status.mode):
            self.mode_changes.append((t_ns, int(status.mode)))
        for fault in status.faults:
            if fault not in self.faults_seen:
                self.faults_seen.append(fault)
        self._last_status_key = key
        self._last_status_ns = t_ns
        self.seen.mode = int(status.mode)
        self.seen.faults = tuple(status.faults)
        self.log.add('status', t_ns, (float(status.mode), status.target_speed,
                                      status.measured_speed, status.target_yaw_rate,
                                      float(len(status.faults))))

    def _publish_state(self, t_ns: int, due: list[str]) -> None:
        """Hand this instant's messages to the estimator and supervisor, in the graph's order."""
        snap = self.world.snapshots.read()
        sup, log = self.supervisor, self.log
        now = t_ns * 1e-9                             # a node's clock: nanoseconds * 1e-9
        if 'measured' in due:
            rpm = snap.wheel_rpm
            log.add('rpm_measured', t_ns, rpm)
            if sup is not None:
                sup.set_measured_rpm(now, rpm, measured_at=_stamp_s(t_ns))
        if 'odom' in due:
            vx, vy, _ = snap.velocity_base
            wz = snap.angular_velocity_base[2]
            log.add('odom', t_ns, (vx, vy, wz, *snap.position))
            if sup is not None:
                sup.set_odom(now, vx, wz, vy)
            self.seen.speed = float(vx)
        if 'gap_truth' in due:
            log.add('gap_truth', t_ns, (*snap.gap_m, snap.heave, snap.heave_rate, snap.pitch,
                                        snap.roll, 1.0))
            if not self.gap_seen:
                self.seen.heave = float(snap.heave)
        if self.poll_ns > 0 and t_ns % self.poll_ns == 0:   # the estimator node's quiet timer
            estimate = self.estimator.poll(now)
            if estimate is not None:
                self._take_gap(t_ns, estimate)
        if 'height' in due:
            readings = self.world.snapshots.sample_sensors(snap, t_ns * 1e-9)
            stamp, lo, hi = _stamp_s(t_ns), self.min_range, self.max_range
            add = self.estimator.add_reading
            # sensor_msgs/Range carries float32: the four rounded in one call
            for i, value in enumerate(np.array(readings, dtype=np.float32).tolist()):
                for estimate in add(i, RangeReading(value, stamp, lo, hi), now):
                    self._take_gap(t_ns, estimate)

    def _take_gap(self, t_ns: int, e) -> None:
        """Take an estimate as the supervisor takes a GapState (every field of it)."""
        gaps = [e.left_front, e.right_front, e.left_rear, e.right_rear]
        self.log.add('gap', t_ns, (*gaps, e.heave, e.heave_rate, e.pitch, e.roll,
                                   float(e.valid)))
        self.gap_seen = True
        self.seen.heave = float(e.heave)
        if self.supervisor is not None:
            self.supervisor.set_gap(t_ns * 1e-9, GapInput(
                gaps, e.heave, e.heave_rate, e.pitch, e.pitch_rate, e.roll, e.roll_rate,
                bool(e.valid)))

    def _command(self, t_ns: int, rpm) -> None:
        # the supervisor's update and the sequencer hand out copies: kept as they are
        rpm = np.asarray(rpm, dtype=float)
        self.commands[t_ns] = rpm
        self.log.add('rpm_command', t_ns, rpm.tolist())
        self.gate.offer(rpm, self.world.now_ns * 1e-9)   # as physics_sim takes a command

    def _scenario(self, t_ns: int) -> bool:
        """Let the scenario act on the instant; return False once it has ended."""
        if self._t0_ns is None:
            self._t0_ns = t_ns
        elapsed_ns = t_ns - self._t0_ns
        out = self.sequencer.update(elapsed_ns * 1e-9, self.seen)
        sup = self.supervisor
        for call in out.calls:
            if call.service == 'levitate':
                ok, message = sup.levitate(bool(call.value), None)
            else:
                ok, message = sup.estop()
                rpm, _ = sup.update(t_ns * 1e-9)      # the node steps at once on an e-stop
                self._status(t_ns)
                self._command(t_ns, rpm)
            self.sequencer.answer(call.id, ok, message)
            self._status(t_ns, force=True)            # the node publishes it on each call
        if out.twist is not None and elapsed_ns - self._last_twist_ns >= TWIST_PERIOD_NS:
            self._last_twist_ns = elapsed_ns
            self.log.add('cmd_vel', t_ns, (float(out.twist[0]), float(out.twist[1])))
            if sup is not None:
                sup.set_twist(t_ns * 1e-9, float(out.twist[0]), float(out.twist[1]))
        if not self.closed_loop and out.rpm is not None:
            self._command(t_ns, out.rpm)
        for settings in out.faults:
            self.set_faults(settings)
        return not (out.done or out.failure)

    def run(self, max_sim_s: float | None = None) -> FlightResult:
        """Fly until the scenario ends (or ``max_sim_s``, default its timeouts' sum + 10 s)."""
        limit_s = (self.scenario.sim_seconds + 10.0) if max_sim_s is None else max_sim_s
        limit_ns = int(round(limit_s * 1e9))
        t_ns = 0
        while t_ns < limit_ns:
            due = self._advance_instant()
            t_ns = self.world.now_ns
            if self.supervisor is None:
                # open loop the scenario is the commander: it acts on the clock of t, before
                # the state messages of t reach it
                going = self._scenario(t_ns)
                self._publish_state(t_ns, due)
            else:
                self._publish_state(t_ns, due)
                rpm, status = self.supervisor.update(t_ns * 1e-9)
                self._status(t_ns, status=status)
                self._command(t_ns, rpm)
                going = self._scenario(t_ns)
            if not going:
                break
        return self.result(t_ns)

    def result(self, t_ns: int) -> FlightResult:
        """Return the flight so far."""
        from pmeds_ros.tools.bag_series import SERIES_TOPICS
        series = self.log.series(SERIES_TOPICS)
        figures: dict[str, float | None] = {r.key: r.run for r in
                                            summarize(series, self.sim_values)}
        figures.update(speed_figures(series))
        failure = self.sequencer.failure
        if failure is None and not self.sequencer.done:
            failure = f'not finished within {t_ns * 1e-9:.2f} s of sim time'
        figures['completed'] = 0.0 if failure else 1.0
        return FlightResult(self.commands, self.mode_changes, series, figures, failure,
                            t_ns * 1e-9, self.faults_seen)


def fly(scenario: Scenario | str, config: str | Path | None = None,
        overrides: Mapping[str, Any] | None = None, seed: int | None = None,
        max_sim_s: float | None = None) -> FlightResult:
    """Fly one scenario in this process; see the module docstring.

    :param scenario: a parsed scenario, a named one (``paper_closed_loop``) or a YAML file.
    :param config: a params file as ``bringup config:=`` takes it; None: the installed
        prototype's (``config/prototype.yaml``), '' : every node bare.
    :param overrides: parameter values laid over every node that declares them.
    :param seed: physics_sim's seed (the sensor noise); None: the config's (default 0).
    :param max_sim_s: stop after this much sim time even if the scenario has not ended.
    """
    if config is None:
        from pmeds_ros.tools.graph import config_dir
        config = config_dir() / 'prototype.yaml'
    values = node_values(config or None, overrides)
    return InProcessFlight(scenario, values, seed).run(max_sim_s)

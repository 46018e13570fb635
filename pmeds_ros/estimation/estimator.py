"""Air gaps at the four EDWs from four height sensors: screening, gating, fusion, health.

Readings become gaps under their sensors, a plane filter fuses them into heave, pitch and
roll, and the gaps are read off the plane at the EDWs.  Why a reading is rejected and how
late readings are fused: docs/models.md.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from pmeds_ros.conventions import N_WHEELS, plane_gap, plane_jacobian, WHEELS
from pmeds_ros.estimation.config import EstimatorConfig
from pmeds_ros.estimation.cycles import SensorCycles
from pmeds_ros.estimation.kalman import N_STATES, PLANE, PlaneFilter
from pmeds_ros.estimation.kernels import gated_height_update, predict_gated_height_update
from pmeds_ros.timing import BackwardJump

#: Why a reading was not used, in the order diagnostics list them.
REASONS: tuple[str, ...] = ('no_reading', 'out_of_range', 'stale', 'stuck', 'outlier',
                            'future')
#: A reading stamped further ahead of the clock than this is refused as ``future`` (s):
#: the node's clock may trail the stamps by its /clock delivery, never by this much.
FUTURE_TOLERANCE_S = 0.5

#: Spread of what a plane fit leaves unknown at a (re)start, as motion of a wheel's gap:
#: its rate (m/s), its acceleration (m/s^2) or the level it swings about (m).  Generous: the
#: filter learns them within a few updates.
_START_RATE_STD = 0.05
_START_ACC_STD = 5.0
_START_LEVEL_STD = 1.0e-3
#: What :meth:`GapEstimator._widen` adds when several sensors disagree with the model at once:
#: a wheel's gap rate (m/s), the level it swings about (m) or its acceleration (m/s^2).
_WIDEN_RATE_STD = 0.01
_WIDEN_LEVEL_STD = 5.0e-4
_WIDEN_ACC_STD = 1.0
#: Innovations beyond this many standard deviations, two on one side in one update, mean the
#: model trails the car.
_DRIFT_SIGMA = 3.0
#: Beyond this uncertainty the filter has lost the plane and waits for a fresh fit.
_LOST_HEAVE_STD_M = 0.02
_LOST_ANGLE_STD_RAD = 0.2


@dataclass(frozen=True)
class RangeReading:
    """One height reading with the limits its sensor declares (sensor_msgs/Range)."""

    range_m: float
    stamp_s: float
    min_range_m: float = 0.0
    max_range_m: float = math.inf

    def __init__(self, range_m: float, stamp_s: float, min_range_m: float = 0.0,
                 max_range_m: float = math.inf) -> None:
        # Four per sensor cycle: as GapEstimate's, filling __dict__ at once.
        self.__dict__.update(range_m=range_m, stamp_s=stamp_s, min_range_m=min_range_m,
                             max_range_m=max_range_m)


@dataclass(frozen=True)
class GapEstimate:
    """The estimate at one instant, field for field as pmeds_msgs/GapState."""

    stamp_s: float
    left_front: float
    right_front: float
    left_rear: float
    right_rear: float
    heave: float
    heave_rate: float
    pitch: float
    pitch_rate: float
    roll: float
    roll_rate: float
    valid: bool
    sensors_used: int

    def __init__(self, stamp_s: float, left_front: float, right_front: float,
                 left_rear: float, right_rear: float, heave: float, heave_rate: float,
                 pitch: float, pitch_rate: float, roll: float, roll_rate: float, valid: bool,
                 sensors_used: int) -> None:
        # One per update: filling __dict__ at once costs a fifth of the generated frozen
        # __init__, which calls object.__setattr__ field by field.  (@dataclass keeps a
        # class's own __init__; eq, repr, hash and frozenness are as generated.)
        self.__dict__.update(
            stamp_s=stamp_s, left_front=left_front, right_front=right_front,
            left_rear=left_rear, right_rear=right_rear, heave=heave, heave_rate=heave_rate,
            pitch=pitch, pitch_rate=pitch_rate, roll=roll, roll_rate=roll_rate, valid=valid,
            sensors_used=sensors_used)

    @property
    def gaps(self) -> tuple[float, float, float, float]:
        """Return the four air gaps in wheel order (m)."""
        return tuple(getattr(self, w) for w in WHEELS)


#: GapState field names carried by :class:`GapEstimate` (everything but the stamp).
MESSAGE_FIELDS: tuple[str, ...] = tuple(f.name for f in fields(GapEstimate))[1:]


def vertical_gap(range_m: float, mount_offset_m: float, pitch: float, roll: float) -> float:
    """Return the vertical gap under a sensor from its range along body -z.

    The face sits ``mount_offset_m`` above the magnets' lowest surface along body z, so the
    range is ``gap / (cos(pitch) cos(roll)) + mount_offset_m``.
    """
    return (range_m - mount_offset_m) * math.cos(pitch) * math.cos(roll)


class GapEstimator:
    """Fuse four height sensors into air gaps, chassis heave, pitch, roll and their rates."""

    def __init__(self, config: EstimatorConfig, compiled: bool | None = None) -> None:
        """Create an estimator that starts on the first update with three good readings.

        :param compiled: run the Kalman filter's compiled kernels (default: when numba is
            there); False runs its numpy reference.
        """
        self.config = config
        self._xs = config.sensor_xy[:, 0].copy()
        self._ys = config.sensor_xy[:, 1].copy()
        self._h = plane_jacobian(self._xs, self._ys)
        self._h_rows = self._h.tolist()          # plain floats for the per-reading arithmetic
        self._h_arrays = list(self._h)           # each sensor's row, not re-sliced per reading
        self._sensor_xy = config.sensor_xy.tolist()
        self._wheel_xy = config.wheel_xy.tolist()
        self._offsets = config.mount_offset.tolist()
        self._noise_var = config.noise_std ** 2
        self._compiled = compiled
        self._gate2 = config.gate_sigma ** 2
        # read for every reading: attribute chains through the config cost
        self._stuck_after = config.stuck_after_repeats
        self._late_window = config.late_window
        self.restarts = 0
        self.not_a_plane = 0             # (re)starts refused: four readings on no one plane
        #: ``{reason: [count per sensor]}`` of rejected readings since start.
        self.rejections: dict[str, list[int]] = {r: [0] * N_WHEELS for r in REASONS}
        self.clock = BackwardJump()      # a restarted simulator sets the clock back
        self._start_afresh()

    def _start_afresh(self) -> None:
        """Forget every reading and the filter state (the counters stay)."""
        config = self.config
        self.filter = PlaneFilter(*config.process(), compiled=self._compiled)
        self.initialised = False
        self._time = -math.inf          # time of the filter state (s)
        self.cycles: SensorCycles[RangeReading] = SensorCycles(
            config.sensor_timeout, backlog_timeout_s=config.late_window)
        self._last_accepted = [-math.inf] * N_WHEELS
        self._last_update = -math.inf    # when update() last ran (s)
        self._bad_updates = 0            # successive updates with two or more outliers
        self._since_start = 0
        self._last_range = [math.nan] * N_WHEELS
        self._repeats = [0] * N_WHEELS

    def _check_clock(self, now_s: float) -> None:
        """Start afresh when the clock went back: every time held is from another time line."""
        if self.clock.check(now_s):
            self._start_afresh()

    # -- feeding -----------------------------------------------------------------------------

    def add_reading(self, sensor: int, reading: RangeReading,
                    now_s: float) -> list[GapEstimate]:
        """Take one sensor's reading; return the estimates of every update it completes.

        An update runs once every live sensor has a reading queued (see
        :class:`~pmeds_ros.estimation.cycles.SensorCycles`).

        :param sensor: index in wheel order.
        :param reading: the reading.
        :param now_s: current time on the clock of the stamps (s).
        """
        if self.clock.check(now_s):
            self._start_afresh()
        stamp = reading.stamp_s
        if now_s > 0.0 and stamp > now_s + FUTURE_TOLERANCE_S:
            # Taken as the newest data it would make every other sensor look silent.  (A
            # clock at 0 has not started: sim time before its first message; then the
            # readings' own stamps are all there is to go by.)
            self.rejections['future'][sensor] += 1
            return []
        cycles = self.cycles
        cycles.add(sensor, reading, stamp, now_s)
        if not cycles.ready():
            return []                            # three readings in four: cheaply done
        done = [self._update(now_s)]             # the clock was checked above
        while cycles.ready():
            done.append(self._update(now_s))
        return done

    def poll(self, now_s: float) -> GapEstimate | None:
        """Update when every sensor has gone quiet: nothing fused or queued for a timeout.

        For a node's timer: while any reading flows, updates come from the readings.

        :returns: the (then invalid) estimate, or None.
        """
        self._check_clock(now_s)
        if any(self.cycles.queues) or now_s - self._last_update <= self.config.sensor_timeout \
                or now_s - self.cycles.data_time <= self.config.max_delivery_delay:
            return None     # readings still flow, if late: they will bring the update
        return self._update(now_s)

    # -- the update --------------------------------------------------------------------------

    def update(self, now_s: float) -> GapEstimate:
        """Fuse the pending readings and return the estimate (also with none pending).

        :param now_s: current time on the clock of the readings' stamps (s).
        """
        self._check_clock(now_s)
        return self._update(now_s)

    def _update(self, now_s: float) -> GapEstimate:
        self._last_update = now_s
        good = []
        cycle_time = -math.inf
        cycles, screen = self.cycles, self._screen
        for i, readings in enumerate(cycles.take()):
            if not readings:
                if cycles.silent(i):
                    self.rejections['stale'][i] += 1
                continue
            for reading in readings:
                stamp = reading.stamp_s
                if stamp > cycle_time and math.isfinite(stamp):
                    cycle_time = stamp
                reason = screen(i, reading)
                if reason:
                    self.rejections[reason][i] += 1
                else:
                    good.append((stamp, i, reading.range_m))
        good.sort()
        used = self._fuse(good) if self.initialised else self._start(good)
        if self.initialised:
            self._advance(min(cycle_time, now_s))
            if not self._tracking():
                self.initialised = False
                used = 0
        return self._estimate(now_s, used)

    def _advance(self, cycle_time: float) -> None:
        """Predict the filter on to the cycle's time where its readings did not take it.

        A cycle whose readings were all refused (four dead sensors send NaN on time) still
        moves the estimate on, so sensor loss is judged at the cycle's time and the estimate
        turns invalid; otherwise it would stay at the last accepted reading, valid for ever.
        Capped at the node's clock: a refused reading's stamp from the future moves nothing.
        """
        if math.isfinite(cycle_time) and cycle_time > self._time:
            self.filter.predict(cycle_time - self._time)
            self._time = cycle_time

    def _screen(self, sensor: int, reading: RangeReading) -> str | None:
        r = reading.range_m
        repeats = self._repeats
        if r == self._last_range[sensor]:
            repeats[sensor] += 1
        else:
            self._last_range[sensor], repeats[sensor] = r, 0
        if 0 < self._stuck_after <= repeats[sensor] and math.isfinite(r):
            return 'stuck'
        stamp = reading.stamp_s
        if math.isnan(r) or not math.isfinite(stamp):
            return 'no_reading'
        # REP 117: -inf / +inf mean below min_range / above max_range.  A driver that leaves
        # the limits unset (both 0) declares no interval: then only infinities are refused.
        lo, hi = reading.min_range_m, reading.max_range_m
        if math.isinf(r) or (lo < hi and not lo <= r <= hi):
            return 'out_of_range'
        if stamp < self._time - self._late_window:   # too old to be of use
            return 'stale'
        return None

    def _fuse(self, good: list[tuple[float, int, float]]) -> int:
        """Apply screened readings in time order, each through the gate; return how many."""
        kf, h, off = self.filter, self._h_arrays, self._offsets
        used = 0
        rejected = []
        drift = [0, 0]                  # readings beyond _DRIFT_SIGMA below / above the model
        base = None
        for stamp, i, range_m in good:
            step = None                 # (F, Q) of a predict the update call makes first
            if stamp > self._time:
                if base is None or not kf.compiled:
                    kf.predict(stamp - self._time)
                else:                   # a spread cycle: predict and update in one call
                    step = kf.matrices(stamp - self._time)
                self._time = stamp
            elif stamp < self._time:
                # Out of sequence (a late topic of a DDS burst): fused at its own time.
                if self._fuse_late(i, range_m, self._time - stamp):
                    self._last_accepted[i] = max(self._last_accepted[i], stamp)
                    used += 1
                else:
                    rejected.append((stamp, i, range_m))
                if abs(kf.last_z) > _DRIFT_SIGMA:
                    drift[kf.last_z > 0.0] += 1
                continue
            if base is None:
                # The exact plane once per update; within one update the plane moves by
                # microns, so the sensors' predicted gaps follow it through the Jacobian.
                base = kf.x[:3].tolist()
                sin_pitch, cos_pitch, sin_roll = \
                    math.sin(base[1]), math.cos(base[1]), math.sin(base[2])
            # plane_gap() of one point in scalar math (numpy costs microseconds per call)
            x_i, y_i = self._sensor_xy[i]
            base_gap = base[0] - x_i * sin_pitch + y_i * cos_pitch * sin_roll
            if step is not None:
                kf.last_z, accepted = predict_gated_height_update(
                    *step, kf.x, kf.P, h[i], self._noise_var, self._gate2, range_m, off[i],
                    base_gap, *base)
            elif kf.compiled:           # the innovation below and the update in one call
                kf.last_z, accepted = gated_height_update(
                    kf.x, kf.P, h[i], self._noise_var, self._gate2, range_m, off[i],
                    base_gap, *base)
            else:
                heave, pitch, roll = kf.x[:3].tolist()
                _, hx, hy = self._h_rows[i]
                predicted = (base_gap + (heave - base[0]) + hx * (pitch - base[1])
                             + hy * (roll - base[2]))
                innovation = vertical_gap(range_m, off[i], pitch, roll) - predicted
                accepted = kf.gated_update(h[i], self._noise_var, innovation, self._gate2)
            if accepted:
                self._last_accepted[i] = stamp
                used += 1
            else:
                rejected.append((stamp, i, range_m))
            if abs(kf.last_z) > _DRIFT_SIGMA:
                drift[kf.last_z > 0.0] += 1
        if len(rejected) >= 2 or drift[0] >= 2 or drift[1] >= 2:
            # Several sensors far off at once, on one side or beyond the gate: the levels
            # moved faster than the model lets them (lift-off, touchdown, an rpm step).  Widen
            # what the model knows of levels and rates and try the rejected readings again;
            # a restart stays the last resort.  (Noise alone puts two of four readings beyond
            # _DRIFT_SIGMA on one side about once in 10^5 updates.)
            self._widen()
            still = []
            for stamp, i, range_m in rejected:
                if self._fuse_late(i, range_m, self._time - stamp):
                    self._last_accepted[i] = max(self._last_accepted[i], stamp)
                    used += 1
                else:
                    still.append((stamp, i, range_m))
            rejected = still
        for _, i, _ in rejected:
            self.rejections['outlier'][i] += 1
        outliers = len(rejected)
        self._since_start += 1
        self._bad_updates = self._bad_updates + 1 if outliers >= 2 else 0
        if self._bad_updates >= self.config.reset_after_updates and len(good) >= 3:
            # Most sensors disagree with the model, persistently: the car moved in a way the
            # model did not expect (a touchdown, a knock).  Believe the sensors and restart.
            self.restarts += 1
            return self._start(good, restart=True)
        return used

    def _widen(self) -> None:
        """Add uncertainty to the rates and to the levels (or accelerations)."""
        per_axis = 1.0 / self.config.lever_arms()
        third = _WIDEN_LEVEL_STD if self.config.process_model == 'oscillator' \
            else _WIDEN_ACC_STD
        p = self.filter.P
        p[3:6, 3:6] += np.diag(np.square(_WIDEN_RATE_STD * per_axis))
        p[6:, 6:] += np.diag(np.square(third * per_axis))

    def _fuse_late(self, sensor: int, range_m: float, delay: float) -> bool:
        """Gate and fuse a reading taken ``delay`` seconds before the filter's time."""
        kf = self.filter
        back, q = kf.retrodiction(delay)
        then = back[PLANE] @ kf.x                     # the plane when the reading was taken
        heave, pitch, roll = then.tolist()
        predicted = float(plane_gap(heave, pitch, roll, self._xs[sensor:sensor + 1],
                                    self._ys[sensor:sensor + 1])[0])
        h = self._h[sensor]
        innovation = vertical_gap(range_m, self._offsets[sensor], pitch, roll) - predicted
        noise_var = self._noise_var + float(h @ q[PLANE, PLANE] @ h)
        return kf.gated_update(h @ back[PLANE], noise_var, innovation, self._gate2)

    def _start(self, good: list[tuple[float, int, float]], restart: bool = False) -> int:
        """(Re)start the filter from a least-squares plane through three or more readings.

        Four readings must lie on one plane (within the gate): a sensor that is off from the
        start cannot be told from the other three by the readings alone, so the filter waits,
        invalid, rather than lock onto a wrong three.  A restart in flight from four readings
        on one plane is valid at once: the plane is known as well as the sensors tell it (a
        gap of estimates mid-flight would cost more than a few updates of unknown rates).
        """
        self.initialised = False
        # One reading per sensor, its newest (a lagging sensor may bring several per cycle).
        good = sorted({i: (stamp, i, r) for stamp, i, r in good}.values())
        if len(good) < 3:
            return 0
        idx = [i for _, i, _ in good]
        ranges = [r for _, _, r in good]
        h = self._h[idx]
        plane = np.zeros(3)
        for _ in range(3):         # Gauss-Newton on the exact plane and tilt correction
            gaps = np.array([vertical_gap(r, self._offsets[i], plane[1], plane[2])
                             for r, i in zip(ranges, idx)])
            residual = gaps - plane_gap(*plane, self._xs[idx], self._ys[idx])
            plane = plane + np.linalg.lstsq(h, residual, rcond=None)[0]
        misfit = gaps - plane_gap(*plane, self._xs[idx], self._ys[idx])
        if float(misfit @ misfit) > self._gate2 * self._noise_var:
            self.not_a_plane += 1
            return 0
        self.filter.reset(*self._start_state(plane, self._noise_var * np.linalg.inv(h.T @ h)))
        self._time = max(s for s, _, _ in good)
        for i in idx:
            self._last_accepted[i] = self._time
        self.initialised = True
        four = restart and len(good) == N_WHEELS
        self._since_start = self.config.settle_updates if four else 0
        self._bad_updates = 0
        return len(good)

    def _start_state(self, plane: np.ndarray,
                     plane_cov: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Return the filter's start from a plane fit: rates zero, levels at the plane."""
        levels = self.config.process_model == 'oscillator'
        third_std = _START_LEVEL_STD if levels else _START_ACC_STD
        per_axis = 1.0 / self.config.lever_arms()
        x = np.zeros(N_STATES)
        x[PLANE] = plane
        if levels:
            x[6:] = plane
        cov = np.diag(np.concatenate((np.zeros(3), np.square(_START_RATE_STD * per_axis),
                                      np.square(third_std * per_axis))))
        cov[PLANE, PLANE] = plane_cov
        return x, cov

    def _tracking(self) -> bool:
        """Return False when the state is not finite or its plane has become unknown."""
        total, v_heave, v_pitch, v_roll = self.filter.health()
        if not math.isfinite(total):
            return False
        angle_max = _LOST_ANGLE_STD_RAD ** 2
        return (0.0 <= v_heave < _LOST_HEAVE_STD_M ** 2 and 0.0 <= v_pitch < angle_max
                and 0.0 <= v_roll < angle_max)

    # -- reading the result ------------------------------------------------------------------

    def sensors_lost(self, now_s: float) -> list[bool]:
        """Return, per sensor, whether none of its readings was accepted within the timeout.

        Measured on the readings' own time while they flow (a late executor or a late DDS
        delivery loses nothing), on ``now_s`` once the newest reading trails it by
        ``max_delivery_delay``.
        """
        data_time = self.cycles.data_time
        return self._lost_at(now_s if now_s - data_time > self.config.max_delivery_delay
                             else data_time)

    def _lost_at(self, ref_s: float) -> list[bool]:
        timeout = self.config.sensor_timeout
        return [ref_s - t > timeout for t in self._last_accepted]

    def sensor_age(self, now_s: float) -> list[float]:
        """Return the age of each sensor's newest reading by its stamp, accepted or not (s).

        ``inf`` for a sensor never heard from.
        """
        return [now_s - t for t in self.cycles.last_stamp]

    def _estimate(self, now_s: float, used: int) -> GapEstimate:
        if not self.initialised:
            return GapEstimate(self._time if math.isfinite(self._time) else now_s,
                               *([0.0] * 10), valid=False, sensors_used=0)
        heave, pitch, roll, heave_rate, pitch_rate, roll_rate = self.filter.x[:6].tolist()
        # plane_gap() at the wheels in scalar math, unrolled (numpy costs microseconds)
        sin_pitch, cos_pitch, sin_roll = math.sin(pitch), math.cos(pitch), math.sin(roll)
        (x0, y0), (x1, y1), (x2, y2), (x3, y3) = self._wheel_xy
        # At the estimate's own time: catching up on queued cycles, the newest reading is
        # ahead of the estimate, and the sensors are judged as they were at its time.
        config = self.config
        valid = self._since_start >= config.settle_updates
        if valid:
            quiet = now_s - self.cycles.data_time > config.max_delivery_delay
            ref_s, timeout = (now_s if quiet else self._time), config.sensor_timeout
            lost = 0                              # _lost_at(), counted
            for t in self._last_accepted:
                if ref_s - t > timeout:
                    lost += 1
            valid = lost <= 1
        return GapEstimate(self._time, heave - x0 * sin_pitch + y0 * cos_pitch * sin_roll,
                           heave - x1 * sin_pitch + y1 * cos_pitch * sin_roll,
                           heave - x2 * sin_pitch + y2 * cos_pitch * sin_roll,
                           heave - x3 * sin_pitch + y3 * cos_pitch * sin_roll,
                           heave, heave_rate, pitch, pitch_rate, roll, roll_rate, valid, used)


def warm_up(config: EstimatorConfig, cycles: int = 3) -> int:
    """Run a throwaway estimator through a few updates of resting readings.

    A process's first updates load the compiled kernels and warm what Python caches (its
    second update took 12 ms on an idle machine, and at a busy world's start the first
    estimate came after the supervisor's 0.25 s lockstep wait had given up): a node does this
    before it says READY, so that its first estimate is on time.

    :returns: the number of updates run (one per cycle).
    """
    estimator = GapEstimator(config)
    updates = 0
    for k in range(1, cycles + 1):
        stamp = 0.005 * k
        for sensor in range(N_WHEELS):
            updates += len(estimator.add_reading(sensor, RangeReading(0.02, stamp, 0.0, 1.0),
                                                 stamp))
    return updates

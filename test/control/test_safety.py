"""The fault monitor's lag rule and the command history it reads."""

import math

import numpy as np
import pytest

from pmeds_ros.control.inputs import Stamped
from pmeds_ros.control.safety import CommandHistory, FaultMonitor, SustainedPeak


def test_the_band_holds_every_command_in_force_during_the_window():
    history = CommandHistory(keep_s=0.3)
    for k in range(100):                        # 0, 10, ..., 990 rpm at 0.00 ... 0.99 s
        history.add(k * 0.01, np.full(4, 10.0 * k))
    lo, hi = history.band(0.805, 0.9)
    assert lo == [800.0] * 4                    # in force at the window's start (sent 0.80)
    assert hi == [900.0] * 4
    lo, hi = history.band(0.995, 2.0)           # after the last: the last one
    assert lo == hi == [990.0] * 4
    assert history.band(0.0, 0.5) is None       # older than keep_s: forgotten
    history.clear()
    assert history.band(0.0, 1.0) is None


def test_a_band_of_a_steady_command_with_one_spike_holds_the_spike():
    history = CommandHistory(keep_s=0.5)
    for k in range(60):
        history.add(k * 0.005, np.array([-3000.0, -3000.0, 3000.0, 3000.0 + (k == 30) * 500]))
    lo, hi = history.band(0.1, 0.2)
    assert hi == [-3000.0, -3000.0, 3000.0, 3500.0] and lo[3] == 3000.0


def _monitor(**fall):
    return FaultMonitor(gap_timeout=1.0, odom_timeout=1.0, rpm_timeout=1.0,
                        rpm_error_max=400.0, rpm_error_time=0.2,
                        rpm_lag_max=200.0, rpm_lag_time=0.05, **fall)


#: the fall rule as the prototype has it
FALL = {'rpm_fall_max': 50.0, 'rpm_fall_rate': 500.0, 'rpm_fall_time': 0.02}


def _lagging(monitor, measured, band, seconds):
    rpm = Stamped()
    faults = []
    for k in range(int(round(seconds / 0.005)) + 1):
        t = k * 0.005
        rpm.set(t, np.array(measured))
        faults = monitor.check(t, Stamped(), Stamped(), rpm, np.array(band[1]), False,
                               followed=band)
    return [f for f in faults if 'rpm far' in f]


def test_a_measurement_outside_the_followed_commands_for_the_lag_time_is_a_stuck_wheel():
    band = ([3000.0, -3000.0, 3000.0, 3000.0], [3100.0, -2900.0, 3100.0, 3100.0])
    inside = [3050.0, -2950.0, 3050.0, 2850.0]          # the last 150 rpm below: tolerated
    assert _lagging(_monitor(), inside, band, 1.0) == []
    behind = [3050.0, -2950.0, 2750.0, 3050.0]          # left rear 250 rpm below the band
    monitor = _monitor()
    assert _lagging(monitor, behind, band, 0.045) == []  # not for rpm_lag_time_s yet
    assert _lagging(monitor, behind, band, 0.05) == ['left_rear rpm far from command']
    assert monitor.stuck.tolist() == [False, False, True, False]


def test_without_a_band_only_the_command_error_counts():
    monitor = _monitor()
    behind = [3050.0, -2950.0, 2750.0, 3050.0]           # 350 from the command: < 400
    band = ([3100.0, -2900.0, 3100.0, 3100.0], [3100.0, -2900.0, 3100.0, 3100.0])
    rpm = Stamped()
    for k in range(100):
        rpm.set(k * 0.005, np.array(behind))
        assert monitor.check(k * 0.005, Stamped(), Stamped(), rpm, np.array(band[1]),
                             False) == ['gap estimate stale']
    assert math.isnan(monitor.lag_since[2]) and not monitor.stuck.any()


def test_a_long_history_keeps_only_its_window():
    history = CommandHistory(keep_s=0.1)
    for k in range(1000):
        history.add(k * 0.005, np.full(4, float(k)))
    lo, hi = history.band(4.9, 4.995)
    assert lo == [980.0] * 4 and hi == [999.0] * 4


def _moving(monitor, left_rear, band, seconds):
    """Feed a left rear measured at ``left_rear(t)`` (rpm, rpm/s); return its FAULT's time."""
    rpm = Stamped()
    for k in range(int(round(seconds / 0.005)) + 1):
        t = k * 0.005
        value, rate = left_rear(t)
        rpm.set(t, np.array([3050.0, -2950.0, value, 3050.0]))
        faults = monitor.check(t, Stamped(), Stamped(), rpm, np.array(band[1]), False,
                               followed=band, rates=[0.0, 0.0, rate, 0.0])
        if 'left_rear rpm far from command' in faults:
            return t
    return None


BAND = ([3000.0, -3000.0, 3000.0, 3000.0], [3100.0, -2900.0, 3100.0, 3100.0])


def test_a_wheel_falling_away_from_its_commands_is_found_before_the_lag_rule_would():
    # A capped motor ramps down at its set-point ramp (4000 rpm/s): 50 rpm below the band
    # after 12.5 ms, found 20 ms later; the lag rule alone: 200 rpm (50 ms) + 50 ms.
    def capped(t):
        return 3000.0 - 4000.0 * t, -4000.0
    found = _moving(_monitor(**FALL), capped, BAND, 0.2)
    assert found is not None and 0.03 <= found <= 0.04
    assert _moving(_monitor(), capped, BAND, 0.2) >= 0.1


def test_a_late_motor_moving_toward_its_commands_is_not_falling_away():
    # Measured 190 rpm below the band and catching up (a graph that lags, a ramp it is still
    # following): no FAULT from the fall rule; nor from a slow drift away, 150 rpm below.
    def catching_up(t):
        return 3000.0 - 190.0 * math.exp(-t / 0.03), 190.0 / 0.03 * math.exp(-t / 0.03)
    assert _moving(_monitor(**FALL), catching_up, BAND, 0.2) is None
    assert _moving(_monitor(**FALL), lambda t: (2900.0 - 300.0 * t, -300.0), BAND, 0.2) \
        is None


def test_the_lag_and_fall_peaks_keep_the_largest_distance_held_in_flight():
    monitor = _monitor(**FALL)
    # 10 -> 20 rpm below the band over 0.1 s: held for the fall rule's 0.02 s, 18 rpm; for
    # the lag rule's 0.05 s, 15.
    _moving(monitor, lambda t: (2990.0 - 100.0 * t, -1000.0), BAND, 0.1)
    assert monitor.fall_peak.peak[2] == pytest.approx(18.0, abs=0.01)
    assert monitor.lag_peak.peak[2] == pytest.approx(15.0, abs=0.01)
    assert monitor.lag_peak.largest() == (monitor.lag_peak.peak[2], 2)
    assert [monitor.lag_peak.peak[i] for i in (0, 1, 3)] == [0.0, 0.0, 0.0]
    # A sample is in force until the next: 20 rpm held from 0.1 to 0.2 s, 500 not yet.
    monitor.lag_peak.add(0.2, [0.0, 0.0, 500.0, 0.0])
    assert monitor.lag_peak.peak[2] == pytest.approx(20.0, abs=0.01)
    monitor.reset_peaks()
    assert monitor.lag_peak.peak == [0.0] * 4 and monitor.fall_peak.peak == [0.0] * 4


def test_a_series_broken_off_out_of_flight_does_not_carry_a_sample_across_the_gap():
    peak = SustainedPeak(0.05)
    for k in range(20):                               # 30 rpm held in flight
        peak.add(k * 0.005, [30.0, 0.0, 0.0, 0.0])
    peak.restart()                                    # landing, IDLE ...: no samples
    peak.add(5.0, [100.0, 0.0, 0.0, 0.0])             # next flight's first sample
    assert peak.peak[0] == pytest.approx(30.0)        # the peak kept, 100 not held yet
    assert peak.running

"""The paper's open-loop schedules: breakpoints and signs (DESIGN §2, §5)."""

import numpy as np
import pytest

from pmeds_ros.conventions import LF, LR, RF, RR
from pmeds_ros.paper.schedules import SCHEDULES, get_schedule


def test_41_reaches_600_rpm_at_3_s_with_hover_signs():
    rpm = get_schedule('4.1').rpm(3.0)
    np.testing.assert_allclose(rpm, [-600.0, -600.0, 600.0, 600.0])
    np.testing.assert_allclose(get_schedule('4.1').rpm(20.0)[LR], 4000.0)


@pytest.mark.parametrize('t, front, rear', [
    (0.5, 0.0, 0.0), (8.0, 3500.0, 3500.0), (9.5, 3500.0, 3250.0), (11.0, 3500.0, 3000.0),
    (14.0, 3500.0, 4000.0), (16.9, 3500.0, 4000.0)])
def test_42_breakpoints(t, front, rear):
    rpm = get_schedule('4.2').rpm(t)
    assert rpm[LF] == pytest.approx(-front) and rpm[RF] == pytest.approx(-front)
    assert rpm[LR] == pytest.approx(rear) and rpm[RR] == pytest.approx(rear)


def test_43_repeats_42_then_brakes_and_returns_to_hover():
    t = np.linspace(0.0, 17.0, 171)
    np.testing.assert_allclose(get_schedule('4.3').rpm(t), get_schedule('4.2').rpm(t))
    s = get_schedule('4.3')
    assert s.rpm(20.0)[RR] == pytest.approx(4500.0)
    np.testing.assert_allclose(s.rpm(25.0), [-3500.0, -3500.0, 3500.0, 3500.0])


def test_array_time_gives_rows_of_four():
    for s in SCHEDULES.values():
        rpm = s.rpm(np.linspace(0.0, s.duration_s, 50))
        assert rpm.shape == (50, 4)
        assert np.all(rpm[:, [LF, RF]] <= 0.0) and np.all(rpm[:, [LR, RR]] >= 0.0)


def test_unknown_schedule_names_the_known_ones():
    with pytest.raises(KeyError, match='4.1'):
        get_schedule('9.9')

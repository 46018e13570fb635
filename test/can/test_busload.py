"""Bus load arithmetic against the figures in DESIGN section 7."""

import pytest

from pmeds_ros.can.busload import bus_load, frame_bits_worst_case, vesc_traffic


def test_worst_case_frame_sizes():
    assert frame_bits_worst_case(4) == 120
    assert frame_bits_worst_case(8) == 160
    assert frame_bits_worst_case(8, extended=False) == 135
    assert 500000 // frame_bits_worst_case(4) == 4166
    with pytest.raises(ValueError, match='0-8 data bytes'):
        frame_bits_worst_case(9)


def test_design_figure_12_percent_at_50_hz_and_ours_at_100_hz():
    # DESIGN: four motors, SET_RPM and STATUS at 50 Hz, STATUS_4/5 at 5 Hz: about 12 %.
    assert bus_load(vesc_traffic(command_rate=50.0)) == pytest.approx(0.1248)
    # Our default re-sends at 100 Hz: 4 x 100 x 120 + 4 x 50 x 160 + 8 x 5 x 160 bit/s.
    assert bus_load(vesc_traffic()) == pytest.approx(86400 / 500000)

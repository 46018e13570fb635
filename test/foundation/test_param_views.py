"""Typed parameter views: ``p.working_rpm`` instead of ``values['working_rpm']``."""

import dataclasses

import pytest

from pmeds_ros.params import ParamSpec, view_type

SPECS = (ParamSpec('rate_hz', 200.0, 'rate'), ParamSpec('names', ('a', 'b'), 'names'),
         ParamSpec('car.mass_kg', 9.2, 'mass'), ParamSpec('car.aux.stiffness_n_m', 2e5, 'k'),
         ParamSpec('enabled', True, 'on'))


def test_a_view_reads_values_by_attribute_with_defaults_for_the_missing():
    view = view_type(SPECS, 'Example')
    p = view.of({'rate_hz': 100.0, 'car.mass_kg': 10.0, 'names': ['x'], 'unknown': 1})
    assert p.rate_hz == 100.0 and p.names == ('x',) and p.enabled is True
    assert p.car.mass_kg == 10.0 and p.car.aux.stiffness_n_m == 2e5
    assert [f.type for f in dataclasses.fields(view)][:3] == [float, tuple, bool]


def test_a_view_is_read_only_and_knows_only_its_parameters():
    p = view_type(SPECS, 'Example').of({})
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.rate_hz = 1.0
    with pytest.raises(AttributeError):
        p.rate                                       # a typo fails at once, not later

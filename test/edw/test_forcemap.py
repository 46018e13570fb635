"""The tabulated force map the kernel uses matches the EDW model it was built from."""

from pathlib import Path

import numpy as np
import pytest

from pmeds_ros.edw.forcemap import build_force_map, force_map_for, map_error, map_forces
from pmeds_ros.edw.model import make_edw_model
from pmeds_ros.params import load_params_file

CONFIG = Path(__file__).resolve().parents[2] / 'config'


@pytest.mark.parametrize('model', ['thin_sheet', 'finite_plate'])
def test_map_matches_the_physical_models(model):
    values = load_params_file(CONFIG / 'prototype.yaml')
    edw = make_edw_model(values, model=model)
    fmap = build_force_map(edw)
    assert map_error(edw, fmap, samples=1500) < 2e-4   # relative to the largest force


def test_full_size_map_matches_too():
    values = load_params_file(CONFIG / 'full_size.yaml')
    edw = make_edw_model(values)
    fmap = force_map_for(values)
    peak = np.max(np.abs(edw.forces(np.linspace(0, 6000, 61), 0.0, 0.0, 0.04).lift_n))
    assert map_error(edw, fmap, samples=800) < 2e-4
    assert peak > 1e4


def test_map_keeps_the_signs_and_limits_of_the_model():
    values = load_params_file(CONFIG / 'prototype.yaml')
    fmap = force_map_for(values)
    lift, thrust, lateral = map_forces(fmap, np.array([-3500.0, 0.0, 3500.0, 3500.0]),
                                       0.0, np.array([0.0, 0.0, 0.0, 0.5]), 0.012)
    assert thrust[0] < 0.0 < thrust[2] and thrust[1] == 0.0 and lift[1] == 0.0
    assert lift[0] == pytest.approx(lift[2]) and lateral[3] < 0.0
    # absurd inputs give finite forces
    out = map_forces(fmap, np.array([1e12, -1e12, 0.0]), 0.0, 0.0,
                     np.array([-1.0, 1e9, np.nan]))
    assert all(np.all(np.isfinite(o)) for o in out)


def test_map_is_cached_per_model_configuration():
    values = load_params_file(CONFIG / 'prototype.yaml')
    assert force_map_for(values) is force_map_for(dict(values))
    other = force_map_for({**values, 'edw.model': 'finite_plate'})
    assert other is not force_map_for(values)

"""Shared fixtures of the supervisor-core tests: the prototype's parameters and force model."""

from pathlib import Path

import pytest

from pmeds_ros.edw.model import make_edw_model
from pmeds_ros.params import load_params_file

CONFIG = Path(__file__).resolve().parents[2] / 'config' / 'prototype.yaml'


@pytest.fixture(scope='session')
def car_values():
    """Return the prototype's flat parameters (car, EDW) from config/prototype.yaml."""
    return load_params_file(CONFIG)


@pytest.fixture(scope='session')
def edw_model(car_values):
    """Return the configured EDW force model."""
    return make_edw_model(car_values)

"""The Foxglove layout file: current, every panel placed, every path a field of a served type."""

from __future__ import annotations

import json

import pytest

from pmeds_ros.live import cdr
from pmeds_ros.live.channels import served_topics
from pmeds_ros.live.layout import layout, main, message_paths, panels
from rosproc import REPO

FILE = REPO / 'config' / 'foxglove' / 'pmeds.json'


def test_the_layout_file_is_current():
    assert main(['--check', str(FILE)]) == 0, 'run python -m pmeds_ros.live.layout ' + str(FILE)
    data = json.loads(FILE.read_text())
    assert set(panels(data['layout'])) == set(data['configById'])


@pytest.mark.parametrize('ns', ['', '/car1'])
def test_every_message_path_is_a_field_of_a_served_topic(ns):
    types = {c.topic: c.type_name for c in served_topics(lambda t: f'{ns}/{t}')}
    data = layout(ns)
    paths = message_paths(data)
    assert len(paths) >= 15
    for path in paths:
        topic, *fields = path.split('.')
        assert topic in types, path
        msg = cdr.default(types[topic])
        for name in fields:
            assert hasattr(msg, name), path
            msg = getattr(msg, name)
    config = data['configById']
    assert config['Teleop!drive']['topic'] == f'{ns}/cmd_vel'
    assert {config[k]['serviceName'] for k in config if k.startswith('CallService')} == {
        f'{ns}/supervisor/levitate', f'{ns}/supervisor/estop'}
    assert set(config['3D!car']['topics']) == {f'{ns}/scene', f'{ns}/tf'}
    assert config['3D!car']['followTf'] == 'base_link'

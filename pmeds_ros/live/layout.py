"""The Foxglove layout of the car (``config/foxglove/pmeds.json``), built from data (no rclpy).

The file is Foxglove's layout format as the app exports and imports it (``configById``: each
panel's settings under ``<PanelType>!<id>``; ``layout``: the tree of splits).  It opens the
3D car, the gaps, rpm commanded against measured, speed target against measured, the mode's
transitions, the faults and diagnostics, a Teleop panel on ``cmd_vel`` and buttons for lift
off, land and e-stop.  Every message path in it names a served topic and a field of its type
(:func:`message_paths`; a test checks them against the definitions)::

    python -m pmeds_ros.live.layout config/foxglove/pmeds.json          # write it
    python -m pmeds_ros.live.layout --check config/foxglove/pmeds.json  # exit 1 if stale
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys
from typing import Any

from pmeds_ros.conventions import WHEELS

_SHORT = dict(zip(WHEELS, ('LF', 'RF', 'LR', 'RR')))
_COLOURS = dict(zip(WHEELS, ('#4e98e2', '#f5774d', '#61cbff', '#f7df71')))


def _series(path: str, label: str, colour: str | None = None,
            dashed: bool = False) -> dict[str, Any]:
    series = {'value': path, 'enabled': True, 'timestampMethod': 'receiveTime',
              'label': label}
    if colour:
        series['color'] = colour
    if dashed:
        series['lineSize'] = 1
    return series


def _plot(title: str, series: list[dict[str, Any]], y_label: str) -> dict[str, Any]:
    return {'foxglovePanelTitle': title, 'paths': series, 'showLegend': True,
            'legendDisplay': 'top', 'showXAxisLabels': True, 'showYAxisLabels': True,
            'isSynced': True, 'xAxisVal': 'timestamp', 'followingViewWidth': 20,
            'yAxisLabel': y_label}


def _service(title: str, name: str, payload: str, colour: str) -> dict[str, Any]:
    return {'foxglovePanelTitle': title, 'serviceName': name, 'requestPayload': payload,
            'layout': 'vertical', 'buttonText': title, 'buttonColor': colour,
            'buttonTooltip': f'{name} {payload}'}


def layout(ns: str = '') -> dict[str, Any]:
    """Return the layout for a car in namespace ``ns`` ('' or ``/car1``)."""
    t = {name: f'{ns}/{name}' for name in (
        'scene', 'tf', 'gap', 'wheel_rpm/command', 'wheel_rpm/measured', 'supervisor/status',
        'odom', 'cmd_vel', 'diagnostics', 'supervisor/levitate', 'supervisor/estop')}
    config = {
        '3D!car': {
            'foxglovePanelTitle': 'Car (gaps magnified)',
            'followTf': 'base_link', 'followMode': 'follow-pose',
            'cameraState': {'distance': 1.2, 'perspective': True, 'phi': 60, 'thetaOffset': 45,
                            'targetOffset': [0, 0, 0], 'target': [0, 0, 0],
                            'targetOrientation': [0, 0, 0, 1], 'fovy': 45, 'near': 0.01,
                            'far': 100},
            'scene': {'enableStats': False},
            'transforms': {'showLabel': False, 'axisScale': 0.3},
            'topics': {t['scene']: {'visible': True}, t['tf']: {'visible': True}},
            'layers': {'grid': {'visible': True, 'frameLocked': True, 'label': 'Grid',
                                'instanceId': 'grid', 'layerId': 'foxglove.Grid',
                                'frameId': 'odom', 'size': 10, 'divisions': 100,
                                'lineWidth': 0.5, 'color': '#248eff40',
                                'position': [0, 0, -0.011], 'rotation': [0, 0, 0]}},
        },
        'Plot!gaps': _plot('Air gaps (m)', [
            _series(f'{t["gap"]}.{w}', _SHORT[w], _COLOURS[w]) for w in WHEELS] + [
            _series(f'{t["gap"]}.heave', 'heave', '#ffffff')], 'm'),
        'Plot!rpm': _plot('Wheel rpm: measured, commanded (thin)', [
            _series(f'{t["wheel_rpm/measured"]}.{w}', _SHORT[w], _COLOURS[w]) for w in WHEELS]
            + [_series(f'{t["wheel_rpm/command"]}.{w}', f'{_SHORT[w]} cmd', _COLOURS[w],
                       dashed=True) for w in WHEELS], 'rpm'),
        'Plot!speed': _plot('Speed (m/s)', [
            _series(f'{t["supervisor/status"]}.target_speed', 'target', '#f7df71'),
            _series(f'{t["supervisor/status"]}.measured_speed', 'measured', '#4e98e2'),
            _series(f'{t["odom"]}.twist.twist.linear.x', 'odom', '#61cbff', dashed=True)],
            'm/s'),
        'StateTransitions!mode': {
            'foxglovePanelTitle': 'Mode', 'isSynced': True, 'xAxisRange': 60,
            'paths': [{'value': f'{t["supervisor/status"]}.mode_name', 'label': 'mode',
                       'enabled': True, 'timestampMethod': 'receiveTime'}]},
        'RawMessages!faults': {'foxglovePanelTitle': 'Faults',
                               'topicPath': f'{t["supervisor/status"]}.faults',
                               'diffEnabled': False, 'diffMethod': 'custom',
                               'diffTopicPath': '', 'showFullMessageForDiff': False,
                               'expansion': 'all'},
        'DiagnosticSummary!diag': {'foxglovePanelTitle': 'Diagnostics',
                                   'topicToRender': t['diagnostics'], 'minLevel': 0,
                                   'pinnedIds': [], 'hardwareIdFilter': '',
                                   'sortByLevel': True},
        'Teleop!drive': {
            'foxglovePanelTitle': 'Drive (live_view client_publish:=true)',
            'topic': t['cmd_vel'], 'publishRate': 10,
            'upButton': {'field': 'linear-x', 'value': 0.3},
            'downButton': {'field': 'linear-x', 'value': -0.3},
            'leftButton': {'field': 'angular-z', 'value': 0.5},
            'rightButton': {'field': 'angular-z', 'value': -0.5},
            'stopButton': {'field': 'linear-x', 'value': 0.0},
            'autoSendStopOnRelease': True},
        'CallService!liftoff': _service('Lift off', t['supervisor/levitate'],
                                        '{"data": true}', '#2e9d4b'),
        'CallService!land': _service('Land', t['supervisor/levitate'], '{"data": false}',
                                     '#d98a1c'),
        'CallService!estop': _service('E-STOP', t['supervisor/estop'], '{}', '#d12e2e'),
    }
    buttons = {'first': 'CallService!liftoff', 'second': {
        'first': 'CallService!land', 'second': 'CallService!estop', 'direction': 'row',
        'splitPercentage': 50}, 'direction': 'row', 'splitPercentage': 33}
    left = {'first': '3D!car', 'second': {
        'first': 'Teleop!drive', 'second': buttons, 'direction': 'row',
        'splitPercentage': 40}, 'direction': 'column', 'splitPercentage': 70}
    plots = {'first': 'Plot!gaps', 'second': {
        'first': 'Plot!rpm', 'second': 'Plot!speed', 'direction': 'column',
        'splitPercentage': 55}, 'direction': 'column', 'splitPercentage': 33}
    status = {'first': 'StateTransitions!mode', 'second': {
        'first': 'RawMessages!faults', 'second': 'DiagnosticSummary!diag',
        'direction': 'column', 'splitPercentage': 35}, 'direction': 'column',
        'splitPercentage': 30}
    tree = {'first': left, 'second': {'first': plots, 'second': status, 'direction': 'row',
                                      'splitPercentage': 62},
            'direction': 'row', 'splitPercentage': 45}
    return {'configById': config, 'globalVariables': {}, 'userNodes': {},
            'playbackConfig': {'speed': 1}, 'layout': tree}


def panels(tree: Any) -> list[str]:
    """Return the panel ids in a layout tree, in order."""
    if isinstance(tree, str):
        return [tree]
    return panels(tree['first']) + panels(tree['second'])


def message_paths(data: dict[str, Any]) -> list[str]:
    """Return every message path (``/topic.field.field``) the layout's panels read."""
    found = []
    for config in data['configById'].values():
        for series in config.get('paths', []):
            found.append(series['value'])
        if 'topicPath' in config:
            found.append(config['topicPath'])
    return found


def text(ns: str = '') -> str:
    """Return the layout file's text."""
    return json.dumps(layout(ns), indent=2) + '\n'


def main(argv: list[str] | None = None) -> int:
    """Write the layout file, or check that it is current."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('file', type=Path)
    parser.add_argument('--check', action='store_true', help='exit 1 if the file is stale')
    parser.add_argument('--namespace', default='', help='the car\'s namespace, e.g. /car1')
    args = parser.parse_args(argv)
    ns = '/' + args.namespace.strip('/') if args.namespace.strip('/') else ''
    wanted = text(ns)
    if args.check:
        current = args.file.read_text(encoding='utf-8') if args.file.is_file() else ''
        if current != wanted:
            print(f'{args.file} is stale: run python -m pmeds_ros.live.layout {args.file}',
                  file=sys.stderr)
            return 1
        return 0
    args.file.parent.mkdir(parents=True, exist_ok=True)
    args.file.write_text(wanted, encoding='utf-8')
    print(f'wrote {args.file}')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

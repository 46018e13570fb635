"""The rooms of docs/architecture.md import only what its table allows."""

from __future__ import annotations

import ast
from pathlib import Path
import subprocess
import sys

PACKAGE = Path(__file__).resolve().parents[2] / 'pmeds_ros'

BASE = {'conventions', 'params', 'timing', 'jit', 'topics', 'wheel_commands', 'vesc_cycle',
        'vesc_firmware'}
CORES = {'edw', 'physics', 'control', 'estimation', 'sim', 'can', 'bag', 'paper'}
#: room -> the rooms of ours it may import (docs/architecture.md)
ALLOWED: dict[str, set[str]] = {
    'conventions': set(),
    'params': {'conventions'},
    'timing': {'conventions'},
    'jit': {'conventions'},
    'topics': {'conventions'},
    'wheel_commands': {'conventions'},
    'vesc_cycle': {'jit'},
    'vesc_firmware': {'conventions', 'params', 'jit', 'vesc_cycle'},
    'edw': BASE,
    'physics': BASE | {'edw'},
    'control': BASE | {'edw', 'physics'},
    'estimation': BASE | {'edw', 'physics'},
    'sim': BASE | {'edw', 'physics'},
    'can': BASE,
    'bag': BASE,
    'paper': BASE | {'edw', 'physics', 'params_files'},
    'param_names': {'params'},
    'params_files': {'params', 'param_names'},
    # the pure modules of tools/ (scenario files, the sequencer, run summaries) serve both
    'flight': BASE | {'edw', 'physics', 'control', 'estimation', 'sim', 'tools'},
    'campaign': BASE | {'flight', 'sim', 'tools', 'params_files'},
    'live': BASE | {'edw', 'physics', 'bag'},
    'nodes': BASE | CORES | {'live', 'params_files', 'param_names'},
    'tools': BASE | CORES | {'nodes', 'flight', 'campaign', 'live', 'params_files',
                             'param_names'},
}


def _room(parts: tuple[str, ...]) -> str:
    return parts[0].removesuffix('.py')


def _imported_rooms(path: Path) -> set[tuple[str, str]]:
    """(room, module) for each of our modules the file imports, at any depth."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            names = ([f'{node.module}.{a.name}' for a in node.names]
                     if node.module == 'pmeds_ros' else [node.module])
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        for name in names:
            parts = name.split('.')
            if parts[0] == 'pmeds_ros' and len(parts) > 1:
                found.add((parts[1], name))
    return found


def test_every_room_is_in_the_table():
    rooms = {_room(p.relative_to(PACKAGE).parts) for p in PACKAGE.rglob('*.py')}
    assert rooms - {'__init__'} == set(ALLOWED)


def test_no_import_runs_against_the_table():
    wrong = []
    for path in sorted(PACKAGE.rglob('*.py')):
        room = _room(path.relative_to(PACKAGE).parts)
        if room == '__init__':
            continue
        for target, module in _imported_rooms(path):
            if target != room and target not in ALLOWED[room]:
                wrong.append(f'{path.relative_to(PACKAGE.parent)} imports {module}')
    assert not wrong, wrong


def test_the_in_process_flight_and_campaigns_run_without_rclpy():
    code = ('import sys\nimport pmeds_ros.flight.inprocess, pmeds_ros.campaign.run\n'
            'print("rclpy" in sys.modules)')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                          timeout=120)
    assert done.stdout.strip() == 'False', done.stdout + done.stderr


def test_the_cores_do_not_import_rclpy():
    # the pure cores are plain Python (notebooks, benchmarks): rclpy only in nodes/ and tools/
    offenders = []
    for path in sorted(PACKAGE.rglob('*.py')):
        room = _room(path.relative_to(PACKAGE).parts)
        if room in ('nodes', 'tools', 'param_names'):
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module or ''] if isinstance(node, ast.ImportFrom) else [])
            if any(n.split('.')[0] in ('rclpy', 'rosidl_runtime_py') for n in names):
                offenders.append(str(path.relative_to(PACKAGE.parent)))
    assert not offenders, offenders

"""Lay out a car's params file from the nodes' parameter specs: every parameter, by node.

The specs (:class:`pmeds_ros.params.ParamSpec`) are the one source of truth of names,
defaults, descriptions and ranges.  This tool writes a params file that lists every parameter
a user may tune, grouped as rcl reads them (one ``/**/<node>`` section per node, then the car's
shared values under ``/**``), each under a comment saying what it does and its unit.  The
shared section comes last because rcl applies sections in the order they first appear and a
``-p name:=value`` joins ``/**``: after a node section it would lose to it, silently.
A file's values are kept (a key it lacks takes the spec's default), and so are its header
comment, the inline ``# note`` after a value and its block of calibrated values.  A node's
options of one run (:data:`RUN_OPTIONS`, such as physics_sim's ``real_time_factor``) are
named, not listed::

    python -m pmeds_ros.tools.params_file --defaults config/prototype.yaml
    python -m pmeds_ros.tools.params_file config/full_size.yaml
    python -m pmeds_ros.tools.params_file --check [--defaults] FILE     # exit 1 if stale

``config/prototype.yaml`` holds the defaults themselves (a test builds every node bare and
compares): change a default in the code, then rewrite the file with ``--defaults``, which
writes the specs' defaults in place of the file's values.  The
``fault.*`` parameters of physics_sim inject faults at run time and are not listed.
"""

from __future__ import annotations

import argparse
import sys
import textwrap
from pathlib import Path
from typing import Any, Mapping, Sequence

import yaml

from pmeds_ros.params import ParamSpec
from pmeds_ros.params_files import (CALIBRATED_BEGIN as BEGIN, CALIBRATED_END as END,
                                    KEY_LINE, load_sections, ParamsFileError)

#: ``/**`` groups: name prefix -> heading.
SHARED_GROUPS = (
    (('car.',), 'Car body, auxiliary wheels and physics step (pmeds_ros.physics.car_specs)'),
    (('edw.', 'plate.'), 'EDW force model and conductor plate (pmeds_ros.edw.model)'),
    (('motor.',), 'Simulated wheel motors (pmeds_ros.physics.motor)'),
    (('vesc.',), 'Wheel motor controllers, VESC firmware names (pmeds_ros.vesc_firmware)'),
    (('sensor.',), 'Height sensors (pmeds_ros.physics.sensors)'),
)
#: Options of one run, not of the car: bringup and launch set them on the command line, and a
#: value here would override a ``-p`` given before ``--params-file`` (rcl applies them in order).
RUN_OPTIONS = {
    'physics_sim': ('real_time_factor', 'seed', 'lockstep', 'lockstep_wait_for',
                    'can_in_the_loop'),
    'motor_driver': ('interface', 'channel', 'emulate_controllers', 'emulate_silent_id',
                     'emulate.v_in_v', 'emulate.temp_fet_c', 'emulate.temp_motor_c',
                     'emulate.motor_open', 'emulate.status_rate_hz', 'can_log', 'autostart'),
    'recorder': ('output',),
    'live_view': ('port', 'address', 'client_publish'),
}
_WIDTH = 99


def node_specs() -> dict[str, tuple[ParamSpec, ...]]:
    """Return ``{node name: the parameters it declares}``, in the file's section order.

    Imports the node modules (rclpy, numba): a tool's cost, not a node's.
    """
    from pmeds_ros.live.params import LIVE_VIEW_PARAMS
    from pmeds_ros.nodes.gap_estimator import SPECS as GAP_ESTIMATOR_PARAMS
    from pmeds_ros.nodes.motor_driver import MOTOR_DRIVER_PARAMS
    from pmeds_ros.nodes.recorder import RECORDER_PARAMS
    from pmeds_ros.nodes.supervisor import ALL_PARAMS as SUPERVISOR_NODE_PARAMS
    from pmeds_ros.physics.car_params import ALL_CAR_PARAMS
    from pmeds_ros.sim.runtime import SIM_PARAMS
    return {'supervisor': SUPERVISOR_NODE_PARAMS, 'gap_estimator': GAP_ESTIMATOR_PARAMS,
            'physics_sim': ALL_CAR_PARAMS + SIM_PARAMS, 'motor_driver': MOTOR_DRIVER_PARAMS,
            'recorder': RECORDER_PARAMS, 'live_view': LIVE_VIEW_PARAMS}


def shared_specs() -> tuple[ParamSpec, ...]:
    """Return the car's values, shared under ``/**`` by every node that reads them."""
    from pmeds_ros.physics.car_params import ALL_CAR_PARAMS
    return ALL_CAR_PARAMS


def format_value(value: Any) -> str:
    """Return ``value`` as one line of YAML that rcl reads back as the same type."""
    if isinstance(value, tuple):
        value = list(value)
    text = yaml.safe_dump(value, default_flow_style=True, width=10_000).strip()
    return text[:-len('...')].strip() if text.endswith('...') else text


def _comment(text: str, indent: str) -> list[str]:
    return textwrap.wrap(text, _WIDTH - len(indent) - 2, initial_indent=f'{indent}# ',
                         subsequent_indent=f'{indent}# ', break_on_hyphens=False)


def _file_parts(text: str) -> tuple[list[str], dict[str, str], list[str]]:
    """Return a file's header comment lines, its inline notes by key and its calibrated keys."""
    lines = text.splitlines()
    header = []
    for line in lines:
        if not line.startswith('#'):
            break
        header.append(line)
    notes, calibrated, inside = {}, [], False
    for line in lines:
        if line.strip() == BEGIN:
            inside = True
        elif line.strip() == END:
            inside = False
        match = KEY_LINE.match(line)
        if match and match['value']:
            if match['note']:
                notes.setdefault(match['key'], match['note'].strip())
            if inside:
                calibrated.append(match['key'])
    return header, notes, calibrated


def render(path: str | Path, nodes: Mapping[str, Sequence[ParamSpec]] | None = None,
           shared: Sequence[ParamSpec] | None = None, defaults: bool = False) -> str:
    """Return the laid-out text of the params file at ``path`` (its values kept).

    :param defaults: write every spec's default instead of the file's values (the
        prototype's file, whose values are the defaults).

    :raises ParamsFileError: when the file is broken or names a key no node declares.
    """
    nodes = node_specs() if nodes is None else nodes
    shared = shared_specs() if shared is None else shared
    path = Path(path)
    sections = load_sections(path)
    header, notes, calibrated = _file_parts(path.read_text())
    shared_names = {s.name for s in shared}
    known = shared_names | {s.name for specs in nodes.values() for s in specs}
    for section, values in sections.items():
        for key in values:
            if key not in known:
                raise ParamsFileError(f'{path}: {section}: {key!r} is not a parameter of any '
                                      'pmeds_ros node')
    if defaults:
        sections = {}
    file_shared = sections.get('/**', {})

    def entry(spec: ParamSpec, value: Any, indent: str) -> list[str]:
        note = f'  {notes[spec.name]}' if spec.name in notes else ''
        return _comment(spec.description, indent) + [
            f'{indent}{spec.name}: {format_value(value)}{note}']

    # The node sections first and /** last: rcl applies a file's sections in the order they
    # first appear, and a -p on the command line (or a launch file's parameters) joins the
    # /** section; a node section after /** would beat it silently.
    out = list(header)
    indent = ' ' * 4
    for node, specs in nodes.items():
        own = sections.get(f'/**/{node}', {})
        out += ([] if out == header else ['']) + [f'/**/{node}:', '  ros__parameters:']
        run_options = RUN_OPTIONS.get(node, ())
        for spec in specs:
            if spec.name in shared_names or spec.name in run_options:
                continue
            value = own.get(spec.name, file_shared.get(spec.name, spec.default))
            out += entry(spec, value, indent)
        if run_options:
            out += _comment(f'Options of a run, given on the command line (-p) or as bringup '
                            f'arguments, not here: {", ".join(run_options)}', indent)
    out += ['', '/**:', '  ros__parameters:']
    by_name = {s.name: s for s in shared}
    placed = set()
    for prefixes, heading in SHARED_GROUPS:
        group = [s for s in shared if s.name.startswith(prefixes)]
        out += ['', f'{indent}# ---- {heading} ----']
        for spec in group:
            if spec.name in placed:
                continue
            if spec.name in calibrated:
                out += [f'{indent}{BEGIN}']
                for name in calibrated:
                    placed.add(name)
                    out += entry(by_name[name], file_shared.get(name, by_name[name].default),
                                 indent)
                out += [f'{indent}{END}']
                continue
            placed.add(spec.name)
            out += entry(spec, file_shared.get(spec.name, spec.default), indent)
    missed = [s.name for s in shared if s.name not in placed]
    if missed:
        raise ValueError(f'shared parameters in no group: {missed}')
    return '\n'.join(out) + '\n'


def main(argv: Sequence[str] | None = None) -> int:
    """Rewrite (or with ``--check`` compare) each params file; return the exit code."""
    parser = argparse.ArgumentParser(prog='python -m pmeds_ros.tools.params_file',
                                     description=__doc__.splitlines()[0])
    parser.add_argument('files', nargs='+', type=Path)
    parser.add_argument('--check', action='store_true',
                        help='write nothing; exit 1 when a file is not laid out as specified')
    parser.add_argument('--defaults', action='store_true',
                        help="the specs' defaults in place of the files' values")
    args = parser.parse_args(argv)
    stale = []
    for path in args.files:
        try:
            text = render(path, defaults=args.defaults)
        except ParamsFileError as error:
            print(f'params_file: {error}', file=sys.stderr)
            return 2
        if text == path.read_text():
            continue
        if args.check:
            stale.append(str(path))
        else:
            path.write_text(text)
            print(f'wrote {path}')
    if stale:
        flag = ' --defaults' if args.defaults else ''
        print(f'params_file: not laid out from the specs (run python -m '
              f'pmeds_ros.tools.params_file{flag} {" ".join(stale)}): {", ".join(stale)}',
              file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())

"""ROS 2 params files as a node sees them: a clear error for a broken one, the keys it ignores.

rcl stops a node on a params file it cannot read with a traceback, and silently ignores a key
that no node declares (a typo such as ``speed_kpp`` keeps the default and nobody knows).  The
nodes' ``main()`` (:func:`pmeds_ros.nodes.common.spin_node`) checks the files first
(:func:`load_sections`: a one-line error, exit code 2) and, once the node has declared its
parameters, warns of every key meant for it that it does not know (:func:`unknown_keys`).

A key in a node's own section (``supervisor:``) that the node does not declare is unknown;
one under a wildcard section (``/**``, shared by the car's nodes) is unknown only when no
pmeds_ros node declares it (:data:`pmeds_ros.param_names.KNOWN`).  No rclpy here.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import yaml

from pmeds_ros.param_names import BUILTIN, BUILTIN_PREFIXES, KNOWN
from pmeds_ros.params import flatten


#: The markers of a params file's calibrated block: pmeds_ros.paper.calibration sets the
#: values between them, pmeds_ros.tools.params_file keeps the block when it lays a file out.
CALIBRATED_BEGIN = '# BEGIN calibrated by python -m pmeds_ros.paper.calibration'
CALIBRATED_END = '# END calibrated'
#: One ``key: value  # note`` line of a params file, as both of them read it.
KEY_LINE = re.compile(r'^(?P<indent>\s*)(?P<key>[A-Za-z_][\w.]*):\s*(?P<value>[^#]*?)'
                      r'(?P<note>\s+#.*)?$')


class ParamsFileError(ValueError):
    """A params file that is missing, not YAML, or not in the params-file layout."""


def params_file_paths(args: Sequence[str] | None) -> list[str]:
    """Return the ``--params-file`` paths of a command line's ROS arguments."""
    paths, in_ros, items = [], False, list(args or [])
    for i, arg in enumerate(items):
        if arg == '--ros-args':
            in_ros = True
        elif arg == '--':
            in_ros = False
        elif in_ros and arg == '--params-file' and i + 1 < len(items):
            paths.append(items[i + 1])
    return paths


def read_yaml(path: Path, what: str, error: type[Exception]) -> Any:
    """Return a YAML file's content, or raise ``error`` with one line naming ``what``.

    :param path: the file.
    :param what: how the message names it (``params file config/x.yaml``).
    :param error: the exception type to raise (missing, unreadable or not YAML).
    """
    try:
        text = Path(path).read_text(encoding='utf-8')
    except OSError as err:
        raise error(f'{what}: {err.strerror or err}') from None
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, 'problem_mark', None)
        where = f' (line {mark.line + 1}, column {mark.column + 1})' if mark else ''
        problem = getattr(err, 'problem', None) or str(err).splitlines()[0]
        raise error(f'{what}: not valid YAML{where}: {problem}') from None


def load_sections(path: str | Path) -> dict[str, dict[str, Any]]:
    """Return ``{section: {flat parameter name: value}}`` of one params file.

    :raises ParamsFileError: with a one-line reason (missing, unreadable, not YAML, or not
        ``<node>: {ros__parameters: {...}}`` sections).
    """
    path = Path(path)
    data = read_yaml(path, f'params file {path}', ParamsFileError)
    if data is None:
        return {}
    layout = "expected '<node name>: {ros__parameters: {name: value}}' sections"
    if not isinstance(data, Mapping):
        raise ParamsFileError(f'params file {path}: {layout}')
    sections = {}
    for name, body in data.items():
        if not isinstance(body, Mapping) or not isinstance(body.get('ros__parameters'),
                                                           Mapping):
            raise ParamsFileError(f'params file {path}: section {name!r}: {layout}')
        sections[str(name)] = flatten(body['ros__parameters'])
    return sections


def _pattern(section: str) -> re.Pattern:
    """Return the regex of rcl's node-name matching: ``*`` one level, ``**`` any levels."""
    name = section if section.startswith('/') else '/' + section
    parts = re.split(r'(\*\*|\*)', name)
    regex = ''.join('.*' if p == '**' else '[^/]*' if p == '*' else re.escape(p)
                    for p in parts)
    return re.compile(regex.replace('/.*', '(/.*)?') + '$')


def unknown_keys(sections_by_file: Iterable[tuple[str, Mapping[str, Mapping[str, Any]]]],
                 node_name: str, declared: Iterable[str]) -> list[str]:
    """Return one warning per key meant for ``node_name`` that nothing will read.

    :param sections_by_file: ``(path, sections)`` of each params file.
    :param node_name: the node's fully qualified name (``/supervisor``, ``/car1/supervisor``).
    :param declared: the parameters the node declared.
    """
    declared = set(declared)
    warnings = []
    for path, sections in sections_by_file:
        for section, params in sections.items():
            if not _pattern(section).match(node_name):
                continue
            wildcard = '*' in section
            for key in params:
                if key in declared or key in BUILTIN or key.startswith(BUILTIN_PREFIXES):
                    continue
                if not wildcard:
                    warnings.append(f'{path}: {section}: {key!r} is not a parameter of '
                                    f'{node_name} (a typo?): ignored')
                elif key not in KNOWN:
                    warnings.append(f'{path}: {section}: {key!r} is not a parameter of any '
                                    f'pmeds_ros node (a typo?): ignored')
    return warnings

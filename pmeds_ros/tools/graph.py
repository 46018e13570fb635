"""The node graph of one car, from ``config/graph.yaml``, as plain data (no rclpy, no launch).

:func:`plan` turns the description and the bring-up arguments into one :class:`NodePlan` per
process.  ``bringup`` starts each plan's command line; ``launch/pmeds.launch.py`` builds
``launch_ros`` Nodes from the same plans, so the two describe the same graph by construction.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import yaml

PACKAGE = 'pmeds_ros'
GRAPH_FILE = 'graph.yaml'
_NODE_KEYS = {'executable', 'when', 'sim_time', 'parameters', 'remappings', 'required',
              'respawn', 'respawn_delay', 'respawn_max', 'lockstep_participant'}
#: The computed argument: the lockstep participants of the started nodes, then lockstep_with.
PARTICIPANTS_ARG = 'lockstep_participants'


class GraphError(ValueError):
    """The graph description or the arguments given to it are wrong."""


@dataclass(frozen=True)
class NodePlan:
    """One process of the graph: what to run and the ROS arguments it gets."""

    name: str
    executable: str
    namespace: str = ''
    params_files: tuple[str, ...] = ()
    parameters: tuple[tuple[str, Any], ...] = ()
    remappings: tuple[tuple[str, str], ...] = ()
    required: bool = True
    respawn: bool = False
    respawn_delay: float = 1.0
    respawn_max: int = 3

    def ros_args(self) -> list[str]:
        """Return the ``--ros-args ...`` command-line arguments of this node."""
        args = ['--ros-args', '-r', f'__node:={self.name}']
        if self.namespace:
            args += ['-r', f'__ns:={self.namespace}']
        for src, dst in self.remappings:
            args += ['-r', f'{src}:={dst}']
        for path in self.params_files:
            args += ['--params-file', path]
        for name, value in self.parameters:
            args += ['-p', f'{name}:={format_value(value)}']
        return args


@dataclass
class Graph:
    """A parsed graph description."""

    arguments: dict[str, dict[str, Any]]
    params_files: list[str]
    nodes: dict[str, dict[str, Any]]
    config_dir: Path = field(default_factory=Path)


def format_value(value: Any) -> str:
    """Render a parameter value for ``-p name:=value`` so ROS reads back the same type.

    Doubles always carry a decimal point (``1.0``, not ``1``), strings that YAML would read as
    something else are quoted.
    """
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        text = repr(value)
        if 'e' in text or 'inf' in text or 'nan' in text:
            text = f'{value:.12f}'
        return text if '.' in text else text + '.0'
    if isinstance(value, int):
        return str(value)
    text = str(value)
    if text == '' or not isinstance(yaml.safe_load(text), str):
        return "'" + text.replace("'", "''") + "'"
    return text


def load_graph(path: str | Path) -> Graph:
    """Read and check a graph description.

    :raises GraphError: with the file and the offending entry, when it is malformed.
    """
    path = Path(path)
    try:
        tree = yaml.safe_load(path.read_text(encoding='utf-8')) or {}
    except (OSError, yaml.YAMLError) as err:
        raise GraphError(f'{path}: cannot read the graph description: {err}') from err
    if not isinstance(tree, dict) or not isinstance(tree.get('nodes'), dict):
        raise GraphError(f'{path}: a graph description needs a "nodes" mapping')
    arguments = tree.get('arguments') or {}
    for name, spec in arguments.items():
        if not isinstance(spec, dict) or 'default' not in spec:
            raise GraphError(f'{path}: argument {name!r} needs a default')
        requires = spec.get('requires') or {}
        if requires and (not isinstance(spec['default'], bool) or not isinstance(requires, dict)
                         or not set(requires) <= set(arguments)):
            raise GraphError(f'{path}: argument {name!r}: requires must map other arguments '
                             f'to values, on a bool argument')
    for name, node in tree['nodes'].items():
        if not isinstance(node, dict) or 'executable' not in node:
            raise GraphError(f'{path}: node {name!r} needs an executable')
        unknown = set(node) - _NODE_KEYS
        if unknown:
            raise GraphError(f'{path}: node {name!r} has unknown keys {sorted(unknown)} '
                             f'(known: {sorted(_NODE_KEYS)})')
    return Graph(arguments=dict(arguments), params_files=list(tree.get('params_files') or []),
                 nodes=dict(tree['nodes']), config_dir=path.parent)


def parse_launch_args(argv: Sequence[str]) -> dict[str, str]:
    """Split ROS-launch style ``name:=value`` arguments into a dict of strings.

    :raises GraphError: for an argument without ``:=``.
    """
    args = {}
    for item in argv:
        name, sep, value = item.partition(':=')
        if not sep or not name:
            raise GraphError(f'expected name:=value, got {item!r}')
        args[name] = value
    return args


def _convert(name: str, text: Any, default: Any) -> Any:
    if not isinstance(text, str):
        return text
    if isinstance(default, bool):
        low = text.strip().lower()
        if low in ('true', '1', 'yes', 'on'):
            return True
        if low in ('false', '0', 'no', 'off'):
            return False
        raise GraphError(f'argument {name} must be true or false, got {text!r}')
    if isinstance(default, (int, float)):
        try:
            return float(text) if isinstance(default, float) else int(text)
        except ValueError:
            raise GraphError(f'argument {name} must be a number, got {text!r}') from None
    return text


def resolve_args(graph: Graph, given: Mapping[str, Any]) -> dict[str, Any]:
    """Return every argument's value: the defaults with ``given`` (strings or values) over them.

    :raises GraphError: for an unknown argument or a value of the wrong type.
    """
    unknown = set(given) - set(graph.arguments)
    if unknown:
        raise GraphError(f'unknown argument(s) {", ".join(sorted(unknown))}; known: '
                         f'{", ".join(graph.arguments)}')
    values = {name: spec['default'] for name, spec in graph.arguments.items()}
    for name, text in given.items():
        values[name] = _convert(name, text, graph.arguments[name]['default'])
    for name, wanted in implied_values(graph, values, given).items():
        values[name] = wanted
    return values


def implied_values(graph: Graph, values: Mapping[str, Any],
                   given: Mapping[str, Any]) -> dict[str, Any]:
    """Return what the true arguments' ``requires`` set among the arguments not given.

    :param values: every argument's value (defaults with ``given`` over them).
    :raises GraphError: when a given argument contradicts a true argument's ``requires``.
    """
    implied = {}
    for name, spec in graph.arguments.items():
        if not (spec.get('requires') and values.get(name) is True):
            continue
        for other, wanted in spec['requires'].items():
            if other in given:
                value = _convert(other, given[other], graph.arguments[other]['default'])
                if value != wanted:
                    raise GraphError(f'{name}:=true needs {other}:={format_value(wanted)}, '
                                     f'got {other}:={given[other]} '
                                     f'({graph.arguments[name].get("description", "")})')
            elif values.get(other) != wanted:
                implied[other] = wanted
    return implied


def implied_notes(graph: Graph, given: Mapping[str, Any]) -> list[str]:
    """Return one line per argument set by another's ``requires`` (for bringup to say).

    :raises GraphError: as :func:`resolve_args`.
    """
    values = {name: spec['default'] for name, spec in graph.arguments.items()}
    for name, text in given.items():
        if name in graph.arguments:
            values[name] = _convert(name, text, graph.arguments[name]['default'])
    causes = [n for n, spec in graph.arguments.items()
              if spec.get('requires') and values.get(n) is True]
    return [f'{", ".join(f"{c}:=true" for c in causes)}: {name}:={format_value(value)}'
            for name, value in implied_values(graph, values, given).items()]


def _substitute(value: Any, args: Mapping[str, Any]) -> Any:
    if isinstance(value, str) and value.startswith('$'):
        name = value[1:]
        if name not in args:
            raise GraphError(f'{value} names no argument (known: {", ".join(args)})')
        return args[name]
    return value


def _condition(text: Any, args: Mapping[str, Any]) -> bool:
    text = 'always' if text is None else str(text).strip()
    if text == 'always':
        return True
    if ' or ' in text:
        return any(_condition(term, args) for term in text.split(' or '))
    negate = text.startswith('not ')
    name = text[4:].strip() if negate else text
    if name not in args or not isinstance(args[name], bool):
        raise GraphError(f'condition {text!r} must be "always" or [not] <bool argument>, '
                         f'terms joined by "or"')
    return args[name] != negate


def namespace_of(text: str) -> str:
    """Return an absolute namespace (``car1`` -> ``/car1``; empty stays empty)."""
    text = text.strip().strip('/')
    return f'/{text}' if text else ''


def _params_file(graph: Graph, name: str) -> str:
    path = Path(name)
    if not path.is_absolute() and not path.is_file():   # not found from the working dir
        path = graph.config_dir / path
    path = path.resolve()
    if not path.is_file():
        raise GraphError(f'params file {path} does not exist')
    return str(path)


def lockstep_participants(nodes: Iterable[Mapping[str, Any]]) -> list[str]:
    """Return the ``lockstep_participant`` names of these graph nodes, in order, once each."""
    return list(dict.fromkeys(str(n['lockstep_participant']) for n in nodes
                              if n.get('lockstep_participant')))


def plan(graph: Graph, given: Mapping[str, Any]) -> list[NodePlan]:
    """Return the processes of the graph for these arguments, in start order.

    In simulation the nodes marked ``sim_time`` get ``use_sim_time: true``; in a namespace they
    also remap ``/clock`` to ``<ns>/clock``, where physics_sim publishes its relative ``clock``.

    :param given: ``name -> value`` (strings from the command line or typed values).
    :raises GraphError: for unknown arguments, bad values or missing params files.
    """
    args = resolve_args(graph, given)
    namespace = namespace_of(str(args.get('namespace', '')))
    # an empty file name (config:='') gives no file: the nodes start bare, as the prototype
    common = [_params_file(graph, name) for name in
              (str(_substitute(f, args)).strip() for f in graph.params_files) if name]
    started = {name: node for name, node in graph.nodes.items()
               if _condition(node.get('when'), args)}
    participants = lockstep_participants(started.values())
    participants += [p.strip() for p in str(args.get('lockstep_with', '')).split(',')
                     if p.strip()]
    args[PARTICIPANTS_ARG] = ','.join(participants)
    plans = []
    for name, node in started.items():
        files = list(common)
        own = graph.config_dir / f'{name}.yaml'
        if own.is_file():
            files.append(str(own))
        parameters = {k: _substitute(v, args)
                      for k, v in (node.get('parameters') or {}).items()}
        remappings = [(str(a), str(b)) for a, b in (node.get('remappings') or {}).items()]
        use_sim = bool(args.get('use_sim', False))
        if use_sim and node.get('sim_time', False):
            parameters['use_sim_time'] = True
            if namespace:
                remappings.append(('/clock', f'{namespace}/clock'))
        plans.append(NodePlan(
            name=name, executable=str(node['executable']), namespace=namespace,
            params_files=tuple(files), parameters=tuple(parameters.items()),
            remappings=tuple(remappings),
            required=bool(_substitute(node.get('required', True), args)),
            respawn=bool(_substitute(node.get('respawn', False), args)),
            respawn_delay=float(node.get('respawn_delay', 1.0)),
            respawn_max=int(node.get('respawn_max', 3))))
    return plans


def config_dir() -> Path:
    """Return the folder of our config files: the installed share folder, else the source's."""
    try:
        from ament_index_python.packages import get_package_share_directory
        share = Path(get_package_share_directory(PACKAGE)) / 'config'
        if (share / GRAPH_FILE).is_file():
            return share
    except (ImportError, LookupError):
        pass
    return Path(__file__).resolve().parents[2] / 'config'


def default_graph() -> Graph:
    """Load the graph description of the package (``config/graph.yaml``)."""
    return load_graph(config_dir() / GRAPH_FILE)

"""Parameters as data: name, default, description and range in one place (no rclpy).

Each core module lists its parameters as :class:`ParamSpec` tuples.  A node declares them
through ``pmeds_ros.nodes.common.declare_specs`` (rclpy then refuses out-of-range values by
itself); a script or notebook reads the same ``config/*.yaml`` params file with
:func:`load_params_file` and checks it with :func:`check_values`, so both see one truth.

Params files use the ROS 2 format.  Values shared by every node of a car (mass, geometry, force
model) live under the ``/**`` wildcard key; node-specific ones under ``/**/<node_name>``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, make_dataclass, replace
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

import yaml


@dataclass(frozen=True)
class ParamSpec:
    """One declared parameter: what it is, its default, and the values it may take."""

    name: str
    default: Any
    description: str
    min: float | None = None
    max: float | None = None
    read_only: bool = False
    choices: tuple[str, ...] = ()
    #: former names, still accepted (with a deprecation warning) for one release
    old_names: tuple[str, ...] = ()
    #: rclpy takes any type (``factor:=10`` as well as ``10.0``; ``[]`` as a string list)
    dynamic_typing: bool = False

    def check(self, value: Any) -> str | None:
        """Return why ``value`` is not acceptable, or None when it is."""
        if isinstance(self.default, bool):
            return None if isinstance(value, bool) else f'{self.name} must be true or false'
        if isinstance(self.default, (int, float)):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                return f'{self.name} must be a number, got {value!r}'
            if not math.isfinite(value):
                return f'{self.name} must be finite, got {value!r}'
            if self.min is not None and value < self.min:
                return f'{self.name}={value} is below its minimum {self.min}'
            if self.max is not None and value > self.max:
                return f'{self.name}={value} is above its maximum {self.max}'
        if self.choices and value not in self.choices:
            return f'{self.name}={value!r} is not one of {", ".join(self.choices)}'
        return None


def defaults(specs: Iterable[ParamSpec]) -> dict[str, Any]:
    """Return ``{name: default}`` for a list of specs."""
    return {s.name: s.default for s in specs}


def check_values(specs: Sequence[ParamSpec], values: Mapping[str, Any]) -> list[str]:
    """Return every problem with ``values`` against ``specs`` (empty list: all good)."""
    by_name = {s.name: s for s in specs}
    problems = []
    for name, value in values.items():
        spec = by_name.get(name)
        if spec is not None:
            problem = spec.check(value)
            if problem:
                problems.append(problem)
    return problems


def flatten(tree: Mapping[str, Any], prefix: str = '') -> dict[str, Any]:
    """Return nested ``{a: {b: value}}`` parameters as ``{'a.b': value}`` (ROS's names)."""
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        name = f'{prefix}{key}'
        if isinstance(value, Mapping):
            flat.update(flatten(value, name + '.'))
        else:
            flat[name] = value
    return flat


def load_params_file(path: str | Path, node_name: str | None = None) -> dict[str, Any]:
    """Read a ROS 2 params file as a flat ``{dotted.name: value}`` dict.

    The ``/**`` section comes first; with ``node_name`` the sections ``/**/<node_name>``,
    ``/<node_name>`` and ``<node_name>`` are laid over it, as rcl would for that node.

    :raises FileNotFoundError: when the file does not exist.
    :raises ValueError: when the file is not a ROS 2 params file.
    """
    path = Path(path)
    with path.open(encoding='utf-8') as f:
        tree = yaml.safe_load(f) or {}
    if not isinstance(tree, Mapping):
        raise ValueError(f'{path}: not a ROS 2 params file (top level is not a mapping)')
    keys = ['/**']
    if node_name:
        keys += [f'/**/{node_name}', f'/{node_name}', node_name]
    values: dict[str, Any] = {}
    for key in keys:
        section = tree.get(key)
        if section is None:
            continue
        if not isinstance(section, Mapping) or 'ros__parameters' not in section:
            raise ValueError(f'{path}: section {key!r} has no ros__parameters')
        values.update(flatten(section['ros__parameters'] or {}))
    return values


def merged(specs: Sequence[ParamSpec], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """Return the specs' defaults with the known keys of ``overrides`` laid over them."""
    values = defaults(specs)
    values.update({k: v for k, v in overrides.items() if k in values})
    return values


def _field_type(default: Any) -> type:
    if isinstance(default, (list, tuple)):
        return tuple
    return type(default)


def view_type(specs: Sequence[ParamSpec], name: str) -> type:
    """Return a frozen dataclass with one typed field per spec, for ``p.working_rpm`` access.

    Dotted names become nested groups (``car.mass_kg`` is ``p.car.mass_kg``).  Build an
    instance from flat values with ``of(values)``; keys it does not know are ignored and
    missing ones take their defaults.
    """
    groups: dict[str, list[ParamSpec]] = {}
    leaves: list[ParamSpec] = []
    for spec in specs:
        head, dot, rest = spec.name.partition('.')
        if dot:
            groups.setdefault(head, []).append(replace(spec, name=rest))
        else:
            leaves.append(spec)
    nested = {head: view_type(members, f'{name}_{head}') for head, members in groups.items()}
    fields = ([(s.name, _field_type(s.default)) for s in leaves]
              + [(head, kind) for head, kind in nested.items()])

    def of(cls, values: Mapping[str, Any], _prefix: str = '') -> Any:
        kwargs = {}
        for s in leaves:
            value = values.get(_prefix + s.name, s.default)
            kwargs[s.name] = tuple(value) if isinstance(value, list) else value
        for head, kind in nested.items():
            kwargs[head] = kind.of(values, f'{_prefix}{head}.')
        return cls(**kwargs)

    view = make_dataclass(name, fields, frozen=True, slots=True)
    view.of = classmethod(of)
    view.__doc__ = f'Typed, read-only view of {len(specs)} parameters (see :func:`view_type`).'
    return view

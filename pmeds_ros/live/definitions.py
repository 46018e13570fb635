"""ROS 2 message definitions as the Foxglove protocol's ``ros2msg`` schemas (no rclpy).

A ``ros2msg`` schema is the type's own ``.msg`` text followed by the text of every type it
uses, each after a line of 80 ``=`` and a ``MSG: pkg/Name`` line (``gendeps --cat``'s layout,
the one ``foxglove_bridge`` and rosbag2's MCAP storage write).  The text comes from the
installed ``share/<pkg>/msg/<Name>.msg`` files, found through the ament index; a type whose
file is not installed (tf2_msgs here) takes the text rosbags' Jazzy typestore has of it.
"""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
import re
from typing import Callable

SEPARATOR = '=' * 80
#: Primitive field types of the ROS 2 interface language (and ROS 1's time and duration).
PRIMITIVES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring', 'time', 'duration'})
_ARRAY = re.compile(r'\[[^\]]*\]$')
_BOUND = re.compile(r'<=\d+$')


class DefinitionError(LookupError):
    """No definition can be found for a message type."""


def normalise(type_name: str) -> str:
    """Return ``pkg/msg/Name`` for ``pkg/Name`` or ``pkg/msg/Name``.

    :raises DefinitionError: for a name that is neither.
    """
    parts = type_name.strip().split('/')
    if len(parts) == 2:
        parts = [parts[0], 'msg', parts[1]]
    if len(parts) != 3 or not all(parts) or parts[1] != 'msg':
        raise DefinitionError(f'not a ROS 2 message type name: {type_name!r}')
    return '/'.join(parts)


def field_types(text: str, package: str) -> list[str]:
    """Return the message types (``pkg/msg/Name``) that the fields of ``text`` use, in order.

    Comments, constants and primitive fields are skipped; a bare name (``Vector3``) is of the
    same package; array and string bounds (``[4]``, ``[<=8]``, ``string<=10``) are dropped.
    """
    found: list[str] = []
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        if not line:
            continue
        kind, _, rest = line.partition(' ')
        if not rest.strip() or '=' in rest:          # not a field, or a constant NAME=VALUE
            continue
        base = _BOUND.sub('', _ARRAY.sub('', kind))
        if base in PRIMITIVES:
            continue
        name = normalise(base) if '/' in base else f'{package}/msg/{base}'
        if name not in found:
            found.append(name)
    return found


def share_msg_file(type_name: str) -> Path | None:
    """Return the installed ``.msg`` file of ``pkg/msg/Name`` (ament index), or None."""
    package, _, name = normalise(type_name).split('/')
    try:
        from ament_index_python.packages import get_package_share_directory
        path = Path(get_package_share_directory(package)) / 'msg' / f'{name}.msg'
    except (ImportError, LookupError, ValueError):
        return None
    return path if path.is_file() else None


def typestore_text(type_name: str) -> str | None:
    """Return one type's own ``.msg`` text as rosbags' Jazzy typestore knows it, or None.

    rosbags writes builtin_interfaces' types as ROS 1's ``time`` and ``duration``; they are
    named as a ROS 2 ``.msg`` file names them.
    """
    from pmeds_ros.bag.types import typestore
    try:
        text, _ = typestore().generate_msgdef(type_name)
    except Exception:      # noqa: BLE001 - rosbags raises its own errors for unknown types
        return None
    own = text.split(SEPARATOR, 1)[0]
    return _ROS1_TIME.sub(lambda m: _ROS2_TIME[m.group(1)], own)


_ROS1_TIME = re.compile(r'^(time|duration)(?=[\s\[])', re.MULTILINE)
_ROS2_TIME = {'time': 'builtin_interfaces/Time', 'duration': 'builtin_interfaces/Duration'}


def message_definition(type_name: str,
                       read: Callable[[str], str | None] | None = None) -> str:
    """Return the full ``ros2msg`` definition of a message type, its dependencies appended.

    :param type_name: ``pkg/msg/Name`` or ``pkg/Name``.
    :param read: returns a type's own ``.msg`` text, or None when it has none (default: the
        installed file, else rosbags' text of the type, :func:`typestore_text`).
    :raises DefinitionError: when a type or one it uses has no definition anywhere.
    """
    read = read or _read_installed
    root = normalise(type_name)
    own = read(root)
    if own is None:
        raise DefinitionError(f'no definition of {root}: no .msg file installed, not in '
                              'the typestore')
    parts = [own.rstrip('\n')]
    done = {root}
    pending = field_types(own, root.split('/')[0])
    while pending:
        dep = pending.pop(0)
        if dep in done:
            continue
        done.add(dep)
        text = read(dep)
        if text is None:
            raise DefinitionError(f'{root} uses {dep}, which has no definition')
        package, _, name = dep.split('/')
        parts.append(f'{SEPARATOR}\nMSG: {package}/{name}\n{text.rstrip(chr(10))}')
        pending = [t for t in field_types(text, package) if t not in done] + pending
    return '\n'.join(parts) + '\n'


def _read_installed(type_name: str) -> str | None:
    path = share_msg_file(type_name)
    return typestore_text(type_name) if path is None else path.read_text(encoding='utf-8')


@lru_cache(maxsize=None)
def cached_definition(type_name: str) -> str:
    """Return :func:`message_definition` of an installed type, read once per process."""
    return message_definition(type_name)


def leading_stamp(type_name: str, read: Callable[[str], str | None] | None = None) -> bool:
    """Return True when a message's CDR bytes begin with a time stamp.

    That is a first field ``std_msgs/Header`` (its stamp comes first) or
    ``builtin_interfaces/Time`` (rosgraph_msgs/Clock): :func:`pmeds_ros.live.cdr.stamp_ns`
    then reads it without decoding the message.
    """
    text = (read or _read_installed)(normalise(type_name)) or ''
    for line in text.splitlines():
        line = line.split('#', 1)[0].strip()
        kind, _, rest = line.partition(' ')
        if not rest.strip() or '=' in rest:
            continue
        return kind in ('std_msgs/Header', 'std_msgs/msg/Header', 'Header',
                        'builtin_interfaces/Time', 'builtin_interfaces/msg/Time')
    return False

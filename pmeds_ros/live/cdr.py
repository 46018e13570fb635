"""CDR bytes of ROS 2 messages through rosbags' typestore (no rclpy).

The live view forwards the graph's messages as the CDR bytes rclpy hands over; what it makes
itself (the scene, service answers) and what a Foxglove client sends (a Twist, a service
request) is encoded and decoded here.  :func:`schema_typestore` builds a typestore from a
``ros2msg`` schema alone, as a client that knows nothing but the advertised schema would.
"""

from __future__ import annotations

from functools import lru_cache
import struct
from typing import Any, Callable

import numpy as np

from rosbags.typesys import get_types_from_msg, get_typestore, Stores
from rosbags.typesys.store import Typestore

from pmeds_ros.live.definitions import normalise, SEPARATOR

#: The contract's services (std_srvs): their request and response definitions.
SERVICE_TYPES = {
    'std_srvs/srv/SetBool': ('bool data', 'bool success\nstring message'),
    'std_srvs/srv/Trigger': ('', 'bool success\nstring message'),
}


@lru_cache(maxsize=1)
def store() -> Typestore:
    """Return a Jazzy typestore with pmeds_msgs and the contract's service types.

    Service parts are kept as ``pkg/msg/Name_Request`` (rosbags' names are of messages).
    """
    from pmeds_ros.bag.types import PMEDS_MSGS, pmeds_msg_dir
    ts = get_typestore(Stores.ROS2_JAZZY)
    types = {}
    for name in PMEDS_MSGS:
        text = (pmeds_msg_dir() / f'{name}.msg').read_text(encoding='utf-8')
        types.update(get_types_from_msg(text, f'pmeds_msgs/msg/{name}'))
    for name, (request, response) in SERVICE_TYPES.items():
        types.update(get_types_from_msg(request, normalise_any(f'{name}_Request')))
        types.update(get_types_from_msg(response, normalise_any(f'{name}_Response')))
    ts.register(types)
    return ts


def serialize(msg: Any, type_name: str, typestore: Typestore | None = None) -> bytes:
    """Return the CDR bytes (little endian, with the 4-byte encapsulation header) of ``msg``."""
    return bytes((typestore or store()).serialize_cdr(msg, normalise_any(type_name)))


def deserialize(data: bytes, type_name: str, typestore: Typestore | None = None) -> Any:
    """Decode CDR bytes into a rosbags message object; trailing padding is ignored.

    Fast CDR pads some messages past what rosbags counts (an empty float64 sequence is
    aligned to 8 bytes), which rosbags' own ``deserialize_cdr`` refuses as a size mismatch.

    :raises ValueError: for bytes that are not a message of this type.
    """
    data = bytes(data)
    if len(data) < 4 or data[:2] not in (b'\x00\x00', b'\x00\x01'):
        raise ValueError(f'not a CDR {type_name}: no CDR encapsulation header')
    try:
        msgdef = (typestore or store()).get_msgdef(normalise_any(type_name))
        read = msgdef.deserialize_cdr_le if data[1] else msgdef.deserialize_cdr_be
        message, pos = read(data[4:], 0, msgdef.cls, typestore or store())
    except Exception as err:       # noqa: BLE001 - rosbags raises struct, index, its own errors
        raise ValueError(f'not a CDR {type_name}: {err}') from err
    if pos + 4 > len(data):
        raise ValueError(f'not a CDR {type_name}: {len(data)} bytes, {pos + 4} read')
    return message


#: The time stamp a stamped message's CDR bytes begin with (after the 4-byte header): int32
#: seconds, uint32 nanoseconds, in either byte order.
STAMP_LE, STAMP_BE = struct.Struct('<iI'), struct.Struct('>iI')


def stamp_ns(data: bytes) -> int:
    """Return the time stamp a message's CDR bytes begin with, ns (0: too few bytes, or < 0).

    Only for types of which :func:`pmeds_ros.live.definitions.leading_stamp` is true.
    """
    if len(data) < 12:
        return 0
    sec, nanosec = (STAMP_LE if data[1] else STAMP_BE).unpack_from(data, 4)
    return max(sec * 1_000_000_000 + nanosec, 0)


def normalise_any(type_name: str) -> str:
    """Return ``pkg/msg/Name`` for a message, and for a service part ``pkg/srv/Name_Request``."""
    parts = type_name.strip().split('/')
    if len(parts) == 3 and parts[1] == 'srv':
        return f'{parts[0]}/msg/{parts[2]}'
    return normalise(type_name)


def default(type_name: str, typestore: Typestore | None = None) -> Any:
    """Return a message of ``type_name`` with every field zero, empty or default-built."""
    ts = typestore or store()
    return _factory(ts, normalise_any(type_name))()


_FACTORIES: dict[tuple[int, str], Callable[[], Any]] = {}


def _factory(ts: Typestore, name: str) -> Callable[[], Any]:
    """Return a function that builds a default ``name``.

    Made once per typestore and type: the scene builds some fifty messages ten times a second.
    """
    key = (id(ts), name)
    made = _FACTORIES.get(key)
    if made is None:
        cls = ts.types[name]
        _, fields = ts.fielddefs[name]
        parts = [_value_factory(ts, desc) for _, desc in fields]

        def made() -> Any:
            return cls(*[part() for part in parts])
        _FACTORIES[key] = made
    return made


def _value_factory(ts: Typestore, desc: tuple) -> Callable[[], Any]:
    kind, detail = desc
    kind = int(kind)
    if kind == 1:                                     # BASE: (primitive, string bound)
        primitive = detail[0]
        value = '' if primitive in ('string', 'wstring') else (
            False if primitive == 'bool' else (0.0 if 'float' in primitive else 0))
        return lambda: value
    if kind == 2:                                     # NAME: a nested message
        return _factory(ts, detail)
    if kind in (3, 4):                                # ARRAY (fixed length), SEQUENCE
        sub, length = detail
        length = length if kind == 3 else 0
        if int(sub[0]) == 1 and sub[1][0] not in ('string', 'wstring'):
            dtype = _numpy_type(sub[1][0])
            return lambda: np.zeros(length, dtype=dtype)
        item = _value_factory(ts, sub)
        return lambda: [item() for _ in range(length)]
    raise ValueError(f'unknown field kind {desc!r}')


def _numpy_type(primitive: str) -> str:
    return {'bool': 'bool', 'byte': 'uint8', 'char': 'uint8', 'float32': 'float32',
            'float64': 'float64'}.get(primitive, primitive)


def schema_typestore(schema_name: str, schema_text: str) -> Typestore:
    """Return an empty typestore that knows ``schema_name`` from its ``ros2msg`` text alone.

    The text is split at its ``MSG: pkg/Name`` sections; each is registered under its name.

    :raises ValueError: for a text rosbags cannot parse.
    """
    ts = get_typestore(Stores.EMPTY)
    sections = schema_text.split(SEPARATOR)
    types = {}
    try:
        types.update(get_types_from_msg(sections[0], normalise_any(schema_name)))
        for section in sections[1:]:
            header, _, text = section.lstrip('\n').partition('\n')
            if not header.startswith('MSG: '):
                raise ValueError(f'a section without a "MSG: " line: {header!r}')
            types.update(get_types_from_msg(text, normalise(header[5:].strip())))
        ts.register(types)
    except Exception as err:       # noqa: BLE001 - rosbags' parser raises its own errors
        raise ValueError(f'cannot parse the schema of {schema_name}: {err}') from err
    return ts

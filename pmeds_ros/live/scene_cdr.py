"""The scene's two messages written straight into CDR bytes (no rosbags objects, no rclpy).

Building a MarkerArray of some thirty markers and 170 points as rosbags messages and then
serializing it took about 1.5 ms a scene (docs/performance.md, live_view); written here
field by field it takes a tenth of that.  The bytes are those of rosbags' ``serialize_cdr``
(and rclpy's) for the same message, little endian with the 4-byte encapsulation header:
``test/live/test_scene.py`` holds the two to the byte.

CDR (XCDR1, as ROS 2 uses it): each primitive is aligned to its size (at most 8) from the
start of the payload, after the header; a string is a uint32 length counting its NUL, its
UTF-8 bytes, the NUL; a sequence is a uint32 count, then its elements.
"""

from __future__ import annotations

from functools import lru_cache
import struct
from typing import NamedTuple, Sequence

HEADER = b'\x00\x01\x00\x00'            # CDR, little endian, no options
_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')
_KIND = struct.Struct('<3i')            # id, type, action
#: From pose (8-aligned) to the points' count: pose, scale, color, lifetime (0),
#: frame_locked (false), padding, the count; it ends 8-aligned (points need no padding).
_BODY = struct.Struct('<10d4fiI?3xI')
_TRANSFORM = struct.Struct('<7d')       # translation, rotation
_ZEROS = [b'\x00' * k for k in range(5)]
_EMPTY = _U32.pack(1) + b'\x00'         # an empty string

#: From ``colors`` (empty) to ``uv_coordinates`` (empty), the offset 4-aligned at its start:
#: colors, texture_resource '', texture (stamp 0, frame_id '', format '', data), uv.
_BEFORE_TEXT = (_U32.pack(0) + _EMPTY + _ZEROS[3] + _STAMP.pack(0, 0) + _EMPTY + _ZEROS[3]
                + _EMPTY + _ZEROS[3] + _U32.pack(0) + _U32.pack(0))
#: After ``text``, from a 4-aligned offset: mesh_resource '', mesh_file ('', no data),
#: mesh_use_embedded_materials (false).
_AFTER_TEXT = _EMPTY + _ZEROS[3] + _EMPTY + _ZEROS[3] + _U32.pack(0) + b'\x00'


class MarkerSpec(NamedTuple):
    """One visualization_msgs/Marker as the scene draws it (action ADD, no lifetime).

    :param points: x, y, z of each point one after the other (LINE_LIST), or empty.
    """

    frame: str
    ns: str
    ident: int
    kind: int
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]
    scale: tuple[float, float, float]
    colour: tuple[float, float, float, float]
    points: Sequence[float] = ()
    text: str = ''


def _string(text: str) -> bytes:
    """Return a string's bytes from a 4-aligned offset, padded to end 4-aligned."""
    data = text.encode('utf-8')
    return _U32.pack(len(data) + 1) + data + _ZEROS[4 - len(data) % 4]


@lru_cache(maxsize=1024)
def _head(frame: str, ns: str, ident: int, kind: int) -> bytes:
    """Return a marker's frame_id, ns, id, type and action, from a 4-aligned offset.

    The same in every scene for a marker: made once.
    """
    return _string(frame) + _string(ns) + _KIND.pack(ident, kind, 0)


def marker_array(markers: Sequence[MarkerSpec], stamp_ns: int) -> bytes:
    """Return the CDR bytes of a visualization_msgs/MarkerArray, every marker at ``stamp_ns``.

    Every marker starts 4-aligned and its parts keep to 4 bytes, so only the pose's 8-byte
    alignment depends on where a marker starts.
    """
    stamp = _STAMP.pack(*divmod(int(stamp_ns), 1_000_000_000))
    parts = [HEADER, _U32.pack(len(markers))]
    pos = 4                                        # offset in the payload, after the header
    for m in markers:
        if pos % 4:                                # after the last marker's final bool
            parts.append(_ZEROS[4 - pos % 4])
            pos += 4 - pos % 4
        head = _head(m.frame, m.ns, m.ident, m.kind)
        pos += 8 + len(head)
        parts += (stamp, head)
        if pos % 8:
            parts.append(_ZEROS[4])
            pos += 4
        n = len(m.points) // 3
        parts.append(_BODY.pack(*m.position, *m.orientation, *m.scale, *m.colour, 0, 0,
                                False, n))
        if n:
            parts.append(struct.pack(f'<{3 * n}d', *m.points))
        text = _string(m.text)
        parts += (_BEFORE_TEXT, text, _AFTER_TEXT)
        pos += _BODY.size + 24 * n + len(_BEFORE_TEXT) + len(text) + len(_AFTER_TEXT)
    return b''.join(parts)


def tf_message(stamp_ns: int, parent: str, child: str,
               translation: tuple[float, float, float],
               rotation: tuple[float, float, float, float]) -> bytes:
    """Return the CDR bytes of a tf2_msgs/TFMessage of one transform ``parent`` -> ``child``."""
    names = _string(parent) + _string(child)
    pad = _ZEROS[4] if (4 + 8 + len(names)) % 8 else b''     # the doubles are 8-aligned
    return b''.join((HEADER, _U32.pack(1), _STAMP.pack(*divmod(int(stamp_ns), 1_000_000_000)),
                     names, pad, _TRANSFORM.pack(*translation, *rotation)))

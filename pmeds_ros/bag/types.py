"""A rosbags typestore that knows ROS 2 Jazzy's standard messages and ours (pmeds_msgs)."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path

from rosbags.typesys import get_types_from_msg, get_typestore, Stores
from rosbags.typesys.store import Typestore

PMEDS_MSGS = ('WheelRpm', 'GapState', 'SupervisorStatus')


def pmeds_msg_dir() -> Path:
    """Return the folder holding pmeds_msgs' ``.msg`` files (installed share, else source)."""
    try:
        from ament_index_python.packages import get_package_share_directory
        share = Path(get_package_share_directory('pmeds_msgs')) / 'msg'
        if share.is_dir():
            return share
    except (ImportError, LookupError):
        pass
    source = Path(__file__).resolve().parents[2] / 'msg_defs' / 'msg'
    if not source.is_dir():
        raise FileNotFoundError('cannot find the pmeds_msgs .msg files (not installed, no source)')
    return source


@lru_cache(maxsize=1)
def typestore() -> Typestore:
    """Return the Jazzy typestore with pmeds_msgs registered (message definitions included)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    folder = pmeds_msg_dir()
    types = {}
    for name in PMEDS_MSGS:
        text = (folder / f'{name}.msg').read_text(encoding='utf-8')
        types.update(get_types_from_msg(text, f'pmeds_msgs/msg/{name}'))
    store.register(types)
    return store

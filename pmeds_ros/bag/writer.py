"""A rosbag2 writer that can split a recording by size or duration into one multi-file bag.

rosbags' ``Writer`` writes one storage file and its ``metadata.yaml`` when closed.  Splitting
here closes each part as a complete bag in a hidden folder, moves its storage file up into the
output bag and rewrites the output's ``metadata.yaml`` to list every finished part, the way
rosbag2's own splitting lays a bag out.  Each finished part is therefore safe on disk even if
the recording process is killed later.
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys.store import Typestore
import yaml

STORAGES = {'mcap': StoragePlugin.MCAP, 'sqlite3': StoragePlugin.SQLITE3}
_INFO = 'rosbag2_bagfile_information'


class BagExistsError(FileExistsError):
    """The output folder exists already; we never overwrite a recording."""


class SplitBagWriter:
    """Write raw CDR messages to a rosbag2 bag, optionally split into several files.

    :param path: the bag folder to create; refused if it exists.
    :param typestore: knows every message type to be written (definitions go into the bag).
    :param storage: ``mcap`` (default) or ``sqlite3``.
    :param max_bytes: start a new file once this many message bytes are in the current one
        (0: never).
    :param max_duration_ns: start a new file once the current one spans this long (0: never).
    """

    def __init__(self, path: str | Path, typestore: Typestore, storage: str = 'mcap',
                 max_bytes: int = 0, max_duration_ns: int = 0) -> None:
        self.path = Path(path)
        if self.path.exists():
            raise BagExistsError(f'{self.path} exists already; choose a new output folder '
                                 '(recordings are never overwritten)')
        if storage not in STORAGES:
            raise ValueError(f'storage must be one of {", ".join(STORAGES)}, got {storage!r}')
        self.typestore = typestore
        self.storage = STORAGES[storage]
        self.max_bytes = max(0, int(max_bytes))
        self.max_duration_ns = max(0, int(max_duration_ns))
        self.splitting = bool(self.max_bytes or self.max_duration_ns)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.message_count = 0
        self.parts_done: list[dict[str, Any]] = []
        self._topics: dict[str, tuple[str, str]] = {}   # topic -> (msgtype, offered qos)
        self._writer: Writer | None = None
        self._connections: dict[str, Any] = {}
        self._part_bytes = 0
        self._part_start_ns: int | None = None
        self._open_part()

    # -- public -----------------------------------------------------------------------------
    def add_topic(self, topic: str, msgtype: str) -> None:
        """Declare a topic and its type (done lazily by :meth:`write` too)."""
        if topic not in self._topics:
            self._topics[topic] = (msgtype, '')
        self._connection(topic)

    def write(self, topic: str, msgtype: str, timestamp_ns: int, data: bytes) -> None:
        """Write one serialized (CDR) message received at ``timestamp_ns``."""
        if topic not in self._topics:
            self._topics[topic] = (msgtype, '')
        if self._due_for_split(timestamp_ns, len(data)):
            self._close_part()
            self._open_part()
        if self._part_start_ns is None:
            self._part_start_ns = timestamp_ns
        self._writer.write(self._connection(topic), timestamp_ns, data)
        self._part_bytes += len(data)
        self.message_count += 1

    def close(self) -> None:
        """Finish the bag: flush the open file and write the final metadata."""
        if self._writer is not None:
            self._close_part()

    # -- parts ------------------------------------------------------------------------------
    def _part_dir(self) -> Path:
        return self.path / f'.part_{len(self.parts_done)}' if self.splitting else self.path

    def _open_part(self) -> None:
        if self.splitting:
            self.path.mkdir(exist_ok=True)
        self._writer = Writer(self._part_dir(), version=9, storage_plugin=self.storage)
        self._writer.open()
        self._connections = {}
        self._part_bytes = 0
        self._part_start_ns = None
        for topic in self._topics:
            self._connection(topic)

    def _connection(self, topic: str) -> Any:
        conn = self._connections.get(topic)
        if conn is None:
            msgtype, _ = self._topics[topic]
            conn = self._writer.add_connection(topic, msgtype, typestore=self.typestore)
            self._connections[topic] = conn
        return conn

    def _due_for_split(self, timestamp_ns: int, size: int) -> bool:
        if not self.splitting or self._part_start_ns is None:
            return False
        if self.max_bytes and self._part_bytes + size > self.max_bytes:
            return True
        return bool(self.max_duration_ns
                    and timestamp_ns - self._part_start_ns >= self.max_duration_ns)

    def _close_part(self) -> None:
        writer, self._writer = self._writer, None
        writer.close()
        if not self.splitting:
            return
        part_dir = writer.path
        info = yaml.safe_load((part_dir / 'metadata.yaml').read_text())[_INFO]
        (old_name,) = info['relative_file_paths']
        new_name = f'{self.path.name}_{len(self.parts_done)}{Path(old_name).suffix}'
        (part_dir / old_name).rename(self.path / new_name)
        shutil.rmtree(part_dir)
        info['relative_file_paths'] = [new_name]
        for entry in info['files']:
            entry['path'] = new_name
        self.parts_done.append(info)
        self._write_metadata()

    def _write_metadata(self) -> None:
        parts = self.parts_done
        first = dict(parts[0])
        start = min(p['starting_time']['nanoseconds_since_epoch'] for p in parts)
        end = max(p['starting_time']['nanoseconds_since_epoch'] + p['duration']['nanoseconds']
                  for p in parts)
        counts: dict[str, dict[str, Any]] = {}
        for p in parts:
            for t in p['topics_with_message_count']:
                name = t['topic_metadata']['name']
                if name in counts:
                    counts[name]['message_count'] += t['message_count']
                else:
                    counts[name] = {'message_count': t['message_count'],
                                    'topic_metadata': t['topic_metadata']}
        first.update(
            relative_file_paths=[f for p in parts for f in p['relative_file_paths']],
            files=[f for p in parts for f in p['files']],
            starting_time={'nanoseconds_since_epoch': start},
            duration={'nanoseconds': end - start},
            message_count=sum(p['message_count'] for p in parts),
            topics_with_message_count=list(counts.values()),
        )
        tmp = self.path / 'metadata.yaml.tmp'
        tmp.write_text(yaml.safe_dump({_INFO: first}, sort_keys=False))
        tmp.replace(self.path / 'metadata.yaml')   # atomic: a reader never sees half a file

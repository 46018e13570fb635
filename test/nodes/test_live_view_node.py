"""live_view as a node: the SDK's log lines throttled, a taken port refused with one line."""

from __future__ import annotations

import logging
import socket
import subprocess

from pmeds_ros.nodes.live_view import SdkLog
from rosproc import executable


class FakeLogger:
    def __init__(self) -> None:
        self.lines: list[tuple[str, str]] = []

    def info(self, text: str) -> None:
        self.lines.append(('info', text))

    def warning(self, text: str) -> None:
        self.lines.append(('warning', text))

    def error(self, text: str) -> None:
        self.lines.append(('error', text))


def _record(level: int, text: str) -> logging.LogRecord:
    return logging.LogRecord('foxglove.websocket', level, __file__, 1, text, None, None)


def test_sdk_lines_of_one_kind_are_said_once_per_period_with_a_count():
    log = FakeLogger()
    handler = SdkLog(log, period_s=3600.0)
    for port in range(40000, 40100):            # one kind: only the numbers differ
        handler.emit(_record(logging.ERROR, f'Error sending to 127.0.0.1:{port}: Broken pipe'))
    handler.emit(_record(logging.INFO, 'Registered client 127.0.0.1:5'))
    handler.emit(_record(logging.WARNING, 'outbox for client 127.0.0.1:5 full'))
    assert log.lines == [('error', 'foxglove-sdk: Error sending to 127.0.0.1:40000: Broken pipe'),
                         ('info', 'foxglove-sdk: Registered client 127.0.0.1:5'),
                         ('warning', 'foxglove-sdk: outbox for client 127.0.0.1:5 full')]
    handler.period_s = 0.0
    handler.emit(_record(logging.ERROR, 'Error sending to 127.0.0.1:1: Broken pipe'))
    assert log.lines[-1] == ('error', 'foxglove-sdk: Error sending to 127.0.0.1:1: Broken pipe '
                             '(99 more like it held back)')
    handler.period_s = 3600.0
    for i in range(5000):                       # garbage quoted in each line: memory bounded
        word = chr(65 + i % 26) * (i // 26 + 1)
        handler.emit(_record(logging.ERROR, f'Invalid message: unknown variant `{word}`'))
    assert len(handler._last) <= SdkLog.MAX_KINDS


def test_a_taken_port_stops_live_view_with_exit_1_and_says_why(ros_env):
    with socket.socket() as taken:
        taken.bind(('127.0.0.1', 0))
        taken.listen(1)
        port = taken.getsockname()[1]
        done = subprocess.run([executable('live_view'), '--ros-args', '-p', f'port:={port}'],
                              env=ros_env, capture_output=True, text=True, timeout=60)
    assert done.returncode == 1, done.stdout + done.stderr
    assert f'cannot serve on 127.0.0.1:{port}' in done.stdout + done.stderr
    assert 'Traceback' not in done.stderr

"""spin_node: a node process shuts down cleanly, also when Ctrl-C comes twice; its executor."""

from __future__ import annotations

import select
import signal
import subprocess
import sys
import textwrap
import time

import pytest
from rosproc import REPO

# A node whose first Ctrl-C comes from a timer and whose clean-up gets a second one (a user
# pressing Ctrl-C again, or a process supervisor signalling twice).
DOUBLE_CTRL_C = textwrap.dedent('''
    import os, signal, time
    from rclpy.node import Node
    from pmeds_ros.nodes.common import spin_node

    class Node2(Node):
        def __init__(self):
            super().__init__('double_ctrl_c')
            self.create_timer(0.3, lambda: os.kill(os.getpid(), signal.SIGINT))

        def destroy_node(self):
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.2)
            print('cleaned up', flush=True)
            return super().destroy_node()

    raise SystemExit(spin_node(Node2))
''')


def test_a_second_ctrl_c_during_clean_up_does_not_break_it(ros_env):
    proc = subprocess.run([sys.executable, '-c', DOUBLE_CTRL_C], env=ros_env, cwd=REPO,
                          capture_output=True, text=True, timeout=60)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out
    assert 'cleaned up' in out and 'Traceback' not in out, out


# A timer callback that publishes just after the context was shut down, as one running when
# Ctrl-C arrives does (rclpy's signal handler shuts the context down under it).
PUBLISH_AFTER_SHUTDOWN = textwrap.dedent('''
    from rclpy.node import Node
    from std_msgs.msg import String
    from pmeds_ros.nodes.common import spin_node

    class Node2(Node):
        def __init__(self):
            super().__init__('publish_after_shutdown')
            self.pub = self.create_publisher(String, 'chatter', 10)
            self.create_timer(0.3, self.tick)

        def tick(self):
            self.context.try_shutdown()
            self.pub.publish(String(data='late'))

    raise SystemExit(spin_node(Node2))
''')


def test_a_publish_racing_the_shutdown_ends_cleanly(ros_env):
    proc = subprocess.run([sys.executable, '-c', PUBLISH_AFTER_SHUTDOWN], env=ros_env,
                          cwd=REPO, capture_output=True, text=True, timeout=60)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out
    assert 'Traceback' not in out, out


# A busy node: a 1 kHz timer publishes a message of 2000 small parts to its own subscription,
# so a signal usually lands inside a publish, a wait or a message conversion (Python code run
# from C++).  Under rclpy's own handling the KeyboardInterrupt raised there came out of
# ``take_message`` as a RuntimeError and ended a supervisor with exit code 1.
BUSY = textwrap.dedent('''
    import os
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.node import Node
    from pmeds_ros.nodes.common import spin_node

    class Busy(Node):
        def __init__(self):
            super().__init__('busy')
            # a topic of its own: six processes sending each other 30 kB at 1 kHz each
            # loaded a 2-core machine to a load average of 60 while a helper's suite ran
            topic = f'busy_{os.getpid()}'
            self.pub = self.create_publisher(DiagnosticArray, topic, 10)
            self.msg = DiagnosticArray(status=[
                DiagnosticStatus(name=str(i), values=[KeyValue(key='k', value='v')] * 3)
                for i in range(500)])
            self.taken = 0
            self.create_subscription(DiagnosticArray, topic, self.take, 10)
            self.create_timer(0.001, lambda: self.pub.publish(self.msg))

        def take(self, _msg):
            self.taken += 1
            if self.taken == 1:
                print('spinning', flush=True)

    raise SystemExit(spin_node(Busy))
''')


@pytest.mark.parametrize('signum', [signal.SIGINT, signal.SIGTERM])
def test_a_signal_in_the_middle_of_busy_callbacks_ends_cleanly(ros_env, signum):
    procs = [subprocess.Popen([sys.executable, '-c', BUSY], env=ros_env, cwd=REPO,
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for _ in range(6)]
    outs = []
    try:
        for i, proc in enumerate(procs):
            assert _line_within(proc, 60.0) == 'spinning'
            time.sleep(0.05 * i)                        # a different moment in each process
            proc.send_signal(signum)
        for proc in procs:
            out, _ = proc.communicate(timeout=30)
            outs.append((proc.returncode, out))
    finally:                      # a failed case leaves no node spinning (it ran on for hours)
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert all(code == 0 and 'Traceback' not in out for code, out in outs), outs


def _line_within(proc: subprocess.Popen, timeout_s: float) -> str:
    """Return the process's next line of output, or '' if none came within ``timeout_s``."""
    ready, _, _ = select.select([proc.stdout], [], [], timeout_s)
    return proc.stdout.readline().strip() if ready else ''


def test_the_executor_is_the_one_the_environment_names(monkeypatch, ros_context):
    from rclpy.executors import SingleThreadedExecutor

    from pmeds_ros.nodes.common import EXECUTOR_ENV, make_executor

    monkeypatch.delenv(EXECUTOR_ENV, raising=False)
    assert type(make_executor(ros_context)).__name__ == 'EventsExecutor'   # the default
    monkeypatch.setenv(EXECUTOR_ENV, 'single')
    assert isinstance(make_executor(ros_context), SingleThreadedExecutor)
    monkeypatch.setenv(EXECUTOR_ENV, 'multi')
    with pytest.raises(ValueError, match='expected "events" or "single"'):
        make_executor(ros_context)


def test_a_node_with_an_unknown_executor_exits_1_and_says_why(ros_env):
    code = 'from rclpy.node import Node\nfrom pmeds_ros.nodes.common import spin_node\n' \
           'raise SystemExit(spin_node(lambda: Node("unknown_executor")))\n'
    proc = subprocess.run([sys.executable, '-c', code], env={**ros_env, 'PMEDS_EXECUTOR': 'x'},
                          cwd=REPO, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert 'PMEDS_EXECUTOR' in proc.stderr and 'Traceback' not in proc.stderr, proc.stderr


def test_a_failing_callback_shows_its_traceback_and_exits_1(ros_env):
    # A bug in a callback is not bad configuration: its traceback says where it is.
    code = textwrap.dedent('''
        from rclpy.node import Node
        from pmeds_ros.nodes.common import spin_node

        class Failing(Node):
            def __init__(self):
                super().__init__('failing')
                self.create_timer(0.01, self.tick)

            def tick(self):
                raise ValueError('a bug in a callback')

        raise SystemExit(spin_node(Failing))
    ''')
    proc = subprocess.run([sys.executable, '-c', code], env=ros_env, cwd=REPO,
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert 'Traceback' in proc.stderr and 'in tick' in proc.stderr, proc.stderr
    assert 'ValueError: a bug in a callback' in proc.stderr, proc.stderr

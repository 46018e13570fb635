"""recorder: what goes in comes back out of the bag with rosbags, after SIGINT or SIGTERM."""

from __future__ import annotations

import signal
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist
import numpy as np
from pmeds_msgs.msg import GapState, WheelRpm
import pytest
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.time import Time
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import Range

from pmeds_ros.bag.types import typestore
from pmeds_ros.nodes.common import SENSOR_QOS
from pmeds_ros.nodes.recorder import RECORD_QOS as COMMAND_QOS  # deep: lose nothing
from rosproc import NodeProcess, spin_until

N = 150


def _publish(ctx, count: int, period: float = 0.004, until=None) -> None:
    """Publish ``count`` rounds of WheelRpm, GapState, Twist and Range (numbered values)."""
    node = Node('test_feeder', context=ctx)
    pubs = {'wheel_rpm/command': node.create_publisher(WheelRpm, 'wheel_rpm/command',
                                                       COMMAND_QOS),
            'gap': node.create_publisher(GapState, 'gap', COMMAND_QOS),
            'cmd_vel': node.create_publisher(Twist, 'cmd_vel', COMMAND_QOS),
            'height/left_front': node.create_publisher(Range, 'height/left_front',
                                                       SENSOR_QOS)}
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    # wait until the recorder is matched on every topic before counting
    spin_until(executor, lambda: all(p.get_subscription_count() for p in pubs.values()), 20)
    time.sleep(0.5)
    for i in range(count):
        pubs['wheel_rpm/command'].publish(WheelRpm(left_front=-float(i), right_rear=i + 0.5))
        pubs['gap'].publish(GapState(heave=i * 1e-4, valid=True, sensors_used=4))
        twist = Twist()
        twist.linear.x = i / 100.0
        pubs['cmd_vel'].publish(twist)
        pubs['height/left_front'].publish(Range(range=0.01 + i * 1e-5, min_range=0.0,
                                                max_range=0.1))
        executor.spin_once(timeout_sec=period)
        if until is not None and until(i):
            break
    spin_until(executor, lambda: False, 1.0)   # let the last messages go out
    executor.shutdown()
    node.destroy_node()


def _read(bag_path):
    with AnyReader([bag_path], default_typestore=typestore()) as reader:
        topics = {c.topic: c.msgtype for c in reader.connections}
        msgs: dict[str, list] = {}
        for conn, _, raw in reader.messages():
            msgs.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    return topics, msgs


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_records_and_reads_back_after_sigint(storage, ros_context, ros_env, tmp_path):
    bag = tmp_path / 'bag'
    with NodeProcess('recorder', ['--ros-args', '-p', f'output:={bag}', '-p',
                                  f'storage:={storage}'], env=ros_env) as rec:
        _publish(ros_context, N)
        assert rec.stop(signal.SIGINT) == 0, rec.output
    topics, msgs = _read(bag)
    assert topics['/wheel_rpm/command'] == 'pmeds_msgs/msg/WheelRpm'
    assert topics['/gap'] == 'pmeds_msgs/msg/GapState'
    assert topics['/cmd_vel'] == 'geometry_msgs/msg/Twist'
    assert topics['/height/left_front'] == 'sensor_msgs/msg/Range'
    # the car's scene, drawn from the gap estimates it heard (the other inputs are silent)
    assert topics['/scene'] == 'visualization_msgs/msg/MarkerArray'
    assert topics['/tf'] == 'tf2_msgs/msg/TFMessage'
    assert msgs['/scene'] and all(m.markers for m in msgs['/scene'])
    assert len(msgs['/scene']) == len(msgs['/tf']) <= len(msgs['/gap'])
    rpm = msgs['/wheel_rpm/command']
    assert len(rpm) == N and len(msgs['/gap']) == N and len(msgs['/cmd_vel']) == N
    assert [m.left_front for m in rpm] == [-float(i) for i in range(N)]
    assert [m.right_rear for m in rpm] == [i + 0.5 for i in range(N)]
    assert [m.linear.x for m in msgs['/cmd_vel']] == [i / 100.0 for i in range(N)]
    assert all(m.valid and m.sensors_used == 4 for m in msgs['/gap'])
    # best-effort sensor data may lose samples on a loaded machine, never alter one (a
    # fresh-clone suite beside two busy loops, load average 15: 133 of 150 arrived)
    ranges = [m.range for m in msgs['/height/left_front']]
    assert len(ranges) >= 0.5 * N
    assert set(ranges) <= {float(np.float32(0.01 + i * 1e-5)) for i in range(N)}  # float32 field


def test_mcap_bag_carries_our_message_definitions(ros_context, ros_env, tmp_path):
    bag = tmp_path / 'bag'
    with NodeProcess('recorder', ['--ros-args', '-p', f'output:={bag}'], env=ros_env) as rec:
        _publish(ros_context, 20)
        assert rec.stop() == 0, rec.output
    data = (bag / 'bag.mcap').read_bytes()
    assert b'pmeds_msgs/msg/GapState' in data
    assert b'float64 heave_rate' in data and b'bool valid' in data


def test_sigterm_mid_run_leaves_a_readable_bag(ros_context, ros_env, tmp_path):
    bag = tmp_path / 'bag'
    rec = NodeProcess('recorder', ['--ros-args', '-p', f'output:={bag}'], env=ros_env)
    try:
        # stop the recorder at round 100 while messages are still flowing (200 rounds more)
        _publish(ros_context, 300, until=lambda i: i == 100 and rec.stop(signal.SIGTERM)
                 is not None and False)
    finally:
        code = rec.stop(signal.SIGTERM)
    assert code == 0, rec.output
    _, msgs = _read(bag)
    rpm = msgs['/wheel_rpm/command']
    assert len(rpm) >= 50
    assert [m.left_front for m in rpm] == [-float(i) for i in range(len(rpm))]


def test_splits_by_duration_into_one_multifile_bag(ros_context, ros_env, tmp_path):
    bag = tmp_path / 'bag'
    with NodeProcess('recorder', ['--ros-args', '-p', f'output:={bag}', '-p',
                                  'max_bag_duration:=0.3'], env=ros_env) as rec:
        _publish(ros_context, N, period=0.01)
        assert rec.stop() == 0, rec.output
    files = sorted(p.name for p in bag.glob('*.mcap'))
    assert len(files) >= 3, files
    _, msgs = _read(bag)
    assert [m.left_front for m in msgs['/wheel_rpm/command']] == [-float(i) for i in range(N)]


def test_refuses_an_existing_output_folder(ros_env, tmp_path):
    bag = tmp_path / 'bag'
    bag.mkdir()
    (bag / 'keep.txt').write_text('precious')
    rec = NodeProcess('recorder', ['--ros-args', '-p', f'output:={bag}'], env=ros_env)
    code = rec.stop(signal.SIGINT, timeout=20) if not _exited(rec, 20) else rec.stop()
    assert code != 0
    assert 'exists already' in rec.output
    assert (bag / 'keep.txt').read_text() == 'precious'


def _exited(proc: NodeProcess, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not proc.alive():
            return True
        time.sleep(0.1)
    return False


def test_a_recorder_that_hears_nothing_says_so(ros_context, ros_env, tmp_path):
    """WARN on diagnostics while nothing arrives (no /clock either: on wall time); OK after."""
    node = Node('test_silence', context=ros_context)
    statuses = []
    node.create_subscription(
        DiagnosticArray, 'diagnostics',
        lambda m: statuses.extend(s for s in m.status if s.name == 'recorder: bag'), 10)
    pub = node.create_publisher(Twist, 'cmd_vel', COMMAND_QOS)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    args = ['--ros-args', '-p', f'output:={tmp_path / "bag"}', '-p', 'silence_warn_s:=1.0',
            '-p', 'use_sim_time:=true']
    with NodeProcess('recorder', args, env=ros_env) as rec:
        assert spin_until(executor, lambda: any(
            s.level == DiagnosticStatus.WARN and 'nothing received' in s.message
            for s in statuses), 20), statuses[-1:]
        statuses.clear()

        def heard() -> bool:
            pub.publish(Twist())
            return bool(statuses) and statuses[-1].level == DiagnosticStatus.OK
        assert spin_until(executor, heard, 20), statuses[-1:]
        assert rec.stop(signal.SIGINT) == 0, rec.output
    assert 'nothing received for' in rec.output and 'receiving again' in rec.output
    executor.shutdown()
    node.destroy_node()


def _stall_then_ctrl_c(ros_context, ros_env, bag, count: int):
    """Stop a recorder, publish `count` commands, resume it and Ctrl-C it at once.

    Returns how long it was stopped (s), the left_front values in its bag and its log.
    """
    import os
    node = Node('test_feeder', context=ros_context)
    pub = node.create_publisher(WheelRpm, 'wheel_rpm/command', COMMAND_QOS)
    # The recorder's own diagnostics say it is up and spinning: a subscription count alone
    # was once a reader of another process (the recorder, beside two busy loops, was still
    # importing rclpy when stopped and interrupted, and exited by KeyboardInterrupt).
    statuses = []
    node.create_subscription(
        DiagnosticArray, 'diagnostics',
        lambda m: statuses.extend(s for s in m.status if s.name == 'recorder: bag'), 10)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    try:
        with NodeProcess('recorder', ['--ros-args', '-p', f'output:={bag}'],
                         env=ros_env) as rec:
            assert spin_until(executor, lambda: statuses and pub.get_subscription_count() > 0,
                              30), rec.output
            # Matched on the writer's side is not yet on the reader's: a sample sent before
            # the recorder knows the writer waits for the writer's next heartbeat (seconds).
            # A probe the recorder reports having taken shows both sides matched.
            pub.publish(WheelRpm(left_front=1.0))
            assert spin_until(executor, lambda: any(
                kv.key == 'count /wheel_rpm/command' and int(kv.value) >= 1
                for s in statuses for kv in s.values), 30), rec.output
            # Stopped 0.2 s whatever the load: a loop of spin_once between the publishes ran
            # for seconds when the other worker loaded the machine.
            os.kill(rec.proc.pid, signal.SIGSTOP)
            stopped = time.monotonic()
            for i in range(count):
                pub.publish(WheelRpm(left_front=-float(i)))
            time.sleep(max(0.0, 0.2 - (time.monotonic() - stopped)))
            os.kill(rec.proc.pid, signal.SIGCONT)
            stall = time.monotonic() - stopped
            assert rec.stop(signal.SIGINT) == 0, rec.output
    finally:
        executor.shutdown()
        node.destroy_node()
    _, msgs = _read(bag)
    rpm = [m.left_front for m in msgs.get('/wheel_rpm/command', [])]
    return stall, [x for x in rpm if x != 1.0], rec.output     # the probe left out


def test_ctrl_c_right_after_a_stall_keeps_what_was_still_queued(ros_context, ros_env, tmp_path):
    """Messages the recorder had not taken yet when Ctrl-C came still reach the bag.

    The recorder is stopped (SIGSTOP) for 0.2 s, in which 200 commands are published, then
    resumed and sent SIGINT at once: its queue is full, as after a load spike at the end
    of a flight.

    Stopped for more than about half a second, Fast DDS gives up on the recorder's
    shared-memory port and the rest come again only with the writer's next heartbeat, seconds
    later (docs/faults.md L). That is a different experiment: on CI the 200 publishes once
    took 2.03 s themselves and 20 commands reached the bag. Such a try is flown again.

    So is a try in which not one of the 200 reached the recorder's process within its
    0.25 s quiet wait: in a fresh-clone CI run beside other sessions' work (load 5) a stop of
    0.20 s once ended so, the bag holding only the probe. Nothing was queued at the reader
    then (presumably the same give-up, the recorder resumed late; not proven), so there was
    nothing for Ctrl-C to keep. A part of them missing is a failure.
    """
    count, longest = 200, 0.5
    tries = []
    for attempt in range(4):
        stall, rpm, output = _stall_then_ctrl_c(ros_context, ros_env,
                                                tmp_path / f'bag{attempt}', count)
        tries.append(f'stopped {stall:.2f} s: {len(rpm)} commands')
        if stall <= longest and rpm:
            break
    else:
        pytest.fail(f'the recorder could not be stopped for less than {longest} s with the '
                    f'commands delivered to it: {tries}')
    assert rpm == [-float(i) for i in range(count)], (tries, output)


def test_on_sim_time_ready_only_once_the_simulator_is_known_and_matched(ros_context, ros_env,
                                                                        tmp_path):
    """Lockstep: the recorder's READY means it will record the world's first instant.

    Then it says DONE for each instant whose clock message it has taken.

    Up before physics_sim, it matched every publisher it knew and said READY before the
    simulator's publishers were among them: a bag began 0.72 s into the flight.
    """
    from pmeds_msgs.msg import LockstepAck
    from rosgraph_msgs.msg import Clock
    from pmeds_ros.nodes.common import LOCKSTEP_QOS

    node = Node('test_world', context=ros_context)
    acks = []
    node.create_subscription(LockstepAck, 'sim/lockstep',
                             lambda m: acks.append((time.monotonic(), m)), LOCKSTEP_QOS)
    gap = node.create_publisher(GapState, 'gap', COMMAND_QOS)
    executor = SingleThreadedExecutor(context=ros_context)
    executor.add_node(node)
    args = ['--ros-args', '-p', f'output:={tmp_path / "bag"}', '-p', 'use_sim_time:=true']
    with NodeProcess('recorder', args, env=ros_env) as rec:
        assert spin_until(executor, lambda: gap.get_subscription_count() > 0, 20), rec.output
        spin_until(executor, lambda: False, 2.0)
        assert not acks, 'READY without a simulator (no clock publisher)'
        clock = node.create_publisher(Clock, '/clock', COMMAND_QOS)
        known = time.monotonic()
        assert spin_until(executor, lambda: bool(acks), 20), rec.output
        when, ack = acks[0]
        assert ack.kind == LockstepAck.READY and ack.participant == 'recorder'
        assert ack.answers_each_instant            # the world waits for a recorder that lags
        assert when - known >= 0.9, 'READY before the simulator\'s publishers could match'
        assert clock.get_subscription_count() > 0
        # It names the participants it has heard say READY, once their publishers had time
        # to match (physics_sim starts the world only when it names every other one).
        assert ack.lists_heard and list(ack.heard) == []
        lockstep = node.create_publisher(LockstepAck, 'sim/lockstep', LOCKSTEP_QOS)
        fake = 'wheel_rpm/command'
        said = time.monotonic()

        def names_it() -> bool:
            lockstep.publish(LockstepAck(participant=fake, kind=LockstepAck.READY))
            spin_until(executor, lambda: False, 0.02)
            return any(a.participant == 'recorder' and fake in a.heard for _, a in acks)
        assert spin_until(executor, names_it, 20), rec.output
        named = min(t for t, a in acks if a.participant == 'recorder' and fake in a.heard)
        assert named - said >= 0.3
        acks[:] = [a for a in acks if a[1].participant != fake]
        # DONE for an instant once its clock message is taken (and not before it is sent)
        assert not [a for a in acks if a[1].kind == LockstepAck.DONE]
        for instant_ns in (5_000_000, 10_000_000):
            clock.publish(Clock(clock=Time(nanoseconds=instant_ns).to_msg()))
            assert spin_until(executor, lambda: any(
                a.kind == LockstepAck.DONE and
                Time.from_msg(a.header.stamp).nanoseconds == instant_ns for _, a in acks), 20)
        done = [Time.from_msg(a.header.stamp).nanoseconds for _, a in acks
                if a.kind == LockstepAck.DONE]
        assert done == [5_000_000, 10_000_000] and \
            all(a.participant == 'recorder' for _, a in acks), done
        assert rec.stop(signal.SIGINT) == 0, rec.output
    executor.shutdown()
    node.destroy_node()

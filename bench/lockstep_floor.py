"""The middleware's floor under a lockstep instant: the flight's chain with bare nodes.

The same processes, topics, message types, QoS and counts per instant as the lockstep flight
(docs/lockstep.md), but each node does nothing except what the protocol needs: ``world``
publishes a clock, four heights and (every other instant) odom, measured rpm, gap truth and
joint states, then waits for the command and the scenario's DONE of that instant;
``estimator`` answers the fourth height with a gap; ``commander`` answers the gap with a
command; ``scenario`` answers the command with a DONE; ``recorder`` takes every topic raw.
What an instant costs here is rclpy's and the DDS's share of the real flight: no physics,
estimation or control could make the flight faster than this.

``python bench/lockstep_floor.py [--instants 2000]`` prints instants per second and the speed
against real time (5 ms instants); ``bench_lockstep.py`` runs it beside the real flight.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path
import subprocess
import sys
import time

ROLES = ('recorder', 'estimator', 'commander', 'scenario', 'world')
INSTANT_NS = 5_000_000
HEIGHTS = ('height/left_front', 'height/right_front', 'height/left_rear', 'height/right_rear')


#: The timers of the real nodes (docs/lockstep.md, prototype config): (period s, on sim time);
#: ``test/foundation/test_lockstep_floor_timers.py`` builds the real nodes and compares.
#: The nodes but physics_sim run on sim time, whose every clock message rclpy's time source
#: takes in Python and checks every sim-time timer against.
NODE_TIMERS = {'estimator': ((0.025, True), (1.0, True)),
               'commander': ((0.005, True), (0.05, False), (0.1, True), (1.0, True)),
               'scenario': ((0.05, False),),
               'recorder': ((1.0, True), (1.0, False)),
               'world': ((0.001, False), (0.5, False))}


def _role(name: str, instants: int, like_nodes: bool = False) -> int:
    import rclpy
    from rclpy.clock import Clock as WallClock, ClockType
    from rclpy.executors import ExternalShutdownException
    from rclpy.parameter import Parameter
    from nav_msgs.msg import Odometry
    from pmeds_msgs.msg import GapState, LockstepAck, WheelRpm
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState, Range

    from pmeds_ros.nodes.common import (COMMAND_OUT_QOS, COMMAND_QOS, LOCKSTEP_QOS,
                                        make_executor, SENSOR_QOS, stamp_ns)

    rclpy.init()
    sim_time = like_nodes and name != 'world'
    node = rclpy.create_node(f'floor_{name}', parameter_overrides=[
        Parameter('use_sim_time', value=True)] if sim_time else [])
    if like_nodes:
        wall_clock = WallClock(clock_type=ClockType.STEADY_TIME)
        for period, on_sim in NODE_TIMERS[name]:
            node.create_timer(period, lambda: None, clock=None if on_sim else wall_clock)
    topics = {'clock': (Clock, COMMAND_QOS), 'odom': (Odometry, COMMAND_QOS),
              'wheel_rpm/measured': (WheelRpm, COMMAND_QOS),
              'sim/gap_truth': (GapState, COMMAND_QOS),
              'joint_states': (JointState, COMMAND_QOS), 'gap': (GapState, COMMAND_QOS),
              'wheel_rpm/command': (WheelRpm, COMMAND_OUT_QOS),
              'sim/lockstep': (LockstepAck, LOCKSTEP_QOS),
              **{h: (Range, SENSOR_QOS) for h in HEIGHTS}}
    pub = {}

    def publisher(topic: str):
        msg_type, qos = topics[topic]
        pub[topic] = node.create_publisher(msg_type, topic, qos)
        return pub[topic]

    def sub(topic: str, callback=lambda _m: None) -> None:
        msg_type, qos = topics[topic]
        node.create_subscription(msg_type, topic, callback, qos)

    state = {'heights': {}, 'instant': 0, 'answers': set(), 'done': False, 't0': None,
             'published': 0.0, 'stalled': 0.0, 'resent': 0}
    if name == 'recorder':
        for topic, (msg_type, qos) in topics.items():
            node.create_subscription(msg_type, topic, lambda _m: None, qos, raw=True)
    elif name == 'estimator':
        gap_pub = publisher('gap')
        sub('clock')

        def on_height(msg) -> None:
            t = stamp_ns(msg.header.stamp)
            state['heights'][t] = state['heights'].get(t, 0) + 1
            if state['heights'][t] == 4:
                del state['heights'][t]
                out = GapState(valid=True)
                out.header.stamp = msg.header.stamp
                gap_pub.publish(out)
        for h in HEIGHTS:
            sub(h, on_height)
    elif name == 'commander':
        cmd_pub = publisher('wheel_rpm/command')
        for topic in ('clock', 'odom', 'wheel_rpm/measured'):
            sub(topic)

        def on_gap(msg) -> None:
            out = WheelRpm()
            out.header.stamp = msg.header.stamp
            cmd_pub.publish(out)
        sub('gap', on_gap)
    elif name == 'scenario':
        ack_pub = publisher('sim/lockstep')
        for topic in ('clock', 'odom', 'gap', 'sim/gap_truth'):
            sub(topic)

        def on_command(msg) -> None:
            out = LockstepAck(participant='scenario', kind=LockstepAck.DONE)
            out.header.stamp = msg.header.stamp
            ack_pub.publish(out)
        sub('wheel_rpm/command', on_command)
    else:   # world
        for topic in ('clock', 'odom', 'wheel_rpm/measured', 'sim/gap_truth', 'joint_states',
                      *HEIGHTS):
            publisher(topic)
        ranges = [Range() for _ in HEIGHTS]
        odom, measured, truth, joints = Odometry(), WheelRpm(), GapState(), JointState(
            name=['a', 'b', 'c', 'd'], position=[0.0] * 4, velocity=[0.0] * 4)

        def publish_instant(again: bool = False) -> None:
            if not again:
                state['instant'] += 1
            state['published'] = time.perf_counter()
            t = state['instant'] * INSTANT_NS
            stamp = rclpy.time.Time(nanoseconds=t).to_msg()
            pub['clock'].publish(Clock(clock=stamp))
            if state['instant'] % 2 == 0:
                for topic, msg in (('wheel_rpm/measured', measured), ('odom', odom),
                                   ('sim/gap_truth', truth), ('joint_states', joints)):
                    msg.header.stamp = stamp
                    pub[topic].publish(msg)
            for h, msg in zip(HEIGHTS, ranges):
                msg.header.stamp = stamp
                pub[h].publish(msg)

        def answered(who: str, msg) -> None:
            if stamp_ns(msg.header.stamp) != state['instant'] * INSTANT_NS:
                return
            state['answers'].add(who)
            if len(state['answers']) == 2:
                state['answers'].clear()
                if state['instant'] == 100:           # the first 100 warm up
                    state['t0'] = time.perf_counter()
                if state['instant'] == 100 + instants:
                    wall = time.perf_counter() - state['t0'] - state['stalled']
                    print(f'{instants / wall:.1f} {wall:.3f} {state["resent"]}', flush=True)
                    state['done'] = True
                    return
                publish_instant()
        answers = [node.create_subscription(WheelRpm, 'wheel_rpm/command',
                                            lambda m: answered('command', m), COMMAND_QOS),
                   node.create_subscription(LockstepAck, 'sim/lockstep',
                                            lambda m: answered('scenario', m), LOCKSTEP_QOS)]
        readers = {'clock': 4, 'odom': 3, 'wheel_rpm/measured': 2, 'sim/gap_truth': 2,
                   'joint_states': 1, **{h: 2 for h in HEIGHTS}}

        def start() -> None:     # once every peer has matched every endpoint
            if state['instant'] == 0 and all(
                    pub[t].get_subscription_count() >= n for t, n in readers.items()) and \
                    all(s.get_publisher_count() >= 1 for s in answers):
                timer.cancel()
                publish_instant()
        timer = node.create_timer(0.2, start)

        def resend() -> None:
            # the heights are best effort: one lost on the way stops the chain, so an instant
            # unanswered for 0.25 s is sent again and the wait left out of the figure
            waited = time.perf_counter() - state['published']
            if state['instant'] and not state['done'] and waited > 0.25:
                state['stalled'] += waited if state['t0'] is not None else 0.0
                state['resent'] += 1
                state['answers'].clear()
                publish_instant(again=True)
        node.create_timer(0.05, resend)
    executor = make_executor()
    executor.add_node(node)
    deadline = time.monotonic() + 300
    try:
        # (a shut-down context makes spin_once return at once, and this loop spin hot)
        while not state['done'] and executor.context.ok() and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):   # the helpers end on SIGTERM
        pass
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def measure(instants: int = 2000, like_nodes: bool = False) -> tuple[float, float]:
    """Run the bare chain for ``instants``; return (instants per second, x real time).

    ``like_nodes``: each bare node also has its real node's clock (sim time but in the world)
    and timers, which rclpy serves however little they do.  Instants sent again because a
    best-effort height was lost are counted on stderr and their wait is left out of the figure.
    """
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    extra = ['--like-nodes'] if like_nodes else []
    helpers = [subprocess.Popen([sys.executable, __file__, '--role', r, '--instants',
                                 str(instants), *extra], env=env, stdout=subprocess.DEVNULL)
               for r in ROLES[:-1]]
    try:
        world = subprocess.run([sys.executable, __file__, '--role', 'world', '--instants',
                                str(instants), *extra], env=env, capture_output=True,
                               text=True, timeout=330)
    finally:
        for h in helpers:
            h.terminate()
        for h in helpers:
            try:
                h.wait(timeout=10)
            except subprocess.TimeoutExpired:
                h.kill()
                h.wait()
    if world.returncode != 0 or len(world.stdout.split()) != 3:
        raise RuntimeError(f'the bare chain did not finish: {world.stderr[-2000:]}')
    rate, _, resent = world.stdout.split()
    if int(resent):
        print(f'  (bare chain: {resent} instants sent again after a lost message)',
              file=sys.stderr)
    return float(rate), float(rate) * INSTANT_NS * 1e-9


def main() -> int:
    """Print the floor."""
    p = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    p.add_argument('--role', choices=ROLES)
    p.add_argument('--instants', type=int, default=2000)
    p.add_argument('--like-nodes', action='store_true',
                   help="give each bare node its real node's sim-time clock and timers")
    args = p.parse_args()
    if args.role:
        sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
        return _role(args.role, args.instants, args.like_nodes)
    rate, speed = measure(args.instants, args.like_nodes)
    what = " with the nodes' clocks and timers" if args.like_nodes else ''
    print(f'bare lockstep chain{what} (rclpy {os.environ.get("PMEDS_EXECUTOR", "events")} '
          f'executor, {os.cpu_count()} cores): {rate:.0f} instants/s, {1e3 / rate:.2f} ms '
          f'each: at most {speed:.2f}x real time')
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

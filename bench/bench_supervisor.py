"""Cost of the supervisor: the pure core per step, and the node's latency and CPU share.

- core: ``Supervisor.update`` in DRIVE (allocation active), CPU microseconds per step.
- node (``--node``, after ``source scripts/env.sh``): the supervisor in a process of its own
  (as deployed), hovering on a quasi-static stand-in fed at 200 Hz by this process.  Latency
  is from publishing a Twist on ``cmd_vel`` to receiving the next ``wheel_rpm/command``; the
  node publishes on its 200 Hz timer, so about half a period (2.5 ms) is expected on top of
  the transport.  A bare rclpy relay (Twist in, WheelRpm out at once, in its own process) runs
  in the same session for the transport alone.  CPU share is the supervisor process's CPU
  time over the measurement, as a share of one core, beside that of a bare rclpy stand-in
  with the same topics, rates and executor (the floor).

- heave damping (``--damping``): decay of a heave displacement of the hovering car model per
  working rpm, added damping and amplitude (the motors' torque limit caps what can be added).

Prints figures; asserts nothing.  Run: ``.venv/bin/python bench/bench_supervisor.py
[--damping]`` (pure), ``python bench/bench_supervisor.py --node`` (after sourcing the env).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pmeds_ros.params import load_params_file  # noqa: E402
from pmeds_ros.physics.car_specs import weight_share_n  # noqa: E402

CONFIG = ROOT / 'config' / 'prototype.yaml'


def percentiles(samples: list[float]) -> str:
    """Format the p50 and p99 of samples."""
    a = np.asarray(samples)
    return (f'p50 {np.percentile(a, 50):7.3f}  p99 {np.percentile(a, 99):7.3f}  '
            f'max {a.max():7.3f}  (n={a.size})')


def core_cost(n: int = 4000) -> tuple[float, float]:
    """Time the pure core in DRIVE on the quasi-static stand-in: compiled and numpy, paired.

    Each step feeds a gap estimate, odometry and the measured rpm and runs one update; the
    stand-in car's own arithmetic is done outside the timed span.  Two supervisors fly the
    same steps side by side, one on the compiled kernel and one on the numpy path
    (``FlightController.compiled = False``: linearisation and allocation in numpy, the
    kernel's reference), alternating which goes first: a busy machine slows both alike, so
    their ratio holds where the absolute figures do not.  Returns the two p50s (compiled,
    numpy), CPU microseconds.
    """
    from pmeds_ros.control.supervisor import Supervisor
    from pmeds_ros.edw.model import make_edw_model
    from pmeds_ros.flight.harness import level_gap, QuasiStaticCar
    values = load_params_file(CONFIG)
    model = make_edw_model(values)
    rigs = []
    for compiled in (True, False):
        sup = Supervisor({**values, 'liftoff_ramp_rpm_per_s': 3000.0}, model)
        sup.flight.compiled = compiled
        car = QuasiStaticCar(sup, model, values)
        car.step(0.0)
        sup.levitate(True)
        t, _, _ = car.run(0.0, 5.0)
        rigs.append((sup, car, []))
    if rigs[0][0].flight.law is None:
        print('core step: no compiled kernel (numba missing or a polynomial model)')
    for i in range(n):
        t += 0.005
        for sup, car, cpu in (rigs if i % 2 else rigs[::-1]):
            sup.set_twist(t, 1.0 if (i // 400) % 2 else 0.3, 0.2)
            car.v_x = sup.status().target_speed
            gap = level_gap(car.gap())
            start = time.thread_time_ns()
            sup.set_gap(t, gap)
            sup.set_odom(t, car.v_x, car.yaw_rate)
            sup.set_measured_rpm(t, sup.command)
            sup.update(t)
            cpu.append((time.thread_time_ns() - start) / 1e3)
    medians = []
    for (sup, _, cpu), name in zip(rigs, ('compiled', 'numpy')):
        medians.append(float(np.median(cpu[n // 10:])))
        print(f'core step (inputs + update), {name:8s} CPU us: {percentiles(cpu[n // 10:])}; '
              f'mode {sup.status().mode_name}')
    print(f'core step p50: compiled {medians[0]:.0f} us, numpy {medians[1]:.0f} us: '
          f'{medians[1] / medians[0]:.1f}x (goal <= 100 us on the quiet machine where the '
          f'numpy core took 466 us)')
    return medians[0], medians[1]


def heave_damping(seconds: float = 3.0) -> None:
    """Print the heave decay after a displacement, per working rpm, amplitude and damping.

    Flies the car model (ideal sensing): lift off, hover, then the car is displaced by the
    amplitude and left to the supervisor.  zeta from the first two positive peaks.
    """
    from pmeds_ros.control.supervisor import Supervisor
    from pmeds_ros.edw.model import equilibrium_gap
    from pmeds_ros.flight.harness import ClosedLoop
    from pmeds_ros.physics.car import CarSim
    values = load_params_file(CONFIG)
    share = weight_share_n(values)
    print('working rpm, damping N s/m, amplitude mm: zeta (first peaks), settling times')
    for working in (3500.0, 2500.0):
        for damping in (0.0, 150.0):
            for amplitude in (0.0001, 0.0005, 0.001, 0.002):
                sim = CarSim(values)
                sup = Supervisor({**values, 'working_rpm': working,
                                  'heave_damping_n_s_m': damping,
                                  'liftoff_ramp_rpm_per_s': 1500.0}, sim.model)
                loop = ClosedLoop(sup, sim)
                loop.run(0.1)
                sup.levitate(True)
                loop.run(6.0)
                rpm = sim.state.wheel_rpm.copy()
                gap = float(np.mean(equilibrium_gap(sim.model, rpm, share)))
                sim.reset(wheel_rpm=rpm, heave=gap + amplitude)
                start = loop.t
                loop.run(seconds)
                log = loop.array(start)
                h = log['heave'] - log['heave'][-100:].mean()
                t = log['t'] - start
                peaks = [i for i in range(1, len(h) - 1)
                         if h[i] > h[i - 1] and h[i] >= h[i + 1] and h[i] > 0]
                zeta = float('nan')
                if len(peaks) >= 2 and h[peaks[1]] > 0:
                    dec = np.log(h[peaks[0]] / h[peaks[1]])
                    zeta = dec / np.sqrt(4 * np.pi ** 2 + dec ** 2)

                def settle(limit: float) -> str:
                    out = np.flatnonzero(np.abs(h) > limit)
                    if not out.size:
                        return '0.00 s'
                    return f'{t[out[-1]]:.2f} s' if t[out[-1]] < seconds - 0.1 else \
                        f'> {seconds:.0f} s'
                print(f'  {working:6.0f} {damping:6.0f} {amplitude * 1e3:5.2f}: zeta {zeta:6.3f}'
                      f'  to 10 % {settle(0.1 * amplitude)}, to 0.1 mm {settle(1e-4)}'
                      f'  ({sup.mode.name})')


def relay() -> int:
    """Run the bare rclpy relay: cmd_vel Twist -> wheel_rpm/command WheelRpm at once."""
    import rclpy
    from geometry_msgs.msg import Twist
    from pmeds_msgs.msg import WheelRpm
    from pmeds_ros.nodes.common import COMMAND_QOS
    rclpy.init(args=sys.argv)
    node = rclpy.create_node('bare_relay')
    pub = node.create_publisher(WheelRpm, 'wheel_rpm/command', COMMAND_QOS)
    node.create_subscription(Twist, 'cmd_vel',
                             lambda m: pub.publish(WheelRpm(left_front=m.linear.x)),
                             COMMAND_QOS)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def bare() -> int:
    """Run a bare rclpy stand-in of the supervisor node: its floor of CPU.

    The same subscriptions, publishers, QoS, rates and executor as the supervisor node, and
    callbacks that do nothing but fill the messages: what the node's traffic costs in rclpy
    and the DDS before any supervising.
    """
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from pmeds_msgs.msg import GapState, SupervisorStatus, WheelRpm
    from pmeds_ros.nodes.common import COMMAND_OUT_QOS, COMMAND_QOS, LATCHED_QOS, spin_node
    values = load_params_file(CONFIG)

    def build():
        node = rclpy.create_node('bare_supervisor')
        command = node.create_publisher(WheelRpm, 'wheel_rpm/command', COMMAND_OUT_QOS)
        status = node.create_publisher(SupervisorStatus, 'supervisor/status', LATCHED_QOS)
        diagnostics = node.create_publisher(DiagnosticArray, 'diagnostics', COMMAND_QOS)
        held = {}
        for msg_type, topic in ((Twist, 'cmd_vel'), (GapState, 'gap'), (Odometry, 'odom'),
                                (WheelRpm, 'wheel_rpm/measured')):
            node.create_subscription(msg_type, topic, lambda m, t=topic: held.update({t: m}),
                                     COMMAND_QOS)

        def step() -> None:
            msg = WheelRpm()
            msg.header.stamp = node.get_clock().now().to_msg()
            command.publish(msg)
        node.create_timer(1.0 / 200.0, step)
        node.create_timer(1.0 / values.get('status_rate_hz', 10.0),
                          lambda: status.publish(SupervisorStatus()))
        node.create_timer(1.0, lambda: diagnostics.publish(DiagnosticArray(
            status=[DiagnosticStatus(name='bare')])))
        return node
    return spin_node(build, sys.argv)     # the nodes' own main loop and executor


def cpu_seconds(pid: int) -> float:
    """Return the user + system CPU seconds a process has used so far."""
    with open(f'/proc/{pid}/stat') as f:
        fields = f.read().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def node_bench(n_twists: int = 400, executor: str = 'events') -> dict[str, float]:
    """Latency cmd_vel -> wheel_rpm/command of the supervisor and of the bare relay.

    Returns the CPU shares (% of one core) of the supervisor and of its bare stand-in, both
    spinning in ``executor`` (``events`` or ``single``, as ``PMEDS_EXECUTOR``).
    """
    import rclpy
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from pmeds_msgs.msg import GapState, SupervisorStatus, WheelRpm
    from std_srvs.srv import SetBool

    from bench_physics_sim import stop_processes
    from pmeds_ros.conventions import WHEELS
    from pmeds_ros.edw.model import equilibrium_gap, make_edw_model
    from pmeds_ros.nodes.common import COMMAND_QOS, LATCHED_QOS

    values = load_params_file(CONFIG)
    model = make_edw_model(values)
    share = weight_share_n(values)
    table_rpm = np.linspace(0.0, 6000.0, 601)
    table_gap = np.maximum(equilibrium_gap(model, table_rpm, share, lo_m=0.0, hi_m=0.1),
                           values['car.resting_gap_m'])
    env = dict(os.environ, PYTHONUNBUFFERED='1', PMEDS_EXECUTOR=executor)
    py = sys.executable
    figures = {}
    procs = {
        'supervisor': subprocess.Popen(
            [py, '-m', 'pmeds_ros.nodes.supervisor', '--ros-args', '--params-file',
             str(CONFIG), '-p', 'liftoff_ramp_rpm_per_s:=3000.0', '-r', '__ns:=/sup'],
            env=env, cwd=ROOT),
        'relay': subprocess.Popen([py, __file__, '--relay', '--ros-args', '-r',
                                   '__ns:=/relay'], env=env, cwd=ROOT),
        'bare': subprocess.Popen([py, __file__, '--bare', '--ros-args', '-r', '__ns:=/bare'],
                                 env=env, cwd=ROOT),
    }
    rclpy.init()
    node = rclpy.create_node('bench_driver')
    last = {'sup': np.zeros(4)}
    received = {'sup': [], 'relay': []}
    status = {}

    def on_command(ns: str, msg: WheelRpm) -> None:
        received[ns].append(time.perf_counter())
        if ns == 'sup':
            last['sup'] = np.array([getattr(msg, w) for w in WHEELS])

    for ns in ('sup', 'relay'):
        node.create_subscription(WheelRpm, f'/{ns}/wheel_rpm/command',
                                 lambda m, ns=ns: on_command(ns, m), COMMAND_QOS)
    node.create_subscription(SupervisorStatus, '/sup/supervisor/status',
                             lambda m: status.update(mode=m.mode_name, faults=m.faults),
                             LATCHED_QOS)
    twist_pubs = {ns: node.create_publisher(Twist, f'/{ns}/cmd_vel', COMMAND_QOS)
                  for ns in ('sup', 'relay', 'bare')}
    # the supervisor's inputs, and the same to the bare stand-in
    feeds = [(node.create_publisher(GapState, f'/{ns}/gap', COMMAND_QOS),
              node.create_publisher(Odometry, f'/{ns}/odom', COMMAND_QOS),
              node.create_publisher(WheelRpm, f'/{ns}/wheel_rpm/measured', COMMAND_QOS))
             for ns in ('sup', 'bare')]

    def feed() -> None:
        gap = float(np.interp(np.mean(np.abs(last['sup'])), table_rpm, table_gap))
        g = GapState(left_front=gap, right_front=gap, left_rear=gap, right_rear=gap,
                     heave=gap, valid=True)
        rpm = WheelRpm(**{w: float(x) for w, x in zip(WHEELS, last['sup'])})
        for gap_pub, odom_pub, rpm_pub in feeds:
            gap_pub.publish(g)
            odom_pub.publish(Odometry())
            rpm_pub.publish(rpm)
    node.create_timer(0.005, feed)
    client = node.create_client(SetBool, '/sup/supervisor/levitate')

    def spin_for(seconds: float) -> None:
        end = time.perf_counter() + seconds
        while time.perf_counter() < end:
            rclpy.spin_once(node, timeout_sec=0.001)
    try:
        deadline = time.perf_counter() + 30.0
        while not client.service_is_ready() and time.perf_counter() < deadline:
            spin_for(0.1)
        spin_for(0.5)
        future = client.call_async(SetBool.Request(data=True))
        while not future.done():
            spin_for(0.01)
        print('levitate:', future.result().message)
        while status.get('mode') != 'HOVER' and time.perf_counter() < deadline + 20.0:
            spin_for(0.1)
        print('supervisor mode:', status.get('mode'), status.get('faults'))
        latency = {'sup': [], 'relay': []}
        cpu0, wall0 = cpu_seconds(procs['supervisor'].pid), time.perf_counter()
        bare0 = cpu_seconds(procs['bare'].pid)
        for i in range(n_twists):
            ns = 'sup' if i % 2 == 0 else 'relay'
            count = len(received[ns])
            msg = Twist()
            msg.linear.x = 0.2 if (i // 2) % 2 else 0.0
            sent = time.perf_counter()
            twist_pubs[ns].publish(msg)
            if ns == 'sup':
                twist_pubs['bare'].publish(msg)
            while len(received[ns]) == count or received[ns][-1] < sent:
                if time.perf_counter() - sent > 0.5:
                    break
                rclpy.spin_once(node, timeout_sec=0.0005)
            else:
                first = next(t for t in received[ns][count:] if t >= sent)
                latency[ns].append((first - sent) * 1e3)
            spin_for(0.013)          # desynchronise from the 200 Hz timer
        cpu = cpu_seconds(procs['supervisor'].pid) - cpu0
        bare_cpu = cpu_seconds(procs['bare'].pid) - bare0
        wall = time.perf_counter() - wall0
        print(f'cmd_vel -> wheel_rpm/command, ms  supervisor: {percentiles(latency["sup"])}')
        print(f'                                  bare relay: {percentiles(latency["relay"])}')
        print('supervisor mode after:', status.get('mode'), list(status.get('faults', [])))
        print(f'supervisor process CPU at 200 Hz: {100.0 * cpu / wall:.1f} % of one core '
              f'(over {wall:.1f} s, with its DDS traffic); bare rclpy stand-in with the same '
              f'traffic: {100.0 * bare_cpu / wall:.1f} % (supervisor / floor '
              f'{cpu / max(bare_cpu, 1e-9):.2f}; {executor} executor)')
        figures = {'cpu_percent': 100.0 * cpu / wall, 'floor_percent': 100.0 * bare_cpu / wall}
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        stop_processes(procs.values(), timeout=10.0)
    return figures


def main() -> int:
    """Parse the arguments and run the chosen benchmarks."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--node', action='store_true', help='also time the node over DDS')
    parser.add_argument('--damping', action='store_true',
                        help='also print the heave damping per working rpm and amplitude')
    parser.add_argument('--relay', action='store_true', help=argparse.SUPPRESS)
    parser.add_argument('--bare', action='store_true', help=argparse.SUPPRESS)
    args, _ = parser.parse_known_args()
    if args.relay:
        return relay()
    if args.bare:
        return bare()
    core_cost()
    if args.damping:
        heave_damping()
    if args.node:
        node_bench()
    return 0


if __name__ == '__main__':
    raise SystemExit(main())

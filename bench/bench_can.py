"""CAN figures: frames/s sustained on python-can's virtual bus, and the real bus load.

Run: ``.venv/bin/python bench/bench_can.py`` from the repository root.  Prints:
- the virtual bus's sustained throughput through :class:`CanBus` (send, Notifier, queue, drain),
- the driver's encode rate (ticks/s of four SET_RPM frames),
- the worst-case load of the default traffic on a 500 kbit/s bus.
"""

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from pmeds_ros.can import vesc  # noqa: E402
from pmeds_ros.can.bus import CanBus  # noqa: E402
from pmeds_ros.can.busload import bus_load, frame_bits_worst_case, vesc_traffic  # noqa: E402
from pmeds_ros.can.driver import MotorDriverCore  # noqa: E402


def virtual_throughput(frames: int = 20000) -> float:
    """Return frames/s from one CanBus to another until the last one is drained."""
    sender, receiver = CanBus('virtual', 'bench'), CanBus('virtual', 'bench')
    sender.open()
    receiver.open()
    msg = vesc.encode_set_rpm(1, 24500)
    got = 0
    start = time.perf_counter()
    for _ in range(frames):
        sender.send(msg)
        got += len(receiver.drain())
    while got < frames:
        got += len(receiver.drain())
        time.sleep(0.0005)
    elapsed = time.perf_counter() - start
    sender.close()
    receiver.close()
    return frames / elapsed


def encode_rate(ticks: int = 20000) -> float:
    """Return driver ticks/s (each encodes four SET_RPM frames)."""
    core = MotorDriverCore.from_params({})
    core.start(0.0)
    core.command([-3500.0, -3500.0, 3500.0, 3500.0], 0.0)
    start = time.perf_counter()
    for k in range(ticks):
        core.tick(k * 1e-5)
    return ticks / (time.perf_counter() - start)


def main() -> None:
    """Print the figures."""
    fps = virtual_throughput()
    print(f'virtual bus, CanBus -> CanBus (Notifier, queue): {fps:8.0f} frames/s sustained')
    print(f'driver tick (4 x SET_RPM encode):                 {encode_rate():8.0f} ticks/s')
    bitrate = 500000
    print(f'\nworst-case bus load at {bitrate // 1000} kbit/s (4-byte frame '
          f'{frame_bits_worst_case(4)} bits, 8-byte {frame_bits_worst_case(8)} bits):')
    traffic = vesc_traffic()
    for s in traffic:
        print(f'  {s.name:9s} {s.count} x {s.rate_hz:5.1f} Hz x {s.data_bytes} B '
              f'= {s.bits_per_second:7.0f} bit/s')
    print(f'  total {sum(s.bits_per_second for s in traffic):.0f} bit/s = '
          f'{100 * bus_load(traffic, bitrate):.1f} % of the bus')
    print(f'  (with SET_RPM at 50 Hz: {100 * bus_load(vesc_traffic(command_rate=50.0)):.1f} %)')
    print(f'  4-byte frames alone could reach {bitrate // frame_bits_worst_case(4)} frames/s')


if __name__ == '__main__':
    main()

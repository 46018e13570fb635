"""CAN bus load from frame sizes, with worst-case bit stuffing (classical CAN 2.0)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable


def frame_bits_worst_case(data_bytes: int, extended: bool = True) -> int:
    """Return the most bits a data frame can take on the wire, interframe space included.

    An extended frame has 67 + 8n bits (SOF to the 3-bit interframe space), of which the
    54 + 8n from SOF to the CRC are stuffed, at worst one bit per four after the first:
    120 bits with 4 data bytes, 160 with 8.  A standard frame has 47 + 8n, 34 + 8n stuffed.

    :raises ValueError: for a data length outside 0-8.
    """
    if not 0 <= data_bytes <= 8:
        raise ValueError(f'a classical CAN frame carries 0-8 data bytes, not {data_bytes}')
    fixed, stuffed = (67, 54) if extended else (47, 34)
    return fixed + 8 * data_bytes + (stuffed + 8 * data_bytes - 1) // 4


@dataclass(frozen=True)
class FrameStream:
    """A periodic frame: its name, data bytes, rate (Hz) and how many senders send it."""

    name: str
    data_bytes: int
    rate_hz: float
    count: int = 1

    @property
    def bits_per_second(self) -> float:
        """Worst-case bit/s of the stream."""
        return frame_bits_worst_case(self.data_bytes) * self.rate_hz * self.count


def vesc_traffic(motors: int = 4, command_rate: float = 100.0, status_rate: float = 50.0,
                 slow_status_rate: float = 5.0) -> tuple[FrameStream, ...]:
    """Return the driver's traffic: SET_RPM per motor, STATUS, STATUS_4 and STATUS_5 back."""
    return (FrameStream('SET_RPM', 4, command_rate, motors),
            FrameStream('STATUS', 8, status_rate, motors),
            FrameStream('STATUS_4', 8, slow_status_rate, motors),
            FrameStream('STATUS_5', 8, slow_status_rate, motors))


def bus_load(streams: Iterable[FrameStream], bitrate: float = 500000.0) -> float:
    """Return the worst-case fraction (0-1) of the bus the streams take."""
    return sum(s.bits_per_second for s in streams) / bitrate

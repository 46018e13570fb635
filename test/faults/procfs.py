"""What /proc tells about a node process: environment, CPU, memory, UDP sockets, domains.

Import through :mod:`graph_harness`, which re-exports all of it.
"""

from __future__ import annotations

import os
import random
import re
import time
from pathlib import Path

from rosproc import MAX_DOMAIN_ID, worker_domains


def environ(pid: int, settle_s: float = 2.0) -> dict[str, str]:
    """Return the environment a process was started with.

    A process caught in its exec (Popen returns once the old image is gone, before the
    kernel has laid out the new one's environment) reads as empty: read again for up to
    ``settle_s`` until it is not.
    """
    deadline = time.monotonic() + settle_s
    raw = Path(f'/proc/{pid}/environ').read_bytes()
    while not raw and time.monotonic() < deadline:
        time.sleep(0.01)
        raw = Path(f'/proc/{pid}/environ').read_bytes()
    pairs = (item.split(b'=', 1) for item in raw.split(b'\0') if b'=' in item)
    return {k.decode(errors='replace'): v.decode(errors='replace') for k, v in pairs}


def children(pid: int) -> list[int]:
    """Return every descendant of a process (from /proc/*/stat parent ids)."""
    parents: dict[int, list[int]] = {}
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit():
            try:
                ppid = int(proc_stat(int(entry.name))[1])
            except (OSError, IndexError, ValueError):
                continue
            parents.setdefault(ppid, []).append(int(entry.name))
    found, todo = [], [pid]
    while todo:
        for child in parents.get(todo.pop(), []):
            found.append(child)
            todo.append(child)
    return found


def proc_stat(pid: int) -> list[str]:
    """Return the fields of /proc/<pid>/stat after the command name (0 = state, 1 = ppid)."""
    text = Path(f'/proc/{pid}/stat').read_text()
    return text[text.rindex(')') + 2:].split()


def cpu_seconds(pid: int) -> float:
    """Return the user + system CPU seconds of a process (its threads included)."""
    fields = proc_stat(pid)
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def rss_bytes(pid: int) -> int:
    """Return the resident set size of a process, bytes."""
    for line in Path(f'/proc/{pid}/status').read_text().splitlines():
        if line.startswith('VmRSS:'):
            return int(line.split()[1]) * 1024
    return 0


def udp_sockets(pid: int) -> list[tuple[str, int]]:
    """Return the local (address, port) of every IPv4/IPv6 UDP socket the process holds."""
    inodes = set()
    for fd in Path(f'/proc/{pid}/fd').iterdir():
        try:
            m = re.match(r'socket:\[(\d+)\]', os.readlink(fd))
        except OSError:
            continue
        if m:
            inodes.add(m.group(1))
    found = []
    for table, width in (('/proc/net/udp', 8), ('/proc/net/udp6', 32)):
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            if fields[9] in inodes:
                address, port = fields[1].split(':')
                found.append((_address(address, width), int(port, 16)))
    return found


def _address(hex_address: str, width: int) -> str:
    """Render a /proc/net address (little-endian 32-bit words) as text."""
    raw = bytes.fromhex(hex_address)
    words = b''.join(raw[i:i + 4][::-1] for i in range(0, len(raw), 4))
    if width == 8:
        return '.'.join(str(b) for b in words)
    import ipaddress
    return str(ipaddress.IPv6Address(words))


def busy_domains() -> set[int]:
    """Return the domains with any RTPS port bound on this host (any participant)."""
    busy = set()
    for table in ('/proc/net/udp', '/proc/net/udp6'):
        for line in Path(table).read_text().splitlines()[1:]:
            port = int(line.split()[1].split(':')[1], 16)
            if 7400 <= port < 7400 + 250 * 233:
                busy.add((port - 7400) // 250)
    return busy


def free_domain(seed: int | None = None) -> int:
    """Return a ROS domain (1 to ``MAX_DOMAIN_ID``) where no participant of this host has a port.

    test/conftest.py checks the first participant's port only, so a domain whose first
    participant left while others stay looks free there; a graph that lives for minutes (the
    module-scoped ones here, the soak) takes a domain of its own from this instead.
    """
    rng = random.Random(seed if seed is not None else os.getpid() + time.monotonic_ns())
    busy = busy_domains()
    free = [d for d in worker_domains() if d not in busy]
    if not free:
        raise RuntimeError(f'every ROS domain 1-{MAX_DOMAIN_ID} is in use on this host')
    return rng.choice(free)


def domain_ports(domain_id: int) -> range:
    """Return the UDP ports RTPS uses for a domain (PB 7400 + DG 250 x domain, 250 ports)."""
    base = 7400 + 250 * domain_id
    return range(base, base + 250)

"""compare_runs: tell whether recorded flights are the same flight, ``compare_runs BAG BAG``.

A flight in lockstep is a pure function of its scenario, parameters and seed
(docs/lockstep.md): every bag of it holds the same ``wheel_rpm/command`` at every sim stamp
and the same mode changes at the same stamps.  This reads those from each bag, compares every
bag with the first and prints what differs.  Exit 0 when all agree within ``--tolerance-rpm``
(default 1e-9 rpm), 1 when not, 2 on bad use.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path
import sys

import numpy as np

from pmeds_ros import topics
from pmeds_ros.control.modes import Mode
from pmeds_ros.conventions import WHEELS
from pmeds_ros.tools.bag_series import match_topic


@dataclass
class FlightTrace:
    """What a bag says the supervisor did: its commands by sim stamp and its mode changes."""

    commands: dict[int, np.ndarray]        # header stamp (ns) -> four rpm
    mode_changes: list[tuple[int, int]]    # (header stamp ns, mode), each change of mode

    def until_landed(self) -> 'FlightTrace':
        """Return the trace up to the landing's IDLE (the first IDLE after another mode).

        What the graph does after the scenario ended (its shutdown) is not part of the
        flight: the nodes stop at whatever instant their signal reaches them.
        """
        idle = int(Mode.IDLE)
        end = next((t for i, (t, mode) in enumerate(self.mode_changes)
                    if mode == idle and i > 0), None)
        if end is None:
            return self
        return FlightTrace({t: v for t, v in self.commands.items() if t <= end},
                           [m for m in self.mode_changes if m[0] <= end])


def read_trace(bag: str | Path, namespace: str = '') -> FlightTrace:
    """Read the commands and mode changes of one bag (exact header stamps).

    :raises FileNotFoundError: when there is no bag at ``bag``.
    """
    from rosbags.highlevel import AnyReader
    from pmeds_ros.bag.types import typestore

    path = Path(bag)
    if not (path / 'metadata.yaml').is_file():
        raise FileNotFoundError(f'{path} is not a rosbag2 bag (no metadata.yaml)')
    commands: dict[int, np.ndarray] = {}
    statuses: list[tuple[int, int]] = []
    with AnyReader([path], default_typestore=typestore()) as reader:
        names = [c.topic for c in reader.connections]
        wanted = {match_topic(names, topics.WHEEL_RPM_COMMAND, namespace): 'command',
                  match_topic(names, topics.SUPERVISOR_STATUS, namespace): 'status'}
        conns = [c for c in reader.connections if c.topic in wanted]
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            stamp = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
            if wanted[conn.topic] == 'command':
                commands[stamp] = np.array([getattr(msg, w) for w in WHEELS], dtype=float)
            else:
                statuses.append((stamp, int(msg.mode)))
    statuses.sort(key=lambda s: s[0])     # stable: statuses of one stamp in publish order
    changes = [s for i, s in enumerate(statuses) if i == 0 or s[1] != statuses[i - 1][1]]
    return FlightTrace(commands, changes)


def differences(a: FlightTrace, b: FlightTrace, tolerance_rpm: float = 1e-9) -> list[str]:
    """Return what differs between two traces (empty: the same flight).

    Commands are compared at every stamp both hold; stamps only one holds are reported too.
    """
    problems = []
    common = sorted(set(a.commands) & set(b.commands))
    only = sorted(set(a.commands) ^ set(b.commands))
    if only:
        problems.append(f'{len(only)} command stamps are in one bag only '
                        f'({len(a.commands)} vs {len(b.commands)} commands; from '
                        f't={only[0] * 1e-9:.3f} s to t={only[-1] * 1e-9:.3f} s)')
    if common:
        diff = np.array([np.max(np.abs(a.commands[t] - b.commands[t])) for t in common])
        worst = int(np.argmax(diff))
        if diff[worst] > tolerance_rpm:
            first = int(np.argmax(diff > tolerance_rpm))
            problems.append(f'{int((diff > tolerance_rpm).sum())} of {len(common)} commands '
                            f'differ by more than {tolerance_rpm:g} rpm, first at t='
                            f'{common[first] * 1e-9:.3f} s, most {diff[worst]:.3g} rpm at '
                            f't={common[worst] * 1e-9:.3f} s')
    else:
        problems.append('no command stamp in common')
    if a.mode_changes != b.mode_changes:
        problems.append(f'mode changes differ: {_modes(a)} vs {_modes(b)}')
    return problems


def _modes(trace: FlightTrace) -> str:
    return ', '.join(f'{mode}@{t * 1e-9:.3f}' for t, mode in trace.mode_changes)


def main(argv: list[str] | None = None) -> int:
    """Compare bags; see the module docstring."""
    p = argparse.ArgumentParser(prog='compare_runs', description=__doc__.split('\n')[0])
    p.add_argument('bags', nargs='+', help='bag folders; each is compared with the first')
    p.add_argument('--tolerance-rpm', type=float, default=1e-9)
    p.add_argument('--namespace', default='')
    p.add_argument('--until-landed', action='store_true',
                   help='compare up to the landing\'s IDLE only (not the graph\'s shutdown)')
    args = p.parse_args(argv)
    if len(args.bags) < 2:
        p.error('give at least two bags')
    try:
        traces = [read_trace(b, args.namespace) for b in args.bags]
        if args.until_landed:
            traces = [t.until_landed() for t in traces]
    except FileNotFoundError as err:
        print(f'compare_runs: {err}', file=sys.stderr)
        return 2
    same = True
    first = traces[0]
    print(f'{args.bags[0]}: {len(first.commands)} commands, modes {_modes(first)}')
    for bag, trace in zip(args.bags[1:], traces[1:]):
        problems = differences(first, trace, args.tolerance_rpm)
        same &= not problems
        print(f'{bag}: ' + ('the same flight' if not problems else '; '.join(problems)))
    return 0 if same else 1


if __name__ == '__main__':
    raise SystemExit(main())

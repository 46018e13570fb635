"""The physics_sim node's diagnostics as plain data (no rclpy): what to say, at what level.

:class:`SimReporter` turns the pacer's, the command gate's and the faults' state into
``(name, level, message, values)`` entries; it remembers the previous report so that an
overrun or a refused command raises a WARN in the report that follows it, not forever.
"""

from __future__ import annotations

from typing import Any

from pmeds_ros.sim.faults import Faults
from pmeds_ros.sim.runtime import CommandGate, SimPacer

OK, WARN, ERROR = 'OK', 'WARN', 'ERROR'
Entry = tuple[str, str, str, dict[str, Any]]


class SimReporter:
    """Diagnostics entries of one simulator, relative to the previous report.

    :param wall_now: wall time of the start (s, monotonic).
    """

    def __init__(self, wall_now: float) -> None:
        self.restart(wall_now)

    def restart(self, wall_now: float, steps: int = 0) -> None:
        """Measure the achieved factor from ``wall_now`` and ``steps`` on."""
        self._wall, self._steps, self._overruns, self._refused = wall_now, steps, 0, 0

    def report(self, wall_now: float, pacer: SimPacer, gate: CommandGate, faults: Faults,
               diverged: int, last_refusal: str = '') -> list[Entry]:
        """Return the entries: 'simulation', 'commands', then one per active fault.

        :param wall_now: wall time now (s, monotonic).
        :param diverged: how many times the physics state was found non-finite and reset.
        :param last_refusal: why the last refused command was refused.
        """
        now_s = pacer.steps * pacer.step_s
        elapsed = max(wall_now - self._wall, 1e-9)
        achieved = (pacer.steps - self._steps) * pacer.step_s / elapsed
        lagging = pacer.overruns > self._overruns
        fresh_refusals = gate.refused_total > self._refused
        self._wall, self._steps = wall_now, pacer.steps
        self._overruns, self._refused = pacer.overruns, gate.refused_total

        level = ERROR if diverged else WARN if lagging else OK
        message = ('physics diverged and was reset' if diverged else
                   'cannot sustain real_time_factor' if lagging else 'running')
        entries = [('simulation', level, message, {
            'sim_time_s': f'{now_s:.3f}', 'real_time_factor': pacer.factor,
            'achieved_factor': f'{achieved:.2f}', 'overruns': pacer.overruns,
            'lost_sim_time_s': f'{pacer.lost_sim_s:.3f}', 'diverged': diverged})]

        mode = gate.mode(now_s)
        message = {'idle': 'no command yet: motors idle', 'active': 'commanded',
                   'timed_out': f'command timed out: motors {gate.action}'}[mode]
        if fresh_refusals:
            message += f'; refused {gate.refused_total} bad command(s) in all'
        entries.append(('commands', WARN if mode == 'timed_out' or fresh_refusals else OK,
                        message, {
                            'mode': mode, 'accepted': gate.accepted,
                            'refused': gate.refused_total,
                            **{f'refused_{k}': v for k, v in gate.refused.items()},
                            'last_refusal': last_refusal,
                            'command_rpm': gate.rpm.tolist()}))
        entries += [(name, WARN, text, {}) for name, text in faults.active()]
        return entries

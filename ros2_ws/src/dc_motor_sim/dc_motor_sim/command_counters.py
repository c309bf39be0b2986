"""Counts of the motor simulator's command events and percentiles of its command latency.

Pure Python (no ROS): the node counts every command it receives in a :class:`CommandCounters`
and reports the nearest-rank percentiles of the sample-to-command latency on /diagnostics.
"""

import math
from typing import Counter, Sequence

__all__ = ['CommandCounters', 'histogram_percentile', 'LATENCY_BIN_NS', 'percentile']

# Bin width [ns] of the histogram of every latency since the start (the run's percentiles):
# 10 us, a tenth of the finest figure worth reporting at 1 kHz; bounded memory in a long run.
LATENCY_BIN_NS = 10_000


def percentile(ordered: Sequence[int], fraction: float) -> int:
    """Nearest-rank percentile of a sorted, non-empty sequence."""
    rank = max(1, math.ceil(fraction * len(ordered)))
    return ordered[rank - 1]


def histogram_percentile(histogram: Counter[int], total: int, fraction: float) -> int:
    """Nearest-rank percentile [ns] of a latency histogram: the upper edge of its bin."""
    rank = max(1, math.ceil(fraction * total))
    seen = 0
    for index in sorted(histogram):
        seen += histogram[index]
        if seen >= rank:
            return (index + 1) * LATENCY_BIN_NS
    raise ValueError('empty histogram')


class CommandCounters:
    """Counts of command events since the start, published on /diagnostics.

    A command answers the sample whose stamp it carries. In real time sample k is current
    from its tick until the tick of k + 1, its deadline (start + (k + 1) sample_time). The
    command of the current sample is applied: in time before the deadline, late after it
    (the simulator's own tick is late then). A command of an older sample is stale: it is
    counted and dropped, never applied. In lock-step the answer of the current sample steps
    the motor and an answer to an older one is stale.
    """

    def __init__(self) -> None:
        self.commands_received = 0
        self.commands_rejected_nonfinite = 0
        self.commands_clamped = 0
        # Real time: first commands of their sample that came before its deadline.
        self.commands_in_time = 0
        # Real time: commands of the current sample that came after its deadline (applied).
        self.late_commands = 0
        # Commands of a sample older than the current one (dropped).
        self.commands_stale = 0
        # Commands whose stamp is no published sample: off the sample grid, ahead of the
        # current sample, or before sample 0 (dropped).
        self.commands_unmatched = 0
        # Real time: samples whose deadline passed, from the first answered sample on, and
        # those of them without a command in time.
        self.deadlines = 0
        self.deadline_misses = 0
        # Real time: samples the simulator itself stepped more than one period late.
        self.missed_ticks = 0
        self.command_timeouts = 0
        self.resends = 0

    def problems(self) -> dict[str, int]:
        """Counters whose increase deserves a warning."""
        return {
            'commands_rejected_nonfinite': self.commands_rejected_nonfinite,
            'commands_stale': self.commands_stale,
            'commands_unmatched': self.commands_unmatched,
            'late_commands': self.late_commands,
            'deadline_misses': self.deadline_misses,
            'missed_ticks': self.missed_ticks,
            'command_timeouts': self.command_timeouts,
            'resends': self.resends,
        }

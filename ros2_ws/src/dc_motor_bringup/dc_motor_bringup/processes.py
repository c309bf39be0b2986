"""The node processes of a run: started in their own groups, stopped by escalating signals.

Pure Python (the standard library), no rclpy. Every node process of a multi-process run gets
SIGINT when the bring-up dies (:func:`parent_death_signal`), and :func:`stop_processes` ends
them all at once, SIGINT, then SIGTERM, then SIGKILL, each after a bounded wait.
:class:`StopRequest` is the signal handler of the bring-up itself.
"""

from __future__ import annotations

import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from types import FrameType
from typing import Callable, List, Optional, Sequence

__all__ = ['StopRequest', 'log_tail', 'parent_death_signal', 'process_cpu_seconds',
           'stop_processes']

# Wall time [s] nodes get to exit after SIGINT, then after SIGTERM, before SIGKILL.
_SIGINT_WAIT = 5.0
_SIGTERM_WAIT = 2.0
_LOG_TAIL_LINES = 15


def parent_death_signal() -> Optional[Callable[[], None]]:
    """preexec_fn that makes a child receive SIGINT if the bring-up dies (Linux only)."""
    if not sys.platform.startswith('linux'):
        return None
    import ctypes

    prctl = ctypes.CDLL(None, use_errno=True).prctl
    pr_set_pdeathsig = 1
    sigint = int(signal.SIGINT)

    def set_death_signal() -> None:
        prctl(pr_set_pdeathsig, sigint)

    return set_death_signal


def stop_processes(processes: Sequence['subprocess.Popen[bytes]'],
                   sigint_wait_s: float = _SIGINT_WAIT,
                   sigterm_wait_s: float = _SIGTERM_WAIT) -> List[Optional[int]]:
    """Stop node processes started with start_new_session=True: SIGINT, SIGTERM, SIGKILL.

    Each escalation goes to the whole process group, to all processes at once, after a
    bounded wait. Returns the exit codes in order.
    """
    for sig, wait_s in ((signal.SIGINT, sigint_wait_s), (signal.SIGTERM, sigterm_wait_s),
                        (signal.SIGKILL, None)):
        running = [process for process in processes if process.poll() is None]
        if not running:
            break
        for process in running:
            try:
                os.killpg(process.pid, sig)
            except ProcessLookupError:
                pass
        deadline = time.monotonic() + (wait_s if wait_s is not None else 10.0)
        for process in running:
            try:
                process.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                pass
    return [process.poll() for process in processes]


class StopRequest:
    """Set from a signal handler: the run stops at the next turn of the loop."""

    def __init__(self) -> None:
        self.signum: Optional[int] = None

    def __call__(self, signum: int, frame: Optional[FrameType]) -> None:
        if self.signum is None:
            self.signum = signum

    @property
    def requested(self) -> bool:
        """True once a signal came."""
        return self.signum is not None


def log_tail(path: Path, lines: int = _LOG_TAIL_LINES) -> str:
    try:
        text = path.read_text(errors='replace').splitlines()
    except OSError:
        return ''
    return '\n'.join('    ' + line for line in text[-lines:])


def process_cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process [s] from /proc (0 once it has gone)."""
    try:
        stat = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return 0.0
    fields = stat[stat.rfind(')') + 2:].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')

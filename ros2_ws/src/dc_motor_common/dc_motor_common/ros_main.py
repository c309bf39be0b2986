"""The ``main()`` of a node executable: start, spin until SIGINT or SIGTERM, stop cleanly.

Shared by the packages' executables, so that every node process starts, spins and stops the
same way::

    def main(args=None):
        return run_node('controller', ControllerNode, args)

Why not ``rclpy.spin(node)`` with rclpy's own signal handler: that handler shuts the context
down at once, in the middle of whatever callback is running. A publisher then raises
``RCLError: publisher's context is invalid``, or the executor raises a ``RuntimeError`` while
taking a message, and the process exits with a traceback and status 1 instead of 0 (both
happen when SIGINT hits a node in the middle of a lock-step run). Here the signal only
sets a flag; the executor finishes the callback it is in, and the nodes are destroyed and the
context shut down after spinning has stopped.

Process options, on the command line before ``--ros-args`` (``ros2 run <pkg> <exe>
--executor single --sched-fifo 10 --ros-args ...``):

- ``--executor events|single``: rclpy's ``EventsExecutor`` (the default; spun with
  ``spin_once``, as its ``spin()`` can hang holding the GIL) or the
  ``SingleThreadedExecutor``. Both are single-threaded. The events executor spends several
  times less CPU passing a message from one node to another through DDS in one process
  (``scripts/graph_bench.py`` measures the whole loop).
- ``--sched-fifo N``: run the process (and the DDS threads it starts) under ``SCHED_FIFO``
  priority N in 1..99, where the OS permits it (root, ``CAP_SYS_NICE`` or an ``rtprio``
  limit in ``/etc/security/limits.conf``). Never required: where it is not permitted, the
  process says so on stderr, tries ``--nice`` (if given) and runs on.
- ``--nice N``: add N to the process's nice value (negative: higher priority; permitted to
  root or under a ``nice`` limit); refused the same way.

Garbage collection. After start-up the objects alive are frozen out of the collector
(``gc.freeze``): a full collection of a node process (rclpy, numpy, the message types, about 40 000
objects) takes several milliseconds, more inside a running loop. The automatic collector is then
turned off, and the collections it would have run (by the same thresholds) run between callbacks,
at the process's safe point when it names one (``safe_point``: the adaptive loop's is right after a
command went out, so that a collection never delays an answer), or between any two callbacks once
ten times the young threshold is pending. A young collection takes a fraction of a millisecond,
once every few hundred samples.

Exit status: 0 after SIGINT, SIGTERM or an external shutdown; 2 if a parameter or a process
option is invalid (the message names it, on stderr).
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import gc
import os
import signal
import sys
from types import FrameType
from typing import Any, Callable, List, Optional, Sequence, TypeVar

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from rclpy.utilities import remove_ros_args

__all__ = ['EXECUTORS', 'EXIT_INVALID_PARAMETER', 'EXIT_OK', 'GarbagePolicy', 'ProcessOptions',
           'apply_priority', 'make_executor', 'parse_process_options', 'run_node', 'run_nodes']

# Longest time [s] between a signal and the end of spinning: the executor's wait is bounded so
# that the flag set by the signal handler is seen (a Python handler runs only when the wait
# returns to the interpreter).
STOP_POLL_PERIOD = 0.1

EXIT_OK = 0
EXIT_INVALID_PARAMETER = 2

#: Executors a process can spin on (``--executor``); the first is the default.
EXECUTORS = ('events', 'single')
# Pending young objects, in multiples of the collector's own threshold, after which a
# collection runs between any two callbacks even without a safe point (a node that stopped
# answering must not grow without bound).
_SAFE_POINT_PATIENCE = 10

NodeT = TypeVar('NodeT', bound=Node)


@dataclass(frozen=True)
class ProcessOptions:
    """How a node process spins (see the module docstring).

    Attributes
    ----------
    executor : str
        ``'events'`` or ``'single'``.
    sched_fifo : int
        SCHED_FIFO priority in 1..99, or 0 for the normal scheduler.
    nice : int
        Increment of the nice value in -20..19 (0: unchanged).
    """

    executor: str = EXECUTORS[0]
    sched_fifo: int = 0
    nice: int = 0

    def __post_init__(self) -> None:
        """Validate the fields."""
        if self.executor not in EXECUTORS:
            raise ValueError(f'--executor {self.executor!r} is invalid: must be one of '
                             f'{", ".join(EXECUTORS)}')
        if not 0 <= self.sched_fifo <= 99:
            raise ValueError(f'--sched-fifo {self.sched_fifo} is out of range: must be in '
                             '1..99 (0: the normal scheduler)')
        if not -20 <= self.nice <= 19:
            raise ValueError(f'--nice {self.nice} is out of range: must be in -20..19')

    def arguments(self) -> List[str]:
        """Return the command-line arguments that give these options."""
        args = ['--executor', self.executor]
        if self.sched_fifo:
            args += ['--sched-fifo', str(self.sched_fifo)]
        if self.nice:
            args += ['--nice', str(self.nice)]
        return args


def parse_process_options(args: Optional[Sequence[str]]) -> ProcessOptions:
    """Read ``--executor``, ``--sched-fifo`` and ``--nice`` from a node's command line.

    Parameters
    ----------
    args : sequence of str, optional
        The whole command line, program name first (``sys.argv`` if None); ROS arguments
        and other arguments are left alone.

    Raises
    ------
    ValueError
        If an option is invalid (the message names it).
    """
    argv = list(sys.argv if args is None else args)
    parser = argparse.ArgumentParser(add_help=False, allow_abbrev=False)
    parser.add_argument('--executor', default=EXECUTORS[0])
    parser.add_argument('--sched-fifo', type=int, default=0)
    parser.add_argument('--nice', type=int, default=0)
    try:
        known, _ = parser.parse_known_args(remove_ros_args(argv)[1:])
    except SystemExit as error:  # argparse exits on a malformed value
        raise ValueError(f'invalid process option in {argv[1:]}') from error
    return ProcessOptions(known.executor, known.sched_fifo, known.nice)


def apply_priority(options: ProcessOptions) -> str:
    """Raise the scheduling priority of this process as asked, where the OS permits it.

    Called before ``rclpy.init``, so that the DDS threads started later inherit the policy.

    Returns
    -------
    str
        What the process runs under, e.g. ``'SCHED_FIFO 10'``, ``'nice -5'``, ``'normal'``;
        a refusal is also written to stderr.
    """
    if options.sched_fifo:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(options.sched_fifo))
            return f'SCHED_FIFO {options.sched_fifo}'
        except (OSError, AttributeError) as error:
            print(f'SCHED_FIFO {options.sched_fifo} is not permitted here ({error}); running '
                  'on the normal scheduler', file=sys.stderr)
    if options.nice:
        try:
            value = os.nice(options.nice)
            return f'nice {value}'
        except OSError as error:
            print(f'nice {options.nice} is not permitted here ({error})', file=sys.stderr)
    return 'normal'


def make_executor(kind: str, context: Any = None) -> Any:
    """Return a single-threaded executor: ``'events'`` (EventsExecutor) or ``'single'``."""
    if kind == 'events':
        from rclpy.experimental import EventsExecutor

        return EventsExecutor(context=context)
    return SingleThreadedExecutor(context=context)


class GarbagePolicy:
    """Collections of the garbage collector at safe points instead of inside callbacks.

    ``start()`` freezes what is alive and turns the automatic collector off; ``after_callback``
    runs, between two callbacks, the collection the collector's own thresholds call for, when
    ``safe`` is true or when ``_SAFE_POINT_PATIENCE`` times the young threshold is pending;
    ``stop()`` turns the automatic collector back on and unfreezes.
    """

    def __init__(self) -> None:
        self._was_enabled = gc.isenabled()
        self.collections = 0

    def start(self) -> None:
        """Freeze the objects alive and turn the automatic collector off."""
        gc.collect()
        gc.freeze()
        gc.disable()

    def after_callback(self, safe: bool) -> None:
        """Run the collection that is due, if this is a safe point or it waited too long."""
        counts = gc.get_count()
        thresholds = gc.get_threshold()
        if counts[0] < thresholds[0]:
            return
        if not safe and counts[0] < _SAFE_POINT_PATIENCE * thresholds[0]:
            return
        generation = 0
        if counts[1] >= thresholds[1]:
            generation = 2 if counts[2] >= thresholds[2] else 1
        gc.collect(generation)
        self.collections += 1

    def stop(self) -> None:
        """Restore the automatic collector and unfreeze."""
        if self._was_enabled:
            gc.enable()
        gc.unfreeze()


def run_node(name: str, make_node: Callable[[], NodeT], args: Optional[List[str]] = None,
             outcome: Optional[Callable[[NodeT], Optional[int]]] = None,
             on_signal: Optional[Callable[[NodeT], None]] = None) -> int:
    """Create the node with ``make_node()`` and spin it (see ``run_nodes``).

    Parameters
    ----------
    name
        Executable name, used to prefix the message of an invalid parameter.
    make_node
        Builds the node; may raise ``ValueError`` or ``ParameterException`` for an invalid
        parameter.
    args
        The command line (``sys.argv`` if None): process options, then ROS arguments.
    outcome
        For a node that finishes by itself (the bag player): called after every spin; an int
        ends the run with that exit status, None spins on.
    on_signal
        Called with the node when SIGINT or SIGTERM stopped it (before it is destroyed).

    Returns
    -------
    int
        The exit status (see the module docstring), or what ``outcome`` returned.
    """
    return run_nodes(
        name, lambda: [make_node()], args,
        outcome=None if outcome is None else lambda nodes: outcome(nodes[0]),
        on_signal=None if on_signal is None else lambda nodes: on_signal(nodes[0]))


def run_nodes(name: str, make_nodes: Callable[[], Sequence[NodeT]],
              args: Optional[List[str]] = None,
              outcome: Optional[Callable[[Sequence[NodeT]], Optional[int]]] = None,
              on_signal: Optional[Callable[[Sequence[NodeT]], None]] = None,
              safe_point: Optional[Callable[[Sequence[NodeT]], bool]] = None) -> int:
    """Create nodes with ``make_nodes()`` and spin them on one single-threaded executor.

    Parameters
    ----------
    name, args, outcome, on_signal
        As for ``run_node``; ``outcome`` and ``on_signal`` get every node.
    make_nodes
        Builds the nodes (after ``rclpy.init``); may raise ``ValueError`` or
        ``ParameterException`` for an invalid parameter, having destroyed what it built.
    safe_point
        Called after every callback with the nodes: True where a garbage collection delays
        nothing urgent (see the module docstring); None: every callback's end is one.

    Returns
    -------
    int
        The exit status (see the module docstring), or what ``outcome`` returned.
    """
    try:
        options = parse_process_options(args)
    except ValueError as error:
        print(f'{name}: {error}', file=sys.stderr)
        return EXIT_INVALID_PARAMETER
    stop_signals: List[int] = []

    def request_stop(signum: int, frame: Optional[FrameType]) -> None:
        stop_signals.append(signum)

    previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        priority = apply_priority(options)
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        try:
            return _spin(name, make_nodes, options, priority, stop_signals, outcome,
                         on_signal, safe_point)
        finally:
            rclpy.try_shutdown()
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _spin(name: str, make_nodes: Callable[[], Sequence[NodeT]], options: ProcessOptions,
          priority: str, stop_signals: List[int],
          outcome: Optional[Callable[[Sequence[NodeT]], Optional[int]]],
          on_signal: Optional[Callable[[Sequence[NodeT]], None]],
          safe_point: Optional[Callable[[Sequence[NodeT]], bool]]) -> int:
    try:
        nodes = list(make_nodes())
    except (ValueError, ParameterException) as error:
        print(f'{name}: invalid parameter: {error}', file=sys.stderr)
        return EXIT_INVALID_PARAMETER
    nodes[0].get_logger().info(f'{name}: {options.executor} executor, {priority} scheduling')
    garbage = GarbagePolicy()
    garbage.start()
    executor = make_executor(options.executor)
    status: Optional[int] = None
    try:
        for node in nodes:
            executor.add_node(node)
        while not stop_signals and rclpy.ok() and status is None:
            executor.spin_once(timeout_sec=STOP_POLL_PERIOD)
            garbage.after_callback(safe_point is None or safe_point(nodes))
            if outcome is not None:
                status = outcome(nodes)
        if stop_signals and on_signal is not None:
            on_signal(nodes)
    except ExternalShutdownException:
        pass
    finally:
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
        garbage.stop()
    return EXIT_OK if status is None else status

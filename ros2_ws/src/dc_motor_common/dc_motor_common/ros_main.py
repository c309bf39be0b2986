"""The ``main()`` of a node executable: start, spin until SIGINT or SIGTERM, stop cleanly.

Shared by the three packages' executables (``adaptive_pd`` and ``dc_motor_sim`` depend on
this package already), so that every node stops the same way::

    def main(args=None):
        return run_node('controller', ControllerNode, args)

Why not ``rclpy.spin(node)`` with rclpy's own signal handler: that handler shuts the context
down at once, in the middle of whatever callback is running. A publisher then raises
``RCLError: publisher's context is invalid``, or the executor raises a ``RuntimeError`` while
taking a message, and the process exits with a traceback and status 1 instead of 0 (both
were seen in CI when SIGINT hit a node in the middle of a lock-step run). Here the signal only
sets a flag; the executor finishes the callback it is in, and the node is destroyed and the
context shut down after spinning has stopped. After start-up the objects alive are frozen out
of the garbage collector (``gc.freeze``): a full collection would stall a sample by 10 ms.

Exit status: 0 after SIGINT, SIGTERM or an external shutdown; 2 if a parameter is invalid (the
message names it, on stderr).
"""

from __future__ import annotations

import gc
import signal
import sys
from types import FrameType
from typing import Callable, List, Optional, TypeVar

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

# Longest time [s] between a signal and the end of spinning: the executor's wait is bounded so
# that the flag set by the signal handler is seen (a Python handler runs only when the wait
# returns to the interpreter).
STOP_POLL_PERIOD = 0.1

EXIT_OK = 0
EXIT_INVALID_PARAMETER = 2


NodeT = TypeVar('NodeT', bound=Node)


def run_node(name: str, make_node: Callable[[], NodeT], args: Optional[List[str]] = None,
             outcome: Optional[Callable[[NodeT], Optional[int]]] = None,
             on_signal: Optional[Callable[[NodeT], None]] = None) -> int:
    """Create the node with ``make_node()`` and spin it on a single-threaded executor.

    Parameters
    ----------
    name
        Executable name, used to prefix the message of an invalid parameter.
    make_node
        Builds the node; may raise ``ValueError`` or ``ParameterException`` for an invalid
        parameter.
    args
        Command-line arguments for ``rclpy.init`` (``sys.argv`` if None).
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
    stop_signals: List[int] = []

    def request_stop(signum: int, frame: Optional[FrameType]) -> None:
        stop_signals.append(signum)

    previous = {sig: signal.signal(sig, request_stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        try:
            return _spin(name, make_node, stop_signals, outcome, on_signal)
        finally:
            rclpy.try_shutdown()
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _spin(name: str, make_node: Callable[[], NodeT], stop_signals: List[int],
          outcome: Optional[Callable[[NodeT], Optional[int]]],
          on_signal: Optional[Callable[[NodeT], None]]) -> int:
    try:
        node = make_node()
    except (ValueError, ParameterException) as error:
        print(f'{name}: invalid parameter: {error}', file=sys.stderr)
        return EXIT_INVALID_PARAMETER
    # A full collection of a node process (rclpy, numpy, the message types: about 40 000
    # objects) takes 7-10 ms here, and longer inside a running loop; the loop's own garbage is
    # young and cheap to collect. Freezing what is alive after start-up moves it into the
    # permanent generation, so that a collection no longer stalls a sample.
    gc.collect()
    gc.freeze()
    executor = SingleThreadedExecutor()
    status: Optional[int] = None
    try:
        executor.add_node(node)
        while not stop_signals and rclpy.ok() and status is None:
            executor.spin_once(timeout_sec=STOP_POLL_PERIOD)
            if outcome is not None:
                status = outcome(node)
        if stop_signals and on_signal is not None:
            on_signal(node)
    except ExternalShutdownException:
        pass
    finally:
        executor.shutdown()
        node.destroy_node()
    return EXIT_OK if status is None else status

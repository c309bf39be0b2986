"""The estimator and the controller in one process: ``ros2 run adaptive_pd adaptive_loop``.

The deployment a real motor needs: the driver in its own process (``motor_sim`` here, the
hardware driver elsewhere) and this process with the two nodes of the loop, ``estimator``
(``algebraic_estimator.node.EstimatorNode``) and ``controller``
(``adaptive_pd.node.ControllerNode``), unchanged, on one single-threaded executor. The node
classes, their topics and parameters are those of the ``estimator`` and ``controller``
executables; the sample and the estimate pass from one to the other by direct calls
(``connect``): the estimator's ``encoder`` subscription hands each sample to
``ControllerNode.take_sample``, and each estimate goes to
``ControllerNode.take_estimate_sample`` right after the estimator's core returned it
(``update``: the sample's state estimates with the parameters identified up to the sample
before), before anything else: the command of the sample goes out then, and the estimator's
bookkeeping, its ``estimator/estimate`` message (which tools and recorders still see) and the
core's identification from the sample (``finish``: the window's solve, the output-error
stage, 0.1-0.5 ms) follow it, before the next sample is taken.

Why a direct call: handing a 13-channel estimate message from one node to the other through
DDS in one process (publish, the executor's wake-up, take, conversion) cost 124 us of CPU per
sample with the EventsExecutor and 455 us with the SingleThreadedExecutor here. Why before
the estimate's message: building it, publishing it and reading it back cost about 70 us per
sample between the core and the command (docs/deployment.md has the whole path).

Parameters: both nodes take the process's ``--ros-args``; give each its own with sections
named after the node in a parameter file (``/**/estimator:``, ``/**/controller:``) and the
shared ones under ``/**:`` (``sample_time``). Process options (``--executor``,
``--sched-fifo``, ``--nice``) come before ``--ros-args`` (``dc_motor_common.ros_main``). The
garbage collector runs right after a command went out (the safe point of this process).
Exit status as the other executables: 0 after SIGINT or SIGTERM, 2 on an invalid parameter.
"""

from __future__ import annotations

import math
import sys
from typing import Any, List, Optional, Sequence, Tuple

from algebraic_estimator.estimate_channels import ESTIMATE_CHANNELS
from algebraic_estimator.node import EstimatorNode
from dc_motor_common.ros_common import stamp_to_ns
from dc_motor_common.ros_main import run_nodes
from rclpy.node import Node
from sensor_msgs.msg import JointState

from .estimate_message import EstimateSample
from .node import ControllerNode
from .warm_up import warm_up_loop

__all__ = ['CATCH_UP_SPAN_NS', 'build_loop', 'connect', 'estimate_sample', 'main']

#: Sample time [ns] a loop that fell behind catches up at most: of a queue, the samples stamped
#: more than this before its newest are skipped (a gap for the estimator, which restarts its
#: windows). A loop whose cost per sample is near the period keeps pace but never catches up
#: a lag: after a stall of 0.25 s (a loaded machine at start-up) every command came 0.25 s
#: late for the rest of the run. 20 ms absorbs the jitter of a shared machine (a few samples
#: queued) and is caught up within a few periods.
CATCH_UP_SPAN_NS = 20_000_000

# Where each field of EstimateSample is among the estimator's channels.
(_A, _B, _MU, _VELOCITY, _ACCELERATION, _READY, _NOISE_STD, _VELOCITY_STD, _C, _POSITION,
 _POSITION_STD, _A_STD) = (ESTIMATE_CHANNELS.index(name) for name in (
     'A', 'B', 'mu', 'velocity', 'acceleration', 'ready', 'noise_std', 'velocity_std', 'c',
     'position', 'position_std', 'A_std'))


def estimate_sample(values: Sequence[float]) -> EstimateSample:
    """Read the estimator's values of ``ESTIMATE_CHANNELS`` as the controller reads them.

    The same ``EstimateSample`` as ``estimate_from_message`` of the ``~/estimate`` message
    that carries these values, without the message.
    """
    ready = values[_READY]
    return EstimateSample(
        A=values[_A], B=values[_B], mu=values[_MU], velocity=values[_VELOCITY],
        acceleration=values[_ACCELERATION], ready=math.isfinite(ready) and ready >= 0.5,
        noise_std=values[_NOISE_STD], velocity_std=values[_VELOCITY_STD], c=values[_C],
        position=values[_POSITION], position_std=values[_POSITION_STD], A_std=values[_A_STD])


def connect(estimator: EstimatorNode, controller: ControllerNode) -> None:
    """Hand the estimator's samples and estimates to the controller by direct calls.

    The estimator's ``encoder`` subscription gives each sample to the controller first (it
    then waits for the estimate), then to the estimator, whose estimate goes on to the
    controller right after the core computed it (``estimate_sample``). The controller's own
    subscriptions of ``encoder`` and ``estimator/estimate`` are destroyed: both nodes take the
    same samples, one take per sample instead of two, and no estimate twice. Call before the
    nodes are added to an executor.

    A process that fell behind finds several samples queued. It takes them all at once:
    the estimator updates on every one (its windows need every sample), the controller runs
    its law on every one and answers only the newest (``ControllerNode.take_sample``); the
    others count as ``superseded`` on its /diagnostics. Samples stamped more than
    ``CATCH_UP_SPAN_NS`` before the newest are skipped (``ControllerNode.skip_samples``).

    Raises
    ------
    ValueError
        If the estimator has no subscription of the controller's ``encoder`` topic (other
        remappings of the two nodes).
    """
    encoder = controller.resolve_topic_name('encoder')
    estimate = controller.resolve_topic_name('estimator/estimate')
    sources = [sub for sub in estimator.subscriptions if sub.topic_name == encoder]
    if not sources:
        raise ValueError(f'the estimator does not subscribe to {encoder}, the encoder of the '
                         'controller')
    for subscription in list(controller.subscriptions):
        if subscription.topic_name in (encoder, estimate):
            controller.destroy_subscription(subscription)
    source = sources[0]
    estimator_callback = source.callback
    limit = max(int(source.qos_profile.depth), 1)

    def both(msg: JointState) -> None:
        # Take what else has arrived: the estimator needs every sample, and the controller
        # answers only the newest (an older one's command would reach the driver after the
        # newer sample, stale). Lock-step never queues more than one.
        batch = [msg]
        while len(batch) < limit:
            with source.handle:
                taken = source.handle.take_message(source.msg_type, source.raw)
            if taken is None:
                break
            batch.append(taken[0])
        if len(batch) > 1:
            newest_ns = stamp_to_ns(batch[-1].header.stamp)
            kept = [sample for sample in batch
                    if newest_ns - stamp_to_ns(sample.header.stamp) <= CATCH_UP_SPAN_NS]
            if len(kept) < len(batch):
                controller.skip_samples(len(batch) - len(kept), newest_ns)
                batch = kept
        newest = len(batch) - 1
        for index, sample in enumerate(batch):
            controller.take_sample(sample, answer=index == newest)
            estimator_callback(sample)

    def estimate(stamp_ns: int, values: Tuple[float, ...]) -> None:
        controller.take_estimate_sample(stamp_ns, estimate_sample(values))

    source.callback = both
    estimator.add_estimate_listener(estimate)


def build_loop(estimator_kwargs: Optional[dict[str, Any]] = None,
               controller_kwargs: Optional[dict[str, Any]] = None
               ) -> Tuple[EstimatorNode, ControllerNode]:
    """Create the estimator and the controller and connect them (``connect``).

    Parameters
    ----------
    estimator_kwargs, controller_kwargs : dict, optional
        Forwarded to the node classes (``context``, ``namespace``, ``cli_args``,
        ``parameter_overrides``, ...).

    Raises
    ------
    ValueError, rclpy.exceptions.ParameterException
        If a parameter is invalid; the node already built is destroyed.
    """
    estimator = EstimatorNode(**(estimator_kwargs or {}))
    try:
        controller = ControllerNode(**(controller_kwargs or {}))
    except Exception:
        estimator.destroy_node()
        raise
    connect(estimator, controller)
    return estimator, controller


class _AnswerWatch:
    """The safe point of the loop: right after the controller published a command."""

    def __init__(self) -> None:
        self._commands = 0

    def __call__(self, nodes: Sequence[Node]) -> bool:
        controller = nodes[1]
        assert isinstance(controller, ControllerNode)
        commands = controller.commands
        answered = commands != self._commands
        self._commands = commands
        return answered


def main(args: Optional[List[str]] = None) -> int:
    """Run the estimator and the controller in this process until SIGINT or SIGTERM.

    Returns
    -------
    int
        0 after SIGINT, SIGTERM or an external shutdown, 2 if a parameter is invalid.
    """
    return run_nodes('adaptive_loop', lambda: warm_up_loop(*build_loop()), args,
                     safe_point=_AnswerWatch())


if __name__ == '__main__':
    sys.exit(main())

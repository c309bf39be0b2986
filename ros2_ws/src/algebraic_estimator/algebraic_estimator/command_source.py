"""The controller's command as the estimator's voltage, for a driver that reports none.

The ``voltage_source`` 'command' of the estimator node.

:class:`CommandSource` is the part of :class:`algebraic_estimator.node.EstimatorNode` that
gives each encoder sample the controller's command that answered the sample before it: a
JointState command is paired by the stamp it answers (a sample waits for its command up to
the pairing horizon), a Float64MultiArray, which has no stamp, is the latest command.
"""

from typing import Any, Callable, Dict, Optional, Tuple

from dc_motor_common.joint_io import JOINT_STATE, read_command
from dc_motor_common.node_parts import WarnOnce
from dc_motor_common.ros_common import stamp_text

from .estimator import Estimate
from .settings import NodeSettings

__all__ = ['CommandSource']

# Bound [entries] of the stamped commands kept for the samples that follow them (command
# source): more than the depth of SAMPLE_QOS cannot be in flight.
_MAX_COMMANDS = 100


class CommandSource:
    """The command source of :class:`~algebraic_estimator.node.EstimatorNode` (a mixin).

    The node provides the attributes annotated here; :meth:`_init_command_source` sets up
    the state of this part.
    """

    _node_settings: NodeSettings
    _node_counters: Dict[str, int]
    _log_once: WarnOnce
    _restart_ns: int
    _period_ns: int
    process_sample: Callable[[int, float, float], Optional[Estimate]]
    _discard: Callable[[Any], None]

    def _init_command_source(self) -> None:
        """Start with no command: the first sample has 0 V."""
        # Stamp of the previous encoder sample [ns] (its command is the voltage of the next
        # sample); stamped commands [V] by the stamp they answer; samples waiting for theirs:
        # stamp -> (previous stamp, position); the latest command [V] of an unstamped type,
        # and whether one came since the previous sample.
        self._previous_ns: Optional[int] = None
        self._commands: Dict[int, float] = {}
        self._waiting: Dict[int, Tuple[int, float]] = {}
        self._latest_command = 0.0
        self._command_since_sample = False

    def _on_command(self, msg: Any) -> None:
        """Keep a command of the controller: the voltage of the sample after the one it answers.

        A JointState command is kept under its stamp; a Float64MultiArray, which has none, is
        the latest command.
        """
        voltage, stamp = read_command(msg, self._node_settings.joint_name)
        if voltage is None:
            self._node_counters['rejected_malformed'] += 1
            self._log_once('malformed_command', 'voltage_command has no voltage for joint '
                           f'{self._node_settings.joint_name!r}: ignored')
            return
        if stamp is None:
            self._latest_command = voltage
            self._command_since_sample = True
            return
        self._commands[stamp] = voltage
        while len(self._commands) > _MAX_COMMANDS:
            del self._commands[min(self._commands)]
        for waiting in sorted(key for key, (previous, _) in self._waiting.items()
                              if previous == stamp):
            _, position = self._waiting.pop(waiting)
            self.process_sample(waiting, position, voltage)

    def _on_command_sample(self, stamp: int, position: float) -> None:
        """Give a sample the command that answered the previous one, now or once it comes.

        The first sample (and the first after a restarted time base) has 0 V, or with
        Float64MultiArray the latest command if one came before it. A repeated or
        out-of-order stamp goes to the core (which rejects it) with the latest voltage, and
        leaves the previous stamp alone.
        """
        previous = self._previous_ns
        if previous is not None and previous - self._restart_ns < stamp <= previous:
            self.process_sample(stamp, position, self._latest_command)
            return
        if previous is not None and stamp <= previous:
            # A restarted time base: its first sample has 0 V, as at start.
            self._commands.clear()
            self._discard(list(self._waiting))
            self._waiting.clear()
            self._latest_command = 0.0
            previous = None
        self._previous_ns = stamp
        voltage: Optional[float] = self._latest_command
        if self._node_settings.command_type == JOINT_STATE:
            if previous is not None:
                voltage = self._commands.pop(previous, None)
            for old in [key for key in self._commands if key < stamp]:
                del self._commands[old]
        elif previous is not None:
            if not self._command_since_sample:
                # The command answering the previous sample had not come: the latest one
                # stands for it, as a forward controller holds its latest command.
                self._node_counters['commands_missing'] += 1
                self._log_once('commands_missing', (
                    f'no voltage_command since the sample before {stamp_text(stamp)} s: '
                    'its voltage is the command before'))
        self._command_since_sample = False
        if voltage is None:
            self._waiting[stamp] = (previous, position)
            horizon = self._node_settings.pairing_horizon * self._period_ns
            stale = [key for key in self._waiting if key < stamp - horizon]
            for key in stale:
                del self._waiting[key]
            self._discard(stale)
            return
        self._latest_command = voltage
        self.process_sample(stamp, position, voltage)

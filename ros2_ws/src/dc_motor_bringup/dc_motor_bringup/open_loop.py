"""Open-loop demo: the motor_sim executable in lock-step, answered by a scripted voltage.

Interim stand-in for the closed loop, run by ``scripts/demo``. It starts ``motor_sim`` as its
own process, resolved through the ament index as ``ros2 run`` does, answers every encoder
sample from an in-process commander node with V(t_k), and prints what happened: the samples,
the final true state, the pure core stepped with the same voltages, and for a constant
voltage the closed-form response.
"""

from __future__ import annotations

import argparse
from dataclasses import dataclass
import math
import os
import signal
import subprocess
import sys
import time
from typing import Any, Callable, List, Optional, Sequence, Tuple
import uuid

from ament_index_python.packages import get_package_prefix
from dc_motor_sim import DCMotor, MotorParameters
from dc_motor_sim.node import LATCHED_QOS, SAMPLE_QOS
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.task import Future
from sensor_msgs.msg import JointState

__all__ = ['OpenLoopResult', 'constant_voltage_response', 'executable', 'main',
           'paper_voltage', 'run_open_loop', 'stop_process_group']

_NS_PER_S = 1_000_000_000
# Wall time [s] the child gets to exit after SIGINT before it is killed.
_STOP_TIMEOUT = 10.0
# Wall period [s] of the check that the child is still alive.
_CHILD_CHECK_PERIOD = 0.1


def paper_voltage(t_s: float) -> float:
    """Open-loop input of docs/background.md, 5 + 2 sin(20 t) [V] at t [s]."""
    return 5.0 + 2.0 * math.sin(20.0 * t_s)


def constant_voltage_response(params: MotorParameters, voltage_v: float, t_s: float,
                              position_rad: float = 0.0) -> Tuple[float, float]:
    """Position [rad] and velocity [rad/s] at t [s] under a constant voltage, from rest.

    Parameters
    ----------
    params : MotorParameters
        Motor and amplifier.
    voltage_v : float
        Commanded voltage [V], finite; the amplifier clamps it.
    t_s : float
        Time since the start [s], >= 0.
    position_rad : float
        Position at t = 0 [rad].

    Returns
    -------
    tuple of float
        (theta(t) [rad], theta'(t) [rad/s]).

    Notes
    -----
    Eq. (4) of the paper, theta'' + B theta' + mu sign(theta') = A V, started at rest. The
    motor sticks while |A V| <= mu (the stiction rule of ``dc_motor_sim.motor``); otherwise it
    moves in the direction s of A V under the constant a = A V - mu s, which keeps it moving:
    theta'(t) = a (1 - exp(-B t)) / B and theta(t) = theta(0) + a (t - (1 - exp(-B t)) / B) / B,
    with the limits a t and a t^2 / 2 for B = 0.
    """
    applied = max(-params.voltage_limit, min(params.voltage_limit, voltage_v))
    drive = params.A * applied
    if abs(drive) <= params.mu:
        return position_rad, 0.0
    accel = drive - math.copysign(params.mu, drive)
    if params.B == 0.0:
        return position_rad + 0.5 * accel * t_s * t_s, accel * t_s
    phi1 = -math.expm1(-params.B * t_s) / params.B
    return position_rad + accel * (t_s - phi1) / params.B, accel * phi1


def executable(package: str, name: str) -> str:
    """Path of an executable as ``ros2 run`` finds it: <prefix>/lib/<package>/<name>.

    Raises
    ------
    ament_index_python.packages.PackageNotFoundError
        If the package is not in the ament index (workspace not built or not sourced).
    FileNotFoundError
        If the package has no such executable.
    """
    path = os.path.join(get_package_prefix(package), 'lib', package, name)
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f'{package} has no executable {name} ({path})')
    return path


def stop_process_group(process: 'subprocess.Popen[Any]', timeout_s: float = _STOP_TIMEOUT
                       ) -> int:
    """SIGINT the process group of a child started with start_new_session=True; wait.

    Returns
    -------
    int
        The exit code; the group is killed with SIGKILL if it does not exit in time.
    """
    if process.poll() is None:
        try:
            os.killpg(process.pid, signal.SIGINT)
            return process.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    return process.wait()


class _Commander(Node):
    """Answers each new encoder sample k with voltage(t_k) and keeps the final true state."""

    def __init__(self, voltage: Callable[[float], float], final_sample: int, period_ns: int,
                 **kwargs: Any) -> None:
        super().__init__('open_loop_commander', **kwargs)
        self._voltage = voltage
        self._final_sample = final_sample
        self._period_ns = period_ns
        self.voltages: List[float] = []  # V sent for samples 0, 1, ...
        self.resent_samples = 0
        self.final_state: Optional[Tuple[float, float]] = None
        self.params: Optional[MotorParameters] = None
        self.done = Future()
        self._publisher = self.create_publisher(JointState, 'voltage_command', SAMPLE_QOS)
        self.create_subscription(
            JointState, 'ground_truth/parameters', self._on_parameters, LATCHED_QOS)
        self.create_subscription(JointState, 'ground_truth', self._on_truth, SAMPLE_QOS)
        # Last, so that the sim (which waits for it) starts after the others are in place.
        self.create_subscription(JointState, 'encoder', self._on_encoder, SAMPLE_QOS)

    def _on_encoder(self, msg: JointState) -> None:
        stamp_ns = msg.header.stamp.sec * _NS_PER_S + msg.header.stamp.nanosec
        k = stamp_ns // self._period_ns
        if k < len(self.voltages):
            self.resent_samples += 1
            return
        voltage = self._voltage(stamp_ns / _NS_PER_S)
        self.voltages.append(voltage)
        command = JointState(name=list(msg.name), effort=[voltage])
        command.header.stamp = msg.header.stamp
        self._publisher.publish(command)

    def _on_truth(self, msg: JointState) -> None:
        stamp_ns = msg.header.stamp.sec * _NS_PER_S + msg.header.stamp.nanosec
        if stamp_ns == self._final_sample * self._period_ns and not self.done.done():
            self.final_state = (msg.position[0], msg.velocity[0])
            self.done.set_result(True)

    def _on_parameters(self, msg: JointState) -> None:
        values = dict(zip(msg.name, msg.position))
        self.params = MotorParameters(**values)


@dataclass(frozen=True)
class OpenLoopResult:
    """What an open-loop run did.

    Attributes
    ----------
    samples : int
        Samples published by the sim, N + 1.
    voltages : tuple of float
        Commands sent for samples 0..N-1 [V], the ones the sim applied.
    resent_samples : int
        Encoder samples received again (the sim's lock-step resend).
    position_rad, velocity_rad_s : float
        True state at t_N [rad], [rad/s].
    params : MotorParameters
        Parameters the sim reported on ground_truth/parameters.
    wall_time_s : float
        Wall time of the run [s].
    """

    samples: int
    voltages: Tuple[float, ...]
    resent_samples: int
    position_rad: float
    velocity_rad_s: float
    params: MotorParameters
    wall_time_s: float


def run_open_loop(context: Context, duration_s: float,
                  voltage: Callable[[float], float] = paper_voltage,
                  sample_time_s: float = 0.001, timeout_s: float = 60.0) -> OpenLoopResult:
    """Run the motor_sim executable in lock-step for ``duration_s`` against ``voltage``.

    Parameters
    ----------
    context : rclpy.context.Context
        Initialized context for the commander node.
    duration_s : float
        Simulated duration [s], > 0.
    voltage : callable
        V(t) [V] answered to the sample at t [s].
    sample_time_s : float
        Sample period of the sim [s].
    timeout_s : float
        Wall-time bound of the whole run [s].

    Returns
    -------
    OpenLoopResult

    Raises
    ------
    RuntimeError
        If the sim exits early or the run does not finish within ``timeout_s``.
    """
    period_ns = round(sample_time_s * 1e9)
    final_sample = math.ceil(duration_s / sample_time_s - 1e-9)
    namespace = f'/open_loop_{uuid.uuid4().hex[:8]}'
    command = [executable('dc_motor_sim', 'motor_sim'), '--ros-args',
               '-r', f'__ns:={namespace}',
               '-p', 'mode:=lockstep', '-p', f'duration:={float(duration_s)!r}',
               '-p', f'sample_time:={float(sample_time_s)!r}']
    started = time.monotonic()
    process = subprocess.Popen(command, start_new_session=True)
    executor = SingleThreadedExecutor(context=context)
    commander = _Commander(voltage, final_sample, period_ns, context=context,
                           namespace=namespace)
    try:
        executor.add_node(commander)

        def check_child() -> None:
            if process.poll() is not None and not commander.done.done():
                commander.done.set_result(False)

        commander.create_timer(_CHILD_CHECK_PERIOD, check_child,
                               clock=Clock(clock_type=ClockType.STEADY_TIME))
        executor.spin_until_future_complete(commander.done, timeout_sec=timeout_s)
        if not commander.done.done():
            raise RuntimeError(f'the run did not finish within {timeout_s:g} s')
        if not commander.done.result():
            raise RuntimeError(f'motor_sim exited early with code {process.returncode}')
        # The latched parameters arrive right after discovery, long before the last sample.
        deadline = time.monotonic() + timeout_s
        while commander.params is None and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.1)
        if commander.params is None or commander.final_state is None:
            raise RuntimeError('no parameters on ground_truth/parameters')
        return OpenLoopResult(
            samples=final_sample + 1, voltages=tuple(commander.voltages[:final_sample]),
            resent_samples=commander.resent_samples, position_rad=commander.final_state[0],
            velocity_rad_s=commander.final_state[1], params=commander.params,
            wall_time_s=time.monotonic() - started)
    finally:
        stop_process_group(process)
        executor.remove_node(commander)
        commander.destroy_node()
        executor.shutdown(timeout_sec=1.0)


def _report(result: OpenLoopResult, duration_s: float, sample_time_s: float,
            constant_v: Optional[float]) -> List[str]:
    """Lines that describe a run, with the pure core and the closed form for comparison."""
    params = result.params
    core = DCMotor(params)
    for voltage in result.voltages:
        core.step(voltage, sample_time_s)
    t_final = (result.samples - 1) * sample_time_s
    drive = f'{constant_v:g} V' if constant_v is not None else '5 + 2 sin(20 t) V'
    lines = [
        f'motor_sim lock-step at {1.0 / sample_time_s:g} Hz, open loop, V = {drive}, '
        f'{duration_s:g} s; A={params.A:g} B={params.B:g} mu={params.mu:g} '
        f'limit={params.voltage_limit:g} V',
        f'{result.samples} samples (k = 0..{result.samples - 1}), {len(result.voltages)} '
        f'commands, {result.resent_samples} resent samples, {result.wall_time_s:.2f} s wall '
        f'({result.samples / result.wall_time_s:.0f} samples/s)',
        f'true state at t = {t_final:.3f} s: position {result.position_rad:.9f} rad, '
        f'velocity {result.velocity_rad_s:.9f} rad/s',
        'pure DCMotor with the same voltages: '
        + ('identical' if (core.position, core.velocity)
           == (result.position_rad, result.velocity_rad_s)
           else f'position {core.position:.9f} rad, velocity {core.velocity:.9f} rad/s'),
    ]
    if constant_v is not None:
        position, velocity = constant_voltage_response(params, constant_v, t_final)
        lines.append(
            f'analytic (constant voltage from rest): position {position:.9f} rad, velocity '
            f'{velocity:.9f} rad/s; differences {result.position_rad - position:.2e} rad, '
            f'{result.velocity_rad_s - velocity:.2e} rad/s')
    return lines


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Command line of the demo; returns the exit code (130 after Ctrl-C)."""
    parser = argparse.ArgumentParser(
        prog='demo', description='Interim demo: motor_sim in lock-step, open loop.')
    parser.add_argument('--voltage', type=float, default=None,
                        help='constant voltage [V] instead of 5 + 2 sin(20 t)')
    parser.add_argument('--duration', type=float, default=1.0, help='simulated time [s]')
    parser.add_argument('--sample-time', type=float, default=0.001, help='sample period [s]')
    parser.add_argument('--timeout', type=float, default=60.0, help='wall-time bound [s]')
    options = parser.parse_args(argv)
    if not (options.duration > 0.0 and math.isfinite(options.duration)):
        parser.error('--duration must be > 0')
    if options.voltage is not None and not math.isfinite(options.voltage):
        parser.error('--voltage must be finite')
    constant = options.voltage
    voltage = paper_voltage if constant is None else (lambda t_s: constant)

    context = Context()
    rclpy.init(context=context)
    try:
        result = run_open_loop(context, options.duration, voltage, options.sample_time,
                               options.timeout)
    except (KeyboardInterrupt, ExternalShutdownException):
        print('demo: interrupted', file=sys.stderr)
        return 130
    except RuntimeError as error:
        print(f'demo: {error}', file=sys.stderr)
        return 1
    finally:
        rclpy.try_shutdown(context=context)
    for line in _report(result, options.duration, options.sample_time, constant):
        print(f'demo: {line}')
    return 0


if __name__ == '__main__':
    sys.exit(main())

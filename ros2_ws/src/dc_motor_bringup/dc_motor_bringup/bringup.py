"""Bring-up of the closed loop: motor_sim, estimator and controller, recorded into a bag.

``python -m dc_motor_bringup.bringup`` (console script ``bringup``) starts the three nodes as the
executables ``ros2 run`` would start (``<prefix>/lib/<pkg>/<exe>`` through the ament index),
each in its own process group with its package's config YAML and the scenario YAML as
``--params-file`` overlays, records every topic with ``dc_motor_bringup.recorder.Recorder`` (in
this process), prints progress on stderr and stops the nodes cleanly once the simulator has
reached ``--duration`` and the recorder has every message of the last sample. With
``--single-process`` the three nodes and the recorder run in this process on one
``SingleThreadedExecutor`` instead.

Lock-step (the default) is deterministic: the simulator waits for its three encoder
subscribers (estimator, controller, recorder; ``lockstep.wait_for_subscribers``) and the
recorder subscribes to the encoder only once its other subscriptions are matched and the
other nodes' endpoints are in the graph, so nothing is lost before sample 0. The
controller's wall-clock ``estimate_timeout`` is raised to ``LOCKSTEP_ESTIMATE_TIMEOUT``: in
lock-step the simulator waits for every answer anyway, and a timeout that depended on the
machine's load would make the run depend on it too. ``--realtime`` runs the simulator on the
wall clock with the configured timeouts; early samples may then be lost. The nodes start
before the simulator (see ``run``), and without a Fast DDS profile of the user's the run
uses ``config/fastdds_discovery.xml``, which makes discovery reliable within 0.1 s, where the
default profile now and then takes 3 s (the file says why).

Output in ``--out DIR``: ``bag/`` (rosbag2, MCAP or sqlite3), ``logs/<node>.log`` (the nodes'
stdout and stderr) and ``run.json`` (what ran, the message counts, the wall time, how it
ended; ``recorder_lost``: the simulator's samples the bag lacks, by topic). Exit codes: 0
done, 1 failed (a node died, timeout, incomplete), 2 invalid arguments or parameters,
128 + n after signal n (SIGINT 130, SIGTERM 143), the bag closed.

The plan of the run (nodes, parameter files, overrides) is :mod:`dc_motor_bringup.graph_plan`,
the node processes :mod:`dc_motor_bringup.processes`, the checks of the graph and of the
run's end :mod:`dc_motor_bringup.run_monitor`; this module starts and runs them.
"""

from __future__ import annotations

import argparse
from dataclasses import asdict, replace
import functools
import gc
import json
import math
import os
from pathlib import Path
import re
import shlex
import shutil
import signal
import subprocess
import sys
import time
from typing import Callable, Dict, IO, List, Optional, Sequence, Tuple, TYPE_CHECKING

from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
from dc_motor_bringup.open_loop import executable
from dc_motor_common.ros_main import EXECUTORS, ProcessOptions
import rclpy
from rclpy.context import Context
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from .graph_plan import (
    DEFAULT_DURATION, DEFAULT_SCENARIO, GraphPlan, LAYOUTS, LOOP_EXECUTABLE, loop_ros_args,
    NodePlan, plan_graph, resolve_scenario, run_info, SINGLE_PROCESS, THREE_PROCESS,
    TWO_PROCESS)
from .processes import log_tail, parent_death_signal, stop_processes, StopRequest
from .run_monitor import graph_ready, peers_ready, RunMonitor, RunResult
if TYPE_CHECKING:
    # Imported where a run records: the launch file uses the plan without rosbags.
    from dc_motor_bringup.recorder import Recorder

__all__ = ['STORAGES', 'build_in_process_nodes', 'main', 'make_recorder', 'run',
           'scheduling_of', 'use_discovery_profile']

#: Storage plugins of the recorder (dc_motor_bringup.bag_topics.STORAGES).
STORAGES = ('mcap', 'sqlite3')
# The processes --prefix can name: a node's process, or the estimator and controller's.
PREFIXABLE = ('motor_sim', 'estimator', 'controller', LOOP_EXECUTABLE)
# Wall time [s] one turn of the run's loop waits for work.
_SPIN_TIMEOUT = 0.1


def build_in_process_nodes(plan: GraphPlan, context: Context) -> List[Node]:
    """Create the three nodes of ``plan`` in this process (``--single-process``, tests).

    Raises
    ------
    ValueError, rclpy.exceptions.ParameterException
        If a parameter is invalid.
    """
    from adaptive_pd.node import ControllerNode
    from algebraic_estimator.node import EstimatorNode
    from dc_motor_sim.node import MotorSimNode

    classes = {'motor_sim': MotorSimNode, 'estimator': EstimatorNode,
               'controller': ControllerNode}
    nodes: List[Node] = []
    try:
        # The simulator last, as the processes of a multi-process run.
        for node_plan in sorted(plan.nodes, key=lambda node: node.node_name == 'motor_sim'):
            nodes.append(classes[node_plan.node_name](
                context=context, cli_args=node_plan.ros_args(plan.namespace)))
    except Exception:
        for node in nodes:
            node.destroy_node()
        raise
    return nodes


def make_recorder(plan: GraphPlan, bag: Path, storage: str, context: Context,
                  single_process: bool = False) -> 'Recorder':
    """Create the recorder of a run, gated as the module docstring says (lock-step)."""
    info = json.dumps(run_info(plan, storage, single_process), default=str)
    gate_topics: Tuple[str, ...] = ()
    last_topics: Tuple[str, ...] = ()
    from dc_motor_bringup.recorder import Recorder

    gate: Optional[Callable[[Recorder], bool]] = None
    if not plan.realtime:
        gate_topics = ('applied_voltage', 'ground_truth', 'estimator/estimate',
                       'voltage_command', 'controller/state', 'ground_truth/parameters',
                       'estimator/ready', 'controller/events')
        if plan.publish_clock:
            gate_topics += ('/clock',)
        last_topics = ('encoder',)

        gate = functools.partial(graph_ready, namespace=plan.namespace, layout=plan.layout)

    return Recorder(bag, storage, gate_topics=gate_topics, last_topics=last_topics, gate=gate,
                    custom_data={'dc_motor_sim.run': info}, context=context,
                    namespace=plan.namespace)


def run(plan: GraphPlan, out: Path, storage: str = 'mcap', single_process: bool = False,
        timeout_s: float = 300.0, progress: Optional[IO[str]] = sys.stderr,
        stop: Optional[StopRequest] = None,
        process_options: Optional[ProcessOptions] = None,
        prefixes: Optional[Dict[str, Sequence[str]]] = None) -> RunResult:
    """Run the graph of ``plan`` once and record it into ``out/bag``.

    Parameters
    ----------
    plan : GraphPlan
        From ``plan_graph``.
    out : Path
        Output directory (created); ``out/bag`` must not exist.
    storage : str
        ``'mcap'`` or ``'sqlite3'``.
    single_process : bool
        Run the nodes in this process on the recorder's executor.
    timeout_s : float
        Wall-time bound of the run [s].
    progress : file, optional
        Where progress lines go (None: silent).
    stop : StopRequest, optional
        Checked at every turn of the loop (signal handlers set it).
    process_options : ProcessOptions, optional
        Executor and scheduling of the node processes (``dc_motor_common.ros_main``); the
        priority only in real time. The default: the executables' defaults.
    prefixes : dict, optional
        A command prefix per process, by node name (``motor_sim``, ``estimator``,
        ``controller``) or ``adaptive_loop``, as a launch file's ``prefix``: e.g.
        ``['ip', 'netns', 'exec', 'driver']`` runs the simulator in another network namespace,
        ``['taskset', '-c', '1']`` pins it to a core. The prefix must exec the command (keep
        its pid), so that stopping the process stops the node.

    Returns
    -------
    RunResult
        Also written to ``out/run.json``.
    """
    stop = stop if stop is not None else StopRequest()
    single_process = single_process or plan.layout == SINGLE_PROCESS
    options = process_options if process_options is not None else ProcessOptions()
    if not plan.realtime:
        options = replace(options, sched_fifo=0, nice=0)
    out.mkdir(parents=True, exist_ok=True)
    logs = out / 'logs'
    logs.mkdir(exist_ok=True)
    started = time.monotonic()
    context = Context()
    rclpy.init(context=context, signal_handler_options=SignalHandlerOptions.NO)
    executor = SingleThreadedExecutor(context=context)
    children: Dict[str, 'subprocess.Popen[bytes]'] = {}
    nodes: List[Node] = []
    recorder: Optional['Recorder'] = None
    monitor: Optional[RunMonitor] = None
    status, reason, code = 'failed', 'not started', 1
    try:
        recorder = make_recorder(plan, out / 'bag', storage, context, single_process)
        executor.add_node(recorder)
        preexec = parent_death_signal()

        def launch(name: str, command: List[str]) -> None:
            command = [*(prefixes or {}).get(name, ()), *command]
            with open(logs / f'{name}.log', 'wb') as log:
                children[name] = subprocess.Popen(
                    command, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                    start_new_session=True, preexec_fn=preexec)

        def start(node_plan: NodePlan) -> None:
            launch(node_plan.node_name, [executable(node_plan.package, node_plan.executable),
                                         *options.arguments(),
                                         *node_plan.ros_args(plan.namespace)])

        # The simulator comes last: the estimator and the controller must have matched each
        # other before sample 0 (nothing outside their processes can see that match, and the
        # estimator does not answer a resent sample again), and in real time it starts
        # stepping at once.
        simulator = plan.node('motor_sim')
        if single_process:
            nodes = build_in_process_nodes(plan, context)
            for node in nodes:
                executor.add_node(node)
        elif plan.layout == TWO_PROCESS:
            launch(LOOP_EXECUTABLE, [
                executable('adaptive_pd', LOOP_EXECUTABLE), *options.arguments(),
                *loop_ros_args(plan, logs / f'{LOOP_EXECUTABLE}.params.yaml')])
        else:
            for node_plan in plan.nodes:
                if node_plan is not simulator:
                    start(node_plan)
        monitor = RunMonitor(recorder, plan, progress, children)
        # What is alive now (rclpy, the nodes, the recorder) leaves the garbage collector: a
        # full collection of it stalls the loop by milliseconds (see
        # dc_motor_common.ros_main.run_node). Undone in the finally clause.
        gc.collect()
        gc.freeze()
        deadline = started + timeout_s
        while monitor.result is None and not stop.requested:
            if time.monotonic() > deadline:
                monitor.result = ('failed', f'not done within {timeout_s:g} s of wall time')
                break
            if (not single_process and 'motor_sim' not in children
                    and peers_ready(recorder, plan.namespace, plan.layout)):
                start(simulator)
            executor.spin_once(timeout_sec=_SPIN_TIMEOUT)
        if stop.requested:
            assert stop.signum is not None
            name = signal.Signals(stop.signum).name
            status, reason, code = 'interrupted', f'{name} at t={monitor.sim_time_s():.3f} s', (
                128 + stop.signum)
        else:
            assert monitor.result is not None
            status, reason = monitor.result
            code = 0 if status == 'done' else 1
    except (ValueError, ParameterException) as error:
        status, reason, code = 'failed', f'invalid parameter: {error}', 2
    except (KeyboardInterrupt, ExternalShutdownException):
        status, reason, code = 'interrupted', 'interrupted', 130
    finally:
        counts: Dict[str, int] = {}
        lost: Dict[str, int] = {}
        sim_time = 0.0
        if recorder is not None:
            recorder.close()
            counts = recorder.counts()
        if monitor is not None:
            sim_time = monitor.sim_time_s()
            lost = monitor.recorder_lost()
        exit_codes = dict(zip(children, stop_processes(list(children.values()))))
        for node in nodes:
            executor.remove_node(node)
            node.destroy_node()
        if recorder is not None:
            executor.remove_node(recorder)
            recorder.destroy_node()
        executor.shutdown(timeout_sec=1.0)
        rclpy.try_shutdown(context=context)
        gc.unfreeze()
    loop_wall = math.nan
    if monitor is not None and monitor.first_sample_wall is not None:
        assert monitor.last_sample_wall is not None
        loop_wall = monitor.last_sample_wall - monitor.first_sample_wall
    realtime_figures = None
    if plan.realtime and monitor is not None:
        realtime_figures = monitor.realtime_figures(
            'single-process' if single_process else plan.layout, options)
        realtime_figures['recorder_lost'] = sum(lost.values())
        realtime_figures['scheduling'] = {
            name: scheduling_of(logs / f'{name}.log', name) for name in children}
    result = RunResult(
        status=status, exit_code=code, reason=reason,
        sim_time_s=sim_time,
        wall_time_s=time.monotonic() - started, loop_wall_time_s=loop_wall, counts=counts,
        node_exit_codes=exit_codes, realtime=realtime_figures, recorder_lost=lost)
    info = run_info(plan, storage, single_process)
    (out / 'run.json').write_text(json.dumps({**info, 'result': asdict(result)}, indent=1,
                                             default=str) + '\n')
    if status == 'failed' and children:
        for name in children:
            tail = log_tail(logs / f'{name}.log')
            if tail and progress is not None:
                progress.write(f'[bringup] last lines of {name}:\n{tail}\n')
    return result


def scheduling_of(log: Path, process: str) -> Optional[str]:
    """Read what a node process ran under from its start-up line (``dc_motor_common.ros_main``).

    Returns e.g. ``'SCHED_FIFO 10'``, ``'nice 5'`` or ``'normal'``; None without that line.
    """
    pattern = re.compile(rf'\]: {re.escape(process)}: \S+ executor, (.+) scheduling$')
    try:
        lines = log.read_text(errors='replace').splitlines()
    except OSError:
        return None
    for line in lines:
        found = pattern.search(line)
        if found:
            return found.group(1)
    return None


def use_discovery_profile() -> Optional[Path]:
    """Point Fast DDS at config/fastdds_discovery.xml unless the user chose a profile.

    Sets ``FASTRTPS_DEFAULT_PROFILES_FILE`` in this process's environment (inherited by the
    nodes it starts) when the RMW is Fast DDS and no profile file is set; the file says why.
    Returns the profile used, or None.
    """
    if os.environ.get('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp') != 'rmw_fastrtps_cpp':
        return None
    if os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE') or os.environ.get(
            'FASTDDS_DEFAULT_PROFILES_FILE'):
        return None
    profile = (Path(get_package_share_directory('dc_motor_bringup')) / 'config'
               / 'fastdds_discovery.xml')
    if not profile.is_file():
        return None
    os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(profile)
    return profile


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Command line of the bring-up; returns the exit code (see the module docstring).

    SIGINT and SIGTERM are taken for the run. With ``argv`` None this is the program (the
    console script, ``python -m``): after the run the two signals are ignored, so that a
    signal that comes while the interpreter exits, the bag already closed, ends nothing
    early. A Python handler would not do: the interpreter's finalization puts the default
    action back for every signal with a Python handler (not for an ignored one), and the
    default action kills the process with the signal instead of its exit code. A caller that
    passes ``argv`` gets its own handlers back.
    """
    stop = StopRequest()
    previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        return _main(argv, stop)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler if argv is not None else signal.SIG_IGN)


def _main(argv: Optional[Sequence[str]], stop: StopRequest) -> int:
    parser = argparse.ArgumentParser(
        prog='bringup', description='Run motor_sim, estimator and controller in closed loop '
        'and record every topic into a rosbag2 bag.')
    parser.add_argument('--scenario', default=DEFAULT_SCENARIO,
                        help='scenario parameter file, or the name of one in '
                        'share/dc_motor_bringup/config/scenarios (default %(default)s)')
    parser.add_argument('--duration', type=float, default=None,
                        help="simulated time [s] (default: the scenario's, else "
                        f'{DEFAULT_DURATION:g})')
    parser.add_argument('--out', type=Path, default=Path('out/bringup'),
                        help='output directory: bag/, logs/, run.json (default %(default)s)')
    parser.add_argument('--storage', choices=STORAGES, default='mcap')
    parser.add_argument('--realtime', action='store_true',
                        help='run the simulator on the wall clock instead of in lock-step')
    parser.add_argument('--rate', type=float, default=None, metavar='HZ',
                        help="sample rate [Hz] (default: the scenario's, 1 kHz)")
    parser.add_argument('--layout', choices=LAYOUTS, default=None,
                        help='processes of the graph: the three executables, motor_sim + '
                        'adaptive_loop (the estimator and the controller in one process: '
                        'the recommended deployment), or the three nodes in this process '
                        f'(default: {TWO_PROCESS} in real time, {THREE_PROCESS} in lock-step)')
    parser.add_argument('--single-process', action='store_true',
                        help=f'the same as --layout {SINGLE_PROCESS}')
    parser.add_argument('--executor', choices=EXECUTORS, default=EXECUTORS[0],
                        help='executor of the node processes (default %(default)s)')
    parser.add_argument('--sched-fifo', type=int, default=0, metavar='PRIORITY',
                        help='real time: run the node processes under SCHED_FIFO with this '
                        'priority (1-99) where the OS permits it (default: off)')
    parser.add_argument('--nice', type=int, default=0,
                        help='real time: nice increment of the node processes (default 0)')
    parser.add_argument('--namespace', default='/', help='namespace of the nodes')
    parser.add_argument('--timeout', type=float, default=300.0,
                        help='wall-time bound of the run [s]')
    parser.add_argument('--force', action='store_true',
                        help='replace an existing OUT/bag')
    parser.add_argument('--prefix', action='append', default=[], metavar='PROCESS=COMMAND',
                        help="run a process behind a command prefix, as launch's prefix "
                        '(PROCESS: motor_sim, estimator, controller or adaptive_loop; e.g. '
                        '"motor_sim=ip netns exec driver"); repeatable')
    parser.add_argument('--quiet', action='store_true', help='no progress lines')
    options = parser.parse_args(argv)
    prefixes: Dict[str, List[str]] = {}
    for item in options.prefix:
        name, separator, command = item.partition('=')
        if not separator or name not in PREFIXABLE or not shlex.split(command):
            parser.error(f'--prefix {item!r}: expected PROCESS=COMMAND with PROCESS one of '
                         f'{", ".join(PREFIXABLE)}')
        prefixes[name] = shlex.split(command)

    layout = options.layout or (TWO_PROCESS if options.realtime else THREE_PROCESS)
    if options.single_process:
        layout = SINGLE_PROCESS
    try:
        scenario = resolve_scenario(options.scenario)
        plan = plan_graph(scenario, options.duration, options.realtime, options.namespace,
                          layout=layout, rate_hz=options.rate)
        process_options = ProcessOptions(options.executor, options.sched_fifo, options.nice)
    except (FileNotFoundError, ValueError, PackageNotFoundError) as error:
        print(f'bringup: {error}', file=sys.stderr)
        return 2
    bag = options.out / 'bag'
    if bag.exists():
        if not options.force:
            print(f'bringup: {bag} exists (use --force to replace it)', file=sys.stderr)
            return 2
        shutil.rmtree(bag)
    use_discovery_profile()
    progress = None if options.quiet else sys.stderr
    if progress is not None:
        progress.write(
            f'[bringup] {plan.scenario.stem}: {plan.duration_s:g} s at '
            f'{1.0 / plan.sample_time_s:g} Hz ({plan.final_sample + 1} samples), '
            f'{"real time" if plan.realtime else "lock-step"}, '
            f'{layout}, '
            f'{options.storage} bag in {bag}\n')
    result = run(plan, options.out, options.storage, layout == SINGLE_PROCESS, options.timeout,
                 progress, stop, process_options, prefixes)
    if progress is not None or result.exit_code:
        wall = result.wall_time_s
        rate = (f', loop x{result.sim_time_s / result.loop_wall_time_s:.2f} real time'
                if result.loop_wall_time_s and result.loop_wall_time_s > 0 else '')
        print(f'[bringup] {result.status}: {result.reason}; t={result.sim_time_s:.3f} s in '
              f'{wall:.2f} s wall{rate}; bag {bag} '
              f'({sum(result.counts.values())} messages)', file=sys.stderr)
        figures = result.realtime
        if figures is not None:
            latency = figures['latency_ms']
            print(f'[bringup] real time at {figures["rate_hz"]:g} Hz: '
                  f'{figures["commands_in_time"]} of {figures["deadlines"]} commands in time, '
                  f'{figures["deadline_misses"]} deadlines missed, {figures["stale_commands"]} '
                  f'stale commands dropped; latency p50 {latency["p50"]} ms, p99 '
                  f'{latency["p99"]} ms, max {latency["max"]} ms; '
                  f'{figures["cpu_ms_per_sample"]} ms CPU per sample', file=sys.stderr)
    if result.recorder_lost:
        # Also with --quiet: a bag short of samples is worth a line.
        print('[bringup] the recorder lost samples of the simulator: '
              + ', '.join(f'{name} {count}' for name, count in result.recorder_lost.items()),
              file=sys.stderr)
    return result.exit_code


if __name__ == '__main__':
    sys.exit(main())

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
ended). Exit codes: 0 done, 1 failed (a node died, timeout, incomplete), 2 invalid
arguments or parameters, 128 + n after signal n (SIGINT 130, SIGTERM 143), the bag closed.
"""

from __future__ import annotations

import argparse
from dataclasses import asdict, dataclass, field, replace
import functools
import gc
import json
import math
import os
from pathlib import Path
import resource
import shlex
import shutil
import signal
import subprocess
import sys
import time
from types import FrameType
from typing import Any, Callable, Dict, IO, List, Optional, Sequence, Tuple, TYPE_CHECKING

from ament_index_python.packages import get_package_share_directory, PackageNotFoundError
from dc_motor_bringup.open_loop import executable
from dc_motor_common.parameter_files import node_parameters
from dc_motor_common.ros_common import DIAGNOSTICS_QOS
from dc_motor_common.ros_main import EXECUTORS, ProcessOptions
from dc_motor_sim.settings import SimSettings
from diagnostic_msgs.msg import DiagnosticArray
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rclpy.signals import SignalHandlerOptions
from sensor_msgs.msg import JointState
if TYPE_CHECKING:
    # Imported where a run records: the launch file uses this module without rosbags.
    from dc_motor_bringup.recorder import Recorder

__all__ = [
    'DEFAULT_DURATION', 'GRAPH_NODES', 'LOCKSTEP_ESTIMATE_TIMEOUT', 'SAMPLE_TOPICS', 'STORAGES',
    'GraphPlan', 'NodePlan', 'RunResult', 'StopRequest', 'build_in_process_nodes', 'main',
    'make_recorder', 'node_overrides', 'plan_graph', 'resolve_scenario',
    'run', 'stop_processes', 'use_discovery_profile']

#: Simulated time of a run when neither --duration nor the scenario give one [s].
DEFAULT_DURATION = 1.5
#: Controller estimate_timeout in lock-step [s of wall time]; above the simulator's
#: lockstep.resend_period (0.5 s), so that a lost message is healed by the resend.
LOCKSTEP_ESTIMATE_TIMEOUT = 10.0
#: Scenario used without --scenario.
DEFAULT_SCENARIO = 'paper_noise_free'

# (package, executable, node name, config YAML in <share>/config) of the graph's nodes.
GRAPH_NODES: Tuple[Tuple[str, str, str, str], ...] = (
    ('dc_motor_sim', 'motor_sim', 'motor_sim', 'motor_sim.yaml'),
    ('algebraic_estimator', 'estimator', 'estimator', 'estimator.yaml'),
    ('adaptive_pd', 'controller', 'controller', 'controller.yaml'),
)
#: Topics with one message per sample, stamped with it: the run is complete once the recorder
#: has the last sample of each (/clock, depth 1, only says how far the simulator got).
SAMPLE_TOPICS = ('applied_voltage', 'ground_truth', 'encoder', 'estimator/estimate',
                 'voltage_command', 'controller/state')
#: Storage plugins of the recorder (dc_motor_bringup.recorder.STORAGES).
STORAGES = ('mcap', 'sqlite3')
#: Process layouts of the graph (``--layout``): the three executables; ``motor_sim`` and
#: ``adaptive_loop`` (the estimator and the controller in one process, the deployment a real
#: motor needs and the recommended one); all three nodes in the bring-up's process.
THREE_PROCESS, TWO_PROCESS, SINGLE_PROCESS = 'three-process', 'two-process', 'single-process'
LAYOUTS = (THREE_PROCESS, TWO_PROCESS, SINGLE_PROCESS)
#: The executable of the estimator and the controller in one process (package adaptive_pd).
LOOP_EXECUTABLE = 'adaptive_loop'
# The processes --prefix can name: a node's process, or the estimator and controller's.
PREFIXABLE = ('motor_sim', 'estimator', 'controller', LOOP_EXECUTABLE)
#: Real time: the controller's ~/state carries every this many-th sample (100 Hz at 1 kHz).
REALTIME_STATE_DECIMATION = 10
# Wall periods [s].
_PROGRESS_PERIOD = 0.5
_CHECK_PERIOD = 0.02
_SPIN_TIMEOUT = 0.1
# Wall time [s] nodes get to exit after SIGINT, then after SIGTERM, before SIGKILL.
_SIGINT_WAIT = 5.0
_SIGTERM_WAIT = 2.0
# Wall time [s] the last sample's messages get to arrive once the simulator has finished.
_DRAIN_WAIT = 5.0
_NS_PER_S = 1_000_000_000
_LOG_TAIL_LINES = 15


def resolve_scenario(scenario: str) -> Path:
    """Path of a scenario: a file, or a name in ``<share>/dc_motor_bringup/config/scenarios``.

    Raises
    ------
    FileNotFoundError
        If neither exists.
    """
    path = Path(scenario)
    if path.is_file():
        return path.resolve()
    name = scenario[:-5] if scenario.endswith('.yaml') else scenario
    installed = (Path(get_package_share_directory('dc_motor_bringup')) / 'config' / 'scenarios'
                 / f'{name}.yaml')
    if installed.is_file():
        return installed
    raise FileNotFoundError(f'scenario {scenario!r}: no such file, and no {installed}')


def node_overrides(node_name: str, duration_s: float, realtime: bool,
                   recorder: bool = True, layout: str = THREE_PROCESS,
                   namespace: str = '/') -> Dict[str, Any]:
    """Parameters the bring-up sets on top of the parameter files, per node.

    Parameters
    ----------
    node_name : str
        ``'motor_sim'``, ``'estimator'`` or ``'controller'``.
    duration_s : float
        Simulated duration [s].
    realtime : bool
        Real time instead of lock-step.
    recorder : bool
        A recorder subscribes to the encoder too (the simulator waits for it).
    layout : str
        One of ``LAYOUTS``: in ``two-process`` only the estimator of the loop's process
        subscribes to the encoder (``adaptive_pd.adaptive_loop``).
    namespace : str
        Namespace of the nodes (the QoS overrides name the fully qualified topic).

    Returns
    -------
    dict
        Parameter name to value (typed as the node declares it).

    Notes
    -----
    Real time: the estimator's and the controller's encoder subscriptions keep only the
    newest sample (``qos_overrides.<ns>/encoder.subscription.depth`` 1, latest wins): a
    process that fell behind answers the newest sample instead of a queue of old ones, whose
    commands the simulator would drop as stale. The controller's ``~/state`` carries every
    ``REALTIME_STATE_DECIMATION``-th sample (the simulator decimates ground_truth and /clock
    by its own defaults).
    """
    if node_name == 'motor_sim':
        values: Dict[str, Any] = {'mode': 'realtime' if realtime else 'lockstep',
                                  'duration': float(duration_s)}
        # Encoder subscribers: the estimator, the controller unless it takes its samples from
        # the estimator in one process, and the recorder; in real time too, so that the first
        # samples are not lost before the graph is connected.
        subscribers = 1 + (layout != TWO_PROCESS) + int(recorder)
        values['lockstep.wait_for_subscribers' if not realtime
               else 'realtime.wait_for_subscribers'] = subscribers
        return values
    # No use_sim_time for the estimator and the controller: their laws use the stamps, and a node
    # on sim time takes every sample's /clock message too, one more executor wake-up and callback
    # per sample and node in the hot path (about a tenth of the three processes' CPU per sample in
    # lock-step; scripts/graph_bench.py measures that CPU). Their /diagnostics and /rosout are
    # stamped with the wall clock, as the simulator's are; the recorder files such messages at the
    # latest /clock.
    values: Dict[str, Any] = {}
    if node_name == 'estimator':
        # The voltage from motor_sim's encoder message: one message per sample, no pairing.
        values['voltage_source'] = 'effort'
    if node_name == 'controller' and not realtime:
        values['estimate_timeout'] = LOCKSTEP_ESTIMATE_TIMEOUT
    if realtime:
        encoder = f'{namespace.rstrip("/")}/encoder'
        values[f'qos_overrides.{encoder}.subscription.depth'] = 1
        if node_name == 'controller':
            values['state_decimation'] = REALTIME_STATE_DECIMATION
    return values


def _parameter_argument(name: str, value: Any) -> str:
    if isinstance(value, bool):
        text = 'true' if value else 'false'
    elif isinstance(value, float):
        text = repr(value)  # always with a decimal point: ROS rejects 1 for a double
    else:
        text = str(value)
    return f'{name}:={text}'


@dataclass(frozen=True)
class NodePlan:
    """How one node of the graph is started.

    Attributes
    ----------
    package, executable, node_name : str
        As in ``ros2 run <package> <executable>``; the node's default name.
    params_files : tuple of Path
        The package's config YAML, then the scenario.
    overrides : dict
        ``-p`` parameters after the files (``node_overrides``).
    parameters : dict
        What the files and the overrides give the node (for run.json and the checks).
    """

    package: str
    executable: str
    node_name: str
    params_files: Tuple[Path, ...]
    overrides: Dict[str, Any]
    parameters: Dict[str, Any]

    def ros_args(self, namespace: str = '/') -> List[str]:
        """``--ros-args`` of the node: namespace, parameter files, overrides."""
        args = ['--ros-args']
        if namespace != '/':
            args += ['-r', f'__ns:={namespace}']
        for path in self.params_files:
            args += ['--params-file', str(path)]
        for name, value in self.overrides.items():
            args += ['-p', _parameter_argument(name, value)]
        return args


@dataclass(frozen=True)
class GraphPlan:
    """The whole run: nodes, timing and what the recorder waits for."""

    scenario: Path
    namespace: str
    realtime: bool
    duration_s: float
    sample_time_s: float
    final_sample: int
    publish_clock: bool
    nodes: Tuple[NodePlan, ...]
    layout: str = THREE_PROCESS

    @property
    def final_stamp_ns(self) -> int:
        """Stamp of the last sample N [ns]."""
        return self.final_sample * round(self.sample_time_s * 1e9)

    def node(self, name: str) -> NodePlan:
        """Return the plan of the node called ``name``."""
        return next(node for node in self.nodes if node.node_name == name)


def _fqn(namespace: str, name: str) -> str:
    return f'{namespace.rstrip("/")}/{name}'


def plan_graph(scenario: Path, duration_s: Optional[float] = None, realtime: bool = False,
               namespace: str = '/', recorder: bool = True,
               layout: str = THREE_PROCESS, rate_hz: Optional[float] = None) -> GraphPlan:
    """Resolve the parameter files and overrides of the three nodes.

    Parameters
    ----------
    scenario : Path
        Scenario parameter file (sections for ``/**/motor_sim``, ``/**/estimator``,
        ``/**/controller`` or ``/**``).
    duration_s : float, optional
        Simulated duration [s], > 0; by default the scenario's motor_sim ``duration`` if
        positive, else ``DEFAULT_DURATION``.
    realtime : bool
        Real time instead of lock-step.
    namespace : str
        Namespace of the nodes and the recorder.
    recorder : bool
        A recorder takes part (the simulator waits for its encoder subscription).
    layout : str
        One of ``LAYOUTS``.
    rate_hz : float, optional
        Sample rate [Hz], > 0: ``sample_time`` 1 / rate_hz for the simulator and the
        estimator instead of the files'.

    Returns
    -------
    GraphPlan

    Raises
    ------
    ValueError
        If the duration is not positive, or the simulator and the estimator disagree on the
        sample time.
    """
    namespace = '/' + namespace.strip('/')
    if layout not in LAYOUTS:
        raise ValueError(f'layout = {layout!r} is invalid: must be one of {", ".join(LAYOUTS)}')
    configs = {
        node_name: Path(get_package_share_directory(package)) / 'config' / config
        for package, _, node_name, config in GRAPH_NODES}
    sim_files = (configs['motor_sim'], scenario)
    if duration_s is None:
        scenario_duration = node_parameters(sim_files, _fqn(namespace, 'motor_sim')).get(
            'duration', 0.0)
        duration_s = (float(scenario_duration) if scenario_duration
                      else DEFAULT_DURATION)
    if not (math.isfinite(duration_s) and duration_s > 0.0):
        raise ValueError(f'duration = {duration_s!r} is out of range: must be > 0 [s]')
    if rate_hz is not None and not (math.isfinite(rate_hz) and rate_hz > 0.0):
        raise ValueError(f'rate = {rate_hz!r} is out of range: must be > 0 [Hz]')
    nodes = []
    for package, exe, node_name, _ in GRAPH_NODES:
        files = (configs[node_name], scenario)
        overrides = node_overrides(node_name, duration_s, realtime, recorder, layout,
                                   namespace)
        if rate_hz is not None and node_name in ('motor_sim', 'estimator'):
            overrides['sample_time'] = 1.0 / rate_hz
        parameters = {**node_parameters(files, _fqn(namespace, node_name)), **overrides}
        nodes.append(NodePlan(package, exe, node_name, files, overrides, parameters))
    sim = nodes[0].parameters
    sample_time = float(sim.get('sample_time', SimSettings().sample_time))
    estimator_sample_time = float(nodes[1].parameters.get('sample_time', sample_time))
    if estimator_sample_time != sample_time:
        raise ValueError(
            f'sample_time of motor_sim ({sample_time!r} s) and estimator '
            f'({estimator_sample_time!r} s) differ: set both (a /** section does)')
    final_sample = SimSettings(sample_time=sample_time, duration=duration_s).final_sample
    assert final_sample is not None
    return GraphPlan(
        scenario=scenario, namespace=namespace, realtime=realtime, duration_s=duration_s,
        sample_time_s=sample_time, final_sample=final_sample,
        publish_clock=bool(sim.get('publish_clock', True)), nodes=tuple(nodes), layout=layout)


def _run_info(plan: GraphPlan, storage: str, single_process: bool) -> Dict[str, Any]:
    """Describe the run for the bag's custom_data and run.json (JSON-able)."""
    return {
        'scenario': plan.scenario.stem,
        'scenario_file': str(plan.scenario),
        'mode': 'realtime' if plan.realtime else 'lockstep',
        'single_process': single_process,
        'layout': SINGLE_PROCESS if single_process else plan.layout,
        'namespace': plan.namespace,
        'duration': plan.duration_s,
        'sample_time': plan.sample_time_s,
        'final_sample': plan.final_sample,
        'storage': storage,
        'parameters': {node.node_name: node.parameters for node in plan.nodes},
        'params_files': {node.node_name: [str(path) for path in node.params_files]
                         for node in plan.nodes},
    }


# Processes -----------------------------------------------------------------------------


def _parent_death_signal() -> Optional[Callable[[], None]]:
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


def _log_tail(path: Path, lines: int = _LOG_TAIL_LINES) -> str:
    try:
        text = path.read_text(errors='replace').splitlines()
    except OSError:
        return ''
    return '\n'.join('    ' + line for line in text[-lines:])


# The run ---------------------------------------------------------------------------------


def _endpoint_nodes(node: Node, topic: str, publishers: bool) -> set[Tuple[str, str]]:
    infos = (node.get_publishers_info_by_topic(topic) if publishers
             else node.get_subscriptions_info_by_topic(topic))
    return {(info.node_namespace, info.node_name) for info in infos}


def _has_endpoints(node: Node, namespace: str, topic: str, publishers: bool,
                   *names: str) -> bool:
    present = _endpoint_nodes(node, node.resolve_topic_name(topic), publishers)
    return all((namespace, name) in present for name in names)


def _peers_ready(node: Node, namespace: str, layout: str = THREE_PROCESS) -> bool:
    """Tell whether the estimator's and the controller's endpoints are in the graph.

    In the two-process layout the controller takes the estimator's samples and estimates by
    direct calls: only the estimator subscribes to the encoder, nobody to the estimate.
    """
    if layout == TWO_PROCESS:
        return (_has_endpoints(node, namespace, 'encoder', False, 'estimator')
                and _has_endpoints(node, namespace, 'estimator/estimate', True, 'estimator')
                and _has_endpoints(node, namespace, 'voltage_command', True, 'controller'))
    return (_has_endpoints(node, namespace, 'encoder', False, 'estimator', 'controller')
            and _has_endpoints(node, namespace, 'estimator/estimate', False, 'controller')
            and _has_endpoints(node, namespace, 'estimator/estimate', True, 'estimator')
            and _has_endpoints(node, namespace, 'voltage_command', True, 'controller'))


def _graph_ready(node: Node, namespace: str, layout: str = THREE_PROCESS) -> bool:
    """Tell whether every node's endpoints of the loop are in ``node``'s graph."""
    return (_peers_ready(node, namespace, layout)
            and _has_endpoints(node, namespace, 'voltage_command', False, 'motor_sim')
            and _has_endpoints(node, namespace, 'encoder', True, 'motor_sim'))


def _process_cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process [s] from /proc (0 once it has gone)."""
    try:
        stat = Path(f'/proc/{pid}/stat').read_text()
    except OSError:
        return 0.0
    fields = stat[stat.rfind(')') + 2:].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def _estimate_text(data: Optional[bytes]) -> str:
    if data is None:
        return 'no estimate yet'
    msg = deserialize_message(data, JointState)
    values = dict(zip(msg.name, msg.position))
    ready = 'ready' if values.get('ready', 0.0) >= 0.5 else 'not ready'
    return f'{ready}, A={values.get("A", math.nan):.4g} B={values.get("B", math.nan):.4g}'


@dataclass
class RunResult:
    """How a run ended.

    Attributes
    ----------
    status : str
        ``'done'``, ``'interrupted'``, ``'failed'``.
    exit_code : int
        See the module docstring.
    reason : str
        Why it ended, in words.
    sim_time_s : float
        Simulated time reached (latest /clock) [s].
    wall_time_s : float
        Wall time from the recorder's start to the end of the run [s].
    loop_wall_time_s : float
        Wall time from the first to the last sample [s] (nan if no sample came).
    counts : dict
        Messages recorded per topic.
    node_exit_codes : dict
        Exit code of each node process (multi-process runs).
    realtime : dict, optional
        Real time: the simulator's figures of the loop (``_Monitor.realtime_figures``).
    """

    status: str
    exit_code: int
    reason: str
    sim_time_s: float
    wall_time_s: float
    loop_wall_time_s: float
    counts: Dict[str, int] = field(default_factory=dict)
    node_exit_codes: Dict[str, Optional[int]] = field(default_factory=dict)
    realtime: Optional[Dict[str, Any]] = None


class _Monitor:
    """Decides when the run is complete and reports progress (callbacks of a wall timer)."""

    def __init__(self, recorder: 'Recorder', plan: GraphPlan, progress: Optional[IO[str]],
                 children: Dict[str, 'subprocess.Popen[bytes]']) -> None:
        self.recorder = recorder
        self.plan = plan
        self.progress = progress
        self.children = children
        self.result: Optional[Tuple[str, str]] = None  # (status, reason)
        self.first_sample_wall: Optional[float] = None
        self.last_sample_wall: Optional[float] = None
        self.finished_wall: Optional[float] = None
        self._sample_topics = list(SAMPLE_TOPICS)
        # Real time: the simulator's latest /diagnostics values and its report of the end.
        self.sim_status: Dict[str, str] = {}
        self.sim_finished = False
        # CPU seconds of the graph's processes at the first sample seen and at the end, with
        # the sample index (cpu_ms_per_sample).
        self.cpu_marks: List[Tuple[float, int]] = []
        self._sim_name = _fqn(plan.namespace, 'motor_sim')
        wall = Clock(clock_type=ClockType.STEADY_TIME)
        if plan.realtime:
            recorder.create_subscription(DiagnosticArray, '/diagnostics', self._on_diagnostics,
                                         DIAGNOSTICS_QOS)
        recorder.create_timer(_CHECK_PERIOD, self.check, clock=wall)
        if progress is not None:
            recorder.create_timer(_PROGRESS_PERIOD, self.report, clock=wall)

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            if status.name == self._sim_name and status.hardware_id == 'dc_motor_sim':
                self.sim_status = {kv.key: kv.value for kv in status.values}
                if status.message.startswith('finished') and not self.sim_finished:
                    self.sim_finished = True
                    self.cpu_marks.append((self._cpu_seconds(), self.plan.final_sample))

    def _cpu_seconds(self) -> float:
        """User + system CPU of the graph's processes [s] (this one if the nodes are here)."""
        if not self.children:
            usage = resource.getrusage(resource.RUSAGE_SELF)
            return usage.ru_utime + usage.ru_stime
        return sum(_process_cpu_seconds(process.pid) for process in self.children.values())

    def realtime_figures(self, layout: str, options: ProcessOptions) -> Dict[str, Any]:
        """Return the loop's figures in real time from the simulator's last report.

        The ``realtime`` block of the demo's metrics.json.

        ``samples``: the samples the simulator stepped; ``commands_in_time``: samples whose
        command came before their deadline; ``deadline_misses``: samples whose deadline
        passed without one, from the first answered sample on; ``stale_commands``: commands
        of an older sample, dropped; ``latency_ms``: sample-to-command latency of the first
        command of each sample (10 us bins); ``cpu_ms_per_sample``: CPU of the graph's
        processes from the first sample the recorder saw to the simulator's end (the
        bring-up's own, with the recorder, in the single-process layout).
        """
        values = self.sim_status

        def number(key: str) -> Optional[float]:
            try:
                value = float(values[key])
            except (KeyError, ValueError):
                return None
            return value if math.isfinite(value) else None

        def count(key: str) -> Optional[int]:
            value = number(key)
            return None if value is None else int(value)

        cpu = None
        if len(self.cpu_marks) == 2 and self.cpu_marks[1][1] > self.cpu_marks[0][1]:
            (begin, first), (end, last) = self.cpu_marks
            cpu = (end - begin) / (last - first) * 1e3
        sample = count('sample')
        return {
            'rate_hz': 1.0 / self.plan.sample_time_s,
            'samples': None if sample is None else sample + 1,
            'commands_in_time': count('commands_in_time'),
            'deadlines': count('deadlines'),
            'deadline_misses': count('deadline_misses'),
            'stale_commands': count('commands_stale'),
            'late_commands': count('late_commands'),
            'missed_ticks': count('missed_ticks'),
            'first_answered_sample': count('first_answered_sample'),
            'latency_ms': {'p50': number('run_latency_median_ms'),
                           'p99': number('run_latency_p99_ms'),
                           'max': number('run_latency_max_ms')},
            'cpu_ms_per_sample': cpu,
            'layout': layout,
            'executor': options.executor,
            'sched_fifo': options.sched_fifo,
            'nice': options.nice,
            'load_average': os.getloadavg()[0],
        }

    def sim_time_s(self) -> float:
        stamp = self.recorder.latest_stamp_ns('encoder')
        return 0.0 if stamp is None else stamp / _NS_PER_S

    def missing(self) -> List[str]:
        """Sample topics whose last sample has not been recorded yet."""
        final = self.plan.final_stamp_ns
        missing = []
        for name in self._sample_topics:
            stamp = self.recorder.latest_stamp_ns(name)
            if stamp is None or stamp < final:
                missing.append(name)
        return missing

    def check(self) -> None:
        if self.result is not None:
            return
        now = time.monotonic()
        latest = self.recorder.latest_stamp_ns('encoder')
        if latest is not None:
            if self.first_sample_wall is None:
                self.first_sample_wall = now
                self.cpu_marks.insert(0, (self._cpu_seconds(),
                                          round(latest / self.plan.sample_time_s / _NS_PER_S)))
            self.last_sample_wall = now
        for name, process in self.children.items():
            code = process.poll()
            if code is not None:
                self.result = ('failed', f'{name} exited with code {code}')
                return
        missing = self.missing()
        if self.plan.realtime and self.sim_finished and 'encoder' not in missing:
            # Real time: a command may come too late for the last sample, and decimated topics
            # skip it; the simulator's final report ends the run.
            self.result = ('done', f'sample {self.plan.final_sample} stepped in real time'
                           + (f'; not recorded on {", ".join(missing)}' if missing else ''))
            return
        if not missing:
            expected = self.plan.final_sample + 1
            counts = self.recorder.counts()
            recorded = counts.get(self.recorder.resolve_topic_name('encoder'), 0)
            self.result = ('done', f'sample {self.plan.final_sample} recorded, '
                           + (f'all {expected} samples' if recorded == expected else
                              f'{recorded} encoder messages for {expected} samples'))
            return
        encoder = self.recorder.latest_stamp_ns('encoder')
        if encoder is not None and encoder >= self.plan.final_stamp_ns:
            if self.finished_wall is None:
                self.finished_wall = now
            elif now - self.finished_wall > _DRAIN_WAIT:
                self.result = ('failed', 'the last sample never came on ' + ', '.join(missing))

    def report(self) -> None:
        if self.progress is None or self.result is not None:
            return
        sim_time = self.sim_time_s()
        if self.first_sample_wall is None or self.last_sample_wall is None:
            line = 'waiting for the graph (sample 0 not published yet)'
        else:
            elapsed = time.monotonic() - self.first_sample_wall
            factor = sim_time / elapsed if elapsed > 0 else math.nan
            line = (f't={sim_time:.3f}/{self.plan.duration_s:g} s, x{factor:.2f} real time, '
                    f'estimator {_estimate_text(self.recorder.latest_data("estimator/estimate"))}')
        self.progress.write(f'[bringup] {line}\n')
        self.progress.flush()


def loop_ros_args(plan: GraphPlan, params_path: Path) -> List[str]:
    """``--ros-args`` of the ``adaptive_loop`` process of the two-process layout.

    Both nodes of the process read the process's arguments, and the packages' parameter
    files address every node (``/**``): the parameters of each (``NodePlan.parameters``, what
    the files and the overrides give it) are written to ``params_path`` under its fully
    qualified name, so that each gets exactly what it gets in its own process.
    """
    document = {_fqn(plan.namespace, name): {'ros__parameters': plan.node(name).parameters}
                for name in ('estimator', 'controller')}
    params_path.write_text(json.dumps(document, indent=1) + '\n')  # JSON is YAML
    args = ['--ros-args']
    if plan.namespace != '/':
        args += ['-r', f'__ns:={plan.namespace}']
    return args + ['--params-file', str(params_path)]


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
    info = json.dumps(_run_info(plan, storage, single_process), default=str)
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

        gate = functools.partial(_graph_ready, namespace=plan.namespace, layout=plan.layout)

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
    monitor: Optional[_Monitor] = None
    status, reason, code = 'failed', 'not started', 1
    try:
        recorder = make_recorder(plan, out / 'bag', storage, context, single_process)
        executor.add_node(recorder)
        preexec = _parent_death_signal()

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
        monitor = _Monitor(recorder, plan, progress, children)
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
                    and _peers_ready(recorder, plan.namespace, plan.layout)):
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
        sim_time = 0.0
        if recorder is not None:
            recorder.close()
            counts = recorder.counts()
        if monitor is not None:
            sim_time = monitor.sim_time_s()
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
    result = RunResult(
        status=status, exit_code=code, reason=reason,
        sim_time_s=sim_time,
        wall_time_s=time.monotonic() - started, loop_wall_time_s=loop_wall, counts=counts,
        node_exit_codes=exit_codes, realtime=realtime_figures)
    info = _run_info(plan, storage, single_process)
    (out / 'run.json').write_text(json.dumps({**info, 'result': asdict(result)}, indent=1,
                                             default=str) + '\n')
    if status == 'failed' and children:
        for name in children:
            tail = _log_tail(logs / f'{name}.log')
            if tail and progress is not None:
                progress.write(f'[bringup] last lines of {name}:\n{tail}\n')
    return result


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
    """Command line of the bring-up; returns the exit code (see the module docstring)."""
    stop = StopRequest()
    previous = {sig: signal.signal(sig, stop) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        return _main(argv, stop)
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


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
    return result.exit_code


if __name__ == '__main__':
    sys.exit(main())

"""The plan of a closed-loop run: which nodes, with which parameter files and overrides.

Pure Python (no rclpy): the launch file, the bring-up and the benchmarks resolve a scenario
with :func:`resolve_scenario` and plan the graph with :func:`plan_graph`, which reads the
packages' config YAML and the scenario as rcl reads them
(``dc_motor_common.parameter_files``) and adds the bring-up's overrides
(:func:`node_overrides`). A :class:`GraphPlan` says how each node is started
(:class:`NodePlan`), the sample time and the last sample of the run, and the process layout.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import json
import math
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

from ament_index_python.packages import get_package_share_directory
from dc_motor_common.parameter_files import node_parameters
from dc_motor_sim.settings import SimSettings

__all__ = [
    'DEFAULT_DURATION', 'DEFAULT_SCENARIO', 'GRAPH_NODES', 'LAYOUTS',
    'LOCKSTEP_ESTIMATE_TIMEOUT', 'LOOP_EXECUTABLE', 'REALTIME_STATE_DECIMATION',
    'SINGLE_PROCESS', 'THREE_PROCESS', 'TWO_PROCESS', 'GraphPlan', 'NodePlan',
    'loop_ros_args', 'node_overrides', 'plan_graph', 'qualified_name', 'resolve_scenario',
    'run_info']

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
#: Process layouts of the graph (``--layout``): the three executables; ``motor_sim`` and
#: ``adaptive_loop`` (the estimator and the controller in one process, the deployment a real
#: motor needs and the recommended one); all three nodes in the bring-up's process.
THREE_PROCESS, TWO_PROCESS, SINGLE_PROCESS = 'three-process', 'two-process', 'single-process'
LAYOUTS = (THREE_PROCESS, TWO_PROCESS, SINGLE_PROCESS)
#: The executable of the estimator and the controller in one process (package adaptive_pd).
LOOP_EXECUTABLE = 'adaptive_loop'
#: Real time: the controller's ~/state carries every this many-th sample (100 Hz at 1 kHz).
REALTIME_STATE_DECIMATION = 10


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
    Real time: the estimator takes every sample (its windows need them all; a process that
    fell behind takes the queue at once, and in ``adaptive_loop`` the controller answers
    only the newest of it). A controller in its own process keeps only the newest sample
    (``qos_overrides.<ns>/encoder.subscription.depth`` 1, latest wins): it answers the
    newest sample instead of a queue of old ones, whose commands the simulator would drop
    as stale, and waits for that sample's estimate. The controller's ``~/state`` carries every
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
    if node_name == 'controller':
        # The safety checks take the voltage motor_sim applied (the encoder message's
        # effort): in real time a late command leaves it different from the previous one.
        values['applied_voltage_source'] = 'effort'
    if node_name == 'controller' and not realtime:
        values['estimate_timeout'] = LOCKSTEP_ESTIMATE_TIMEOUT
    if realtime and node_name == 'controller':
        if layout != TWO_PROCESS:
            encoder = f'{namespace.rstrip("/")}/encoder'
            values[f'qos_overrides.{encoder}.subscription.depth'] = 1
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


def qualified_name(namespace: str, name: str) -> str:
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
        scenario_duration = node_parameters(sim_files, qualified_name(namespace, 'motor_sim')).get(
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
        parameters = {**node_parameters(files, qualified_name(namespace, node_name)), **overrides}
        nodes.append(NodePlan(package, exe, node_name, files, overrides, parameters))
    sim = nodes[0].parameters
    sample_time = float(sim.get('sample_time', SimSettings().sample_time))
    estimator_sample_time = float(nodes[1].parameters.get('sample_time', sample_time))
    if estimator_sample_time not in (0.0, sample_time):  # 0: the estimator takes the stamps'
        raise ValueError(
            f'sample_time of motor_sim ({sample_time!r} s) and estimator '
            f'({estimator_sample_time!r} s) differ: set both (a /** section does), or the '
            "estimator's to 0 (from the stamps)")
    if estimator_sample_time == 0.0:
        # The bring-up knows its driver's period: the estimator's core is built with it at
        # start-up, in every mode, so that lock-step and real time run the same graph. From
        # the stamps it would answer its first ten samples with A0, B0 and zero states (the
        # controller's first commands differ), and in real time build the core at the tenth
        # and replay the samples kept, a few ms of CPU with the motor at the voltage limit
        # under the initial gains (algebraic_estimator.stamped).
        estimator = nodes[1]
        overrides = {**estimator.overrides, 'sample_time': sample_time}
        nodes[1] = replace(estimator, overrides=overrides,
                           parameters={**estimator.parameters, 'sample_time': sample_time})
    final_sample = SimSettings(sample_time=sample_time, duration=duration_s).final_sample
    assert final_sample is not None
    return GraphPlan(
        scenario=scenario, namespace=namespace, realtime=realtime, duration_s=duration_s,
        sample_time_s=sample_time, final_sample=final_sample,
        publish_clock=bool(sim.get('publish_clock', True)), nodes=tuple(nodes), layout=layout)


def run_info(plan: GraphPlan, storage: str, single_process: bool) -> Dict[str, Any]:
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


def loop_ros_args(plan: GraphPlan, params_path: Path) -> List[str]:
    """``--ros-args`` of the ``adaptive_loop`` process of the two-process layout.

    Both nodes of the process read the process's arguments, and the packages' parameter
    files address every node (``/**``): the parameters of each (``NodePlan.parameters``, what
    the files and the overrides give it) are written to ``params_path`` under its fully
    qualified name, so that each gets exactly what it gets in its own process.
    """
    document = {qualified_name(plan.namespace, name):
                {'ros__parameters': plan.node(name).parameters}
                for name in ('estimator', 'controller')}
    params_path.write_text(json.dumps(document, indent=1) + '\n')  # JSON is YAML
    args = ['--ros-args']
    if plan.namespace != '/':
        args += ['-r', f'__ns:={plan.namespace}']
    return args + ['--params-file', str(params_path)]

"""Watching a run: when the graph is connected, when the run is complete, how it ended.

The bring-up's recorder node carries the checks: :func:`graph_ready` and :func:`peers_ready`
read its graph (every node's endpoints of the loop), and :class:`RunMonitor` runs on its wall
timers, deciding when every sample topic has the last sample, reporting progress, and in real
time collecting the simulator's ``/diagnostics`` figures of the loop (:class:`RunResult`,
``realtime``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
import os
import resource
import subprocess
import time
from typing import Any, Dict, IO, List, Optional, Tuple, TYPE_CHECKING

from dc_motor_common.ros_common import DIAGNOSTICS_QOS
from dc_motor_common.ros_main import ProcessOptions
from dc_motor_sim.settings import SimSettings
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import JointState

from .graph_plan import GraphPlan, qualified_name, THREE_PROCESS, TWO_PROCESS
from .processes import process_cpu_seconds
if TYPE_CHECKING:
    # Imported where a run records: the launch file uses the plan without rosbags.
    from dc_motor_bringup.recorder import Recorder

__all__ = ['SAMPLE_TOPICS', 'RunMonitor', 'RunResult', 'graph_ready', 'peers_ready']

#: Topics with one message per sample, stamped with it: the run is complete once the recorder
#: has the last sample of each (/clock, depth 1, only says how far the simulator got).
SAMPLE_TOPICS = ('applied_voltage', 'ground_truth', 'encoder', 'estimator/estimate',
                 'voltage_command', 'controller/state')
# Wall periods [s] of the checks and of the progress lines.
_PROGRESS_PERIOD = 0.5
_CHECK_PERIOD = 0.02
# Wall time [s] the last sample's messages get to arrive once the simulator has finished.
_DRAIN_WAIT = 5.0
_NS_PER_S = 1_000_000_000


def _endpoint_nodes(node: Node, topic: str, publishers: bool) -> set[Tuple[str, str]]:
    infos = (node.get_publishers_info_by_topic(topic) if publishers
             else node.get_subscriptions_info_by_topic(topic))
    return {(info.node_namespace, info.node_name) for info in infos}


def _has_endpoints(node: Node, namespace: str, topic: str, publishers: bool,
                   *names: str) -> bool:
    present = _endpoint_nodes(node, node.resolve_topic_name(topic), publishers)
    return all((namespace, name) in present for name in names)


def peers_ready(node: Node, namespace: str, layout: str = THREE_PROCESS) -> bool:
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


def graph_ready(node: Node, namespace: str, layout: str = THREE_PROCESS) -> bool:
    """Tell whether every node's endpoints of the loop are in ``node``'s graph."""
    return (peers_ready(node, namespace, layout)
            and _has_endpoints(node, namespace, 'voltage_command', False, 'motor_sim')
            and _has_endpoints(node, namespace, 'encoder', True, 'motor_sim'))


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
        Real time: the simulator's figures of the loop (``RunMonitor.realtime_figures``).
    recorder_lost : dict
        Samples the recorder lacks, per topic that carries every sample up to the last the
        simulator stepped (``RunMonitor.recorder_lost``); topics with none lost are left out.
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
    recorder_lost: Dict[str, int] = field(default_factory=dict)


class RunMonitor:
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
        self._sim_name = qualified_name(plan.namespace, 'motor_sim')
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
        return sum(process_cpu_seconds(process.pid) for process in self.children.values())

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

    def recorder_lost(self) -> Dict[str, int]:
        """Count the samples the recorder lacks, by topic, up to the simulator's last one.

        Lock-step: every topic of ``SAMPLE_TOPICS`` carries every sample. Real time: the
        simulator's ``encoder`` and ``applied_voltage`` carry every sample it stepped (the
        last one is its final report's ``sample``) and ``ground_truth`` every
        ``realtime.ground_truth_decimation``-th and the last; the estimate, the command and
        the controller's state carry the samples the loop answered, which only the loop's
        own counters tell. A topic absent from the graph (``publish_applied_voltage``
        false) and topics without a loss are left out.
        """
        recorder = self.recorder
        newest = recorder.latest_stamp_ns('encoder')
        last = None if newest is None else round(newest / (self.plan.sample_time_s * 1e9))
        if self.plan.realtime:
            try:
                last = int(self.sim_status['sample'])
            except (KeyError, ValueError):
                pass
        if last is None:
            return {}
        simulator = self.plan.node('motor_sim').parameters
        expected = {name: last + 1 for name in (
            ('encoder', 'applied_voltage') if self.plan.realtime else SAMPLE_TOPICS)}
        if not simulator.get('publish_applied_voltage', SimSettings().publish_applied_voltage):
            del expected['applied_voltage']
        if self.plan.realtime:
            decimation = int(simulator.get('realtime.ground_truth_decimation',
                                           SimSettings().ground_truth_decimation))
            if decimation > 0:
                expected['ground_truth'] = last // decimation + 1 + int(
                    last % decimation != 0 and last == self.plan.final_sample)
        lost = {name: count - recorder.stamps(name) for name, count in expected.items()}
        return {name: count for name, count in lost.items() if count > 0}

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

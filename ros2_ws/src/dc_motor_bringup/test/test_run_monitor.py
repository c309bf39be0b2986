"""What the bring-up says the recorder lost: the simulator's samples a bag lacks, by topic.

A recorder in this process records an encoder stream with two samples missing and one
resent; the run monitor counts, per topic that carries every sample, what the bag lacks up to
the newest sample, in lock-step (every sample topic) and in real time (the simulator's own
topics, ground truth decimated).
"""

from __future__ import annotations

from pathlib import Path
import uuid

from dc_motor_bringup.graph_plan import plan_graph, resolve_scenario
from dc_motor_bringup.recorder import Recorder
from dc_motor_bringup.run_monitor import RunMonitor, SAMPLE_TOPICS
from dc_motor_common.ros_common import SAMPLE_QOS
from dc_motor_testing import joint_state
import pytest
from rclpy.node import Node
from sensor_msgs.msg import JointState

PERIOD_NS = 1_000_000  # the scenario's 1 kHz
LAST = 10  # samples 0..10: 0.01 s
# Published: every sample but 4 and 7, and sample 5 twice (a lock-step resend).
STAMPS = [0, 1, 2, 3, 5, 5, 6, 8, 9, 10]


@pytest.mark.parametrize('realtime', [False, True], ids=['lockstep', 'realtime'])
def test_recorder_lost_counts_the_missing_samples_not_the_resends(
        ros_context, add_node, wait_until, tmp_path: Path, realtime: bool) -> None:
    namespace = '/' + f'lost_{uuid.uuid4().hex[:8]}'
    recorder = add_node(Recorder(tmp_path / 'bag', discover=False, context=ros_context,
                                 namespace=namespace))
    source = add_node(Node('source', context=ros_context, namespace=namespace))
    publisher = source.create_publisher(JointState, 'encoder', SAMPLE_QOS)
    wait_until(lambda: publisher.get_subscription_count() > 0, 'the recorder to match')
    for k in STAMPS:
        publisher.publish(joint_state(k * PERIOD_NS, [0.0], [0.0]))
    wait_until(lambda: recorder.counts()[f'{namespace}/encoder'] == len(STAMPS),
               'every published message in the recorder')
    plan = plan_graph(resolve_scenario('paper_noisy'), LAST * PERIOD_NS / 1e9,
                      realtime=realtime, namespace=namespace)
    assert plan.final_sample == LAST

    lost = RunMonitor(recorder, plan, None, {}).recorder_lost()

    assert lost['encoder'] == 2  # samples 4 and 7; the resent 5 is no new sample
    if realtime:
        # The simulator's own topics: every sample, and ground truth every 10th (0 and 10).
        assert lost == {'encoder': 2, 'applied_voltage': LAST + 1, 'ground_truth': 2}
    else:
        assert lost == {name: 2 if name == 'encoder' else LAST + 1 for name in SAMPLE_TOPICS}

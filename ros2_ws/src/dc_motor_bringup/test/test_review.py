"""review reads the message counts of the topics a bag really carries."""

from pathlib import Path

from dc_motor_bringup.bag_reader import load_recording
from dc_motor_bringup.bag_topics import TYPESTORE
import numpy as np
from rosbags.rosbag2 import Writer


def test_message_counts_list_only_the_topics_with_messages(tmp_path: Path) -> None:
    bag = tmp_path / 'bag'
    types = TYPESTORE.types
    with Writer(bag, version=Writer.VERSION_LATEST) as writer:
        encoder = writer.add_connection('/run/encoder', 'sensor_msgs/msg/JointState',
                                        typestore=TYPESTORE)
        # Subscribed to by the recorder, but nothing came: a connection without a message.
        writer.add_connection('/parameter_events', 'rcl_interfaces/msg/ParameterEvent',
                              typestore=TYPESTORE)
        empty = np.zeros(0)
        for k in range(3):
            stamp = types['builtin_interfaces/msg/Time'](sec=0, nanosec=k * 1_000_000)
            message = types['sensor_msgs/msg/JointState'](
                header=types['std_msgs/msg/Header'](stamp=stamp, frame_id=''),
                name=['motor'], position=np.array([0.1 * k]), velocity=empty, effort=empty)
            writer.write(encoder, k * 1_000_000, bytes(
                TYPESTORE.serialize_cdr(message, 'sensor_msgs/msg/JointState')))
    recording = load_recording(bag)
    assert recording.counts == {'/run/encoder': 3}
    assert recording.namespace == '/run'

"""Bags are Jazzy bags: metadata names the distribution and every topic's offered QoS, so a real
`ros2 bag play` re-offers /<arm>/reflex as transient local (latched) and the rest as volatile."""
import yaml

from capacity_bringup.bag import BagWriter, experiment_topics


def test_metadata_records_distro_and_offered_qos(tmp_path):
    writer = BagWriter(tmp_path / 'bag', experiment_topics(['left_arm', 'right_arm']))
    writer.close()
    meta = yaml.safe_load((tmp_path / 'bag' / 'metadata.yaml').read_text())['rosbag2_bagfile_information']
    assert meta['ros_distro'] == 'jazzy'
    qos = {t['topic_metadata']['name']: t['topic_metadata']['offered_qos_profiles']
           for t in meta['topics_with_message_count']}
    assert len(qos) == len(experiment_topics(['left_arm', 'right_arm']))
    for topic, profiles in qos.items():
        assert len(profiles) == 1 and profiles[0]['reliability'] == 'reliable' and profiles[0]['depth'] == 10
        expected = 'transient_local' if topic.endswith('/reflex') else 'volatile'
        assert profiles[0]['durability'] == expected, topic

"""Bags are Jazzy bags: metadata names the distribution and every topic's offered QoS, so a real
`ros2 bag play` re-offers the latched topics (/<arm>/reflex, /<arm>/robot_description, /object/mass_estimate,
/tf_static) as transient local and the rest as volatile."""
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
        latched = topic.endswith(('/reflex', '/robot_description')) or topic in ('/object/mass_estimate', '/tf_static')
        expected = 'transient_local' if latched else 'volatile'
        assert profiles[0]['durability'] == expected, topic


def test_markers_option_records_the_polytope_markers_and_they_read_back(tmp_path):
    from rclpy.serialization import serialize_message
    from visualization_msgs.msg import Marker, MarkerArray

    from capacity_bringup.bag import read_bag

    arms = ['left_arm', 'right_arm']
    plain = experiment_topics(arms)
    with_markers = experiment_topics(arms, markers=True)
    added = set(with_markers) - set(plain)
    assert set(plain) <= set(with_markers) and len(with_markers) == len(plain) + 3
    assert added == {('/left_arm/force_polytope', 'visualization_msgs/msg/MarkerArray'),
                     ('/right_arm/force_polytope', 'visualization_msgs/msg/MarkerArray'),
                     ('/pair/force_polytope', 'visualization_msgs/msg/MarkerArray')}
    writer = BagWriter(tmp_path / 'bag', with_markers)
    sent = MarkerArray(markers=[Marker(ns='pair_force_polytope', type=Marker.TRIANGLE_LIST)])
    sent.markers[0].header.frame_id = 'left_panda_link0'
    sent.markers[0].points = [sent.markers[0].pose.position] * 3
    writer.write('/pair/force_polytope', 123, serialize_message(sent))
    writer.close()
    got = read_bag(tmp_path / 'bag', ['/pair/force_polytope'])['/pair/force_polytope']
    assert [t for t, _ in got] == [123] and got[0][1] == sent


def test_a_cells_recorder_records_its_namespace_and_the_global_topics():
    """bag_recorder in /cell_b records the cell's topics (the nodes' relative names resolved there) and the
    global /clock, /diagnostics, /tf and /tf_static; in the root namespace the names are the experiment's own."""
    root = dict(experiment_topics(['left_arm', 'right_arm'], markers=True))
    cell = dict(experiment_topics(['left_arm', 'right_arm'], markers=True, namespace='/cell_b'))
    assert {'/load_share', '/left_arm/capacity', '/object/pose', '/pair/force_polytope', '/clock'} <= set(root)
    assert {'/tf', '/tf_static', '/left_arm/robot_description', '/object/mass_estimate'} <= set(root)
    assert set(cell) == {t if t in ('/clock', '/diagnostics', '/tf', '/tf_static') else '/cell_b' + t for t in root}
    assert cell['/cell_b/left_arm/force_setpoint'] == root['/left_arm/force_setpoint']

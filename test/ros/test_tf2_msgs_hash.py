"""The workspace-built tf2_msgs/TFMessage (src/tf2_msgs, built where the system lacks tf2_msgs) is ROS 2 Jazzy's
type: the same type hash as upstream's, in the generated type description and on the wire (what a publisher
announces in discovery, which RViz, Foxglove or tf2 on a real ROS install match against)."""
import json

# ROS 2 Jazzy's tf2_msgs/msg/TFMessage, as `ros2 topic info -v /tf` shows it for robot_state_publisher on a
# Jazzy install (rosidl_generator_type_description's RIHS01: sha256 of the type description with its references).
UPSTREAM_HASH = 'RIHS01_e369d0f05a23ae52508854b66f6aa0437f3449d652e8cbf22d5abe85d020f087'


def test_tfmessage_type_hash_is_upstreams(context):
    from ament_index_python.packages import get_package_share_directory
    from rclpy.node import Node
    from tf2_msgs.msg import TFMessage

    with open(f"{get_package_share_directory('tf2_msgs')}/msg/TFMessage.json") as f:
        hashes = {h['type_name']: h['hash_string'] for h in json.load(f)['type_hashes']}
    assert hashes['tf2_msgs/msg/TFMessage'] == UPSTREAM_HASH

    node = Node('tf2_msgs_hash_probe', context=context, start_parameter_services=False, enable_rosout=False)
    try:
        node.create_publisher(TFMessage, 'tf2_msgs_hash_probe/tf', 1)
        infos = node.get_publishers_info_by_topic('/tf2_msgs_hash_probe/tf')
        assert [str(i.topic_type_hash) for i in infos] == [UPSTREAM_HASH]
    finally:
        node.destroy_node()

"""The shipped params files apply unchanged in a cell's namespace: every node gets, under /cell_b, exactly
the parameters it gets in the root namespace (rcl's own matching of the files' keys, through rclpy)."""
import pytest

from capacity_testing import CONFIG

NODES = [('capacity.yaml', 'left_arm', 'capacity_node'), ('capacity.yaml', 'right_arm', 'capacity_node'),
         ('polytope_markers.yaml', 'left_arm', 'polytope_markers'),
         ('polytope_markers.yaml', 'right_arm', 'polytope_markers'),
         ('posture.yaml', 'left_arm', 'posture_node'), ('posture.yaml', 'right_arm', 'posture_node'),
         ('load_sharing.yaml', '', 'load_sharing_node')]


def _parameters(path, namespace, name):
    import rclpy
    from rclpy.node import Node

    context = rclpy.Context()
    rclpy.init(context=context, args=['--ros-args', '-r', f'__ns:={namespace}', '--params-file', str(path)])
    try:
        node = Node(name, context=context, automatically_declare_parameters_from_overrides=True)
        values = {k: v.value for k, v in node.get_parameters_by_prefix('').items()}
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)
    return values


@pytest.mark.parametrize('params_file, arm, name', NODES)
def test_params_file_applies_in_a_cell_namespace(params_file, arm, name):
    root = _parameters(CONFIG / params_file, f'/{arm}', name)
    cell = _parameters(CONFIG / params_file, f'/cell_b/{arm}'.rstrip('/'), name)
    assert len(root) > 5, root      # the file's values, not just the defaults
    assert cell == root
    if 'base_frame' in root:        # the per-arm section, not only /**
        assert root['base_frame'] == f'{arm.split("_")[0]}_panda_link0'

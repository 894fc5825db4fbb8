"""The simulated cell's TF in the bag: every marker's frame connects to world, and the tree is the robots'.

Oracles: the capacity node's forward kinematics (pinocchio on the URDF, ArmCapacity.tcp_pose in the base frame)
against the TF chain base -> TCP that the simulation publishes from MuJoCo at the same stamp; the object's TF
against /object/pose.
"""
import numpy as np
import pytest

from test_experiment import bag_messages

pytestmark = pytest.mark.slow
ARMS = ('left_arm', 'right_arm')


def _quat_matrix(q):
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _stamp(h):
    return h.stamp.sec * 1_000_000_000 + h.stamp.nanosec


@pytest.fixture(scope='module')
def bag(experiment_runs):
    """The default experiment's adaptive run (markers on, 2.5 s; experiment/conftest.py, shared with
    test_experiment.py)."""
    out, _ = experiment_runs['both']
    return out / 'adaptive'


def _tree(bag):
    """{stamp: {child: (parent, T)}} with the static edges in every stamp."""
    static = {}
    for msg in bag_messages(bag, '/tf_static'):
        for tf in msg.transforms:
            static[tf.child_frame_id] = (tf.header.frame_id, tf.transform)
    trees = {}
    for msg in bag_messages(bag, '/tf'):
        for tf in msg.transforms:
            trees.setdefault(_stamp(tf.header), dict(static))[tf.child_frame_id] = (tf.header.frame_id, tf.transform)
    return static, trees


def _matrix(transform):
    T = np.eye(4)
    r, t = transform.rotation, transform.translation
    T[:3, :3] = _quat_matrix((r.w, r.x, r.y, r.z))
    T[:3, 3] = (t.x, t.y, t.z)
    return T


def _pose(tree, frame, root):
    """root_T_frame by walking parents; None if frame does not reach root."""
    T = np.eye(4)
    seen = set()
    while frame != root:
        if frame not in tree or frame in seen:
            return None
        seen.add(frame)
        parent, transform = tree[frame]
        T = _matrix(transform) @ T
        frame = parent
    return T


def test_every_marker_frame_is_in_the_tree_and_reaches_world(bag):
    static, trees = _tree(bag)
    assert {'left_panda_link0', 'right_panda_link0'} <= set(static)
    tree = trees[max(trees)]
    frames = set()
    for topic in [f'/{arm}/force_polytope' for arm in ARMS] + ['/pair/force_polytope']:
        msgs = bag_messages(bag, topic)
        assert msgs, topic
        frames |= {m.header.frame_id for msg in msgs for m in msg.markers}
    frames |= {m.header.frame_id for arm in ARMS for m in bag_messages(bag, f'/{arm}/capacity')}
    assert frames and all(_pose(tree, f, 'world') is not None for f in frames), frames


def test_the_tcp_and_the_object_in_tf_are_the_robots(bag):
    _, trees = _tree(bag)
    checked = 0
    for arm in ARMS:
        for cap in bag_messages(bag, f'/{arm}/capacity'):
            tree = trees.get(_stamp(cap.header))
            if tree is None:
                continue
            prefix = cap.header.frame_id[:-len('panda_link0')]
            T = _pose(tree, prefix + 'panda_hand_tcp', cap.header.frame_id)
            p, o = cap.tcp_pose.position, cap.tcp_pose.orientation
            np.testing.assert_allclose(T[:3, 3], (p.x, p.y, p.z), atol=1e-9)
            np.testing.assert_allclose(T[:3, :3], _quat_matrix((o.w, o.x, o.y, o.z)), atol=1e-9)
            checked += 1
    assert checked >= 20
    for pose in bag_messages(bag, '/object/pose')[::5]:
        T = _pose(trees[_stamp(pose.header)], 'object', 'world')
        p = pose.pose.position
        np.testing.assert_allclose(T[:3, 3], (p.x, p.y, p.z), atol=1e-9)


def test_each_arms_robot_description_is_drawn_on_the_tf(bag):
    """/<arm>/robot_description: the arm's URDF with its links named as its TF frames; loaded as a robot model it
    puts the TCP where the TF does."""
    import pinocchio as pin

    import capacity_core

    _, trees = _tree(bag)
    caps = {arm: bag_messages(bag, f'/{arm}/capacity') for arm in ARMS}
    for arm in ARMS:
        [description] = bag_messages(bag, f'/{arm}/robot_description')
        prefix = caps[arm][0].header.frame_id[:-len('panda_link0')]
        robot = capacity_core.load_arm(urdf_xml=description.data, tip_frame=prefix + 'panda_hand_tcp')
        links = {f.name for f in robot.model.frames if f.type == pin.FrameType.BODY}
        tree = trees[max(trees)]
        frames = {f for f in tree if f.startswith(prefix)}
        assert frames and frames <= links, frames - links
        states = {s.header.stamp.sec * 10**9 + s.header.stamp.nanosec: s
                  for s in bag_messages(bag, f'/{arm}/joint_states')}
        stamp = max(t for t in trees if t in states)
        q = capacity_core.joint_positions_from_names(robot, states[stamp].name, states[stamp].position)
        data = robot.create_data()
        pin.framesForwardKinematics(robot.model, data, q)
        T = _pose(trees[stamp], prefix + 'panda_hand_tcp', prefix + 'panda_link0')
        np.testing.assert_allclose(data.oMf[robot.tip_frame_id].translation, T[:3, 3], atol=1e-9)


def test_the_shipped_rviz_and_foxglove_views_name_what_the_bag_has(bag):
    """config/viz: every topic the RViz config and the Foxglove layout display is recorded in a run's bag (with
    messages), every plotted field exists, and their fixed frame is the TF tree's root. (Neither tool installs from
    PyPI here: this checks the files against the data, not the tools' rendering.)"""
    import json

    import yaml

    from capacity_bringup.bag import read_bag
    from capacity_testing import CONFIG

    data = read_bag(bag)
    rviz = yaml.safe_load((CONFIG / 'viz' / 'capacity.rviz').read_text())['Visualization Manager']
    topics = [d['Topic']['Value'] for d in rviz['Displays'] if 'Topic' in d]
    topics += [d['Description Topic']['Value'] for d in rviz['Displays'] if 'Description Topic' in d]
    layout = json.loads((CONFIG / 'viz' / 'capacity.foxglove.json').read_text())
    panels = layout['configById']
    topics += list(panels['3D!cell']['topics'])
    plotted = [p['value'] for cfg in panels.values() for p in cfg.get('paths', [])]
    for topic in topics:
        assert data.get(topic), topic
    for path in plotted:
        topic, field = path.split('.', 1)
        msg = data[topic][-1][1]
        for part in field.replace('[', '.[').split('.'):
            msg = msg[int(part[1:-1])] if part.startswith('[') else getattr(msg, part)
        assert isinstance(msg, float), path
    _, trees = _tree(bag)
    tree = trees[max(trees)]
    roots = {parent for parent, _ in tree.values() if parent not in tree}
    assert roots == {rviz['Global Options']['Fixed Frame']} == {panels['3D!cell']['followTf']}

"""plot_run / plot_comparison on a synthetic bag written by the test (rosbag2 MCAP via BagWriter).

The bag is a 5 s 'optimal' run at 40 Hz with known contents: the operator's target holds at four
places, the left arm is below 0.5 G for t < 1.2 s, the pair is below G in [3.2, 3.6) s, and at
t = 2.0 s the left arm's torque reflex and the supervisor's stop of the right arm happen together;
the joint efforts are 0 from then on.
"""
import subprocess
import sys

import numpy as np
import pytest

from capacity_testing import REPO

ARMS = ('left_arm', 'right_arm')
JOINTS = [f'panda_joint{i}' for i in range(1, 8)]
RATE = 40.0
DURATION = 5.0
DEMAND = 117.72
REFLEX_T = 2.0
# target: hold A [0, 1], move, hold B [1.5, 2.5], move, hold C [3, 3.5], move, hold D [4, 5]
PLACES = np.array([[0.45, -0.25, 0.22], [0.45, 0.0, 0.35], [0.35, 0.08, 0.22], [0.42, 0.27, 0.28]])
HOLDS = [(0.0, 1.0), (1.5, 2.5), (3.0, 3.5), (4.0, 5.0)]


def _target(t):
    for k, (a, b) in enumerate(HOLDS):
        if a <= t <= b:
            return PLACES[k]
        if k + 1 < len(HOLDS) and b < t < HOLDS[k + 1][0]:
            s = (t - b) / (HOLDS[k + 1][0] - b)
            return PLACES[k] + s * (PLACES[k + 1] - PLACES[k])
    return PLACES[-1]


def _capacities(t):
    left = 50.0 if t < 1.2 else 90.0
    right = 110.0
    if 3.2 <= t < 3.6:
        left, right = 55.0, 55.0          # F_max = 110 N < G
    return left, right


def write_bag(path, strategy='optimal', reflex=True, load_share=True):
    from builtin_interfaces.msg import Time
    from capacity_msgs.msg import LoadShare, ReflexEvent
    from geometry_msgs.msg import PoseStamped, WrenchStamped
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from capacity_bringup.bag import BagWriter, experiment_topics

    writer = BagWriter(path, experiment_topics(ARMS))
    for k in range(int(round(DURATION * RATE)) + 1):
        t_ns = int(round(k * 1e9 / RATE))
        t = t_ns * 1e-9
        stamp = Time(sec=t_ns // 1_000_000_000, nanosec=t_ns % 1_000_000_000)

        def put(topic, msg):
            writer.write(topic, t_ns, serialize_message(msg))

        put('/clock', Clock(clock=stamp))
        caps = _capacities(t)
        if load_share:
            share = LoadShare(strategy=strategy, arms=list(ARMS), demand=DEMAND, feasible=True)
            share.header.stamp = stamp
            share.capacities = list(caps)
            share.shares = [c / sum(caps) for c in caps]
            share.setpoints = [s * DEMAND for s in share.shares]
            share.total_capacity = float(sum(caps))
            share.carriable_mass = float(sum(caps) / 9.81)
            put('/load_share', share)
        for topic, p in (('/object/pose', _target(t)), ('/object/target_pose', _target(t))):
            pose = PoseStamped()
            pose.header.stamp = stamp
            pose.header.frame_id = 'world'
            pose.pose.position.x, pose.pose.position.y, pose.pose.position.z = (float(v) for v in p)
            pose.pose.orientation.w = 1.0
            put(topic, pose)
        op = WrenchStamped()
        op.header.stamp = stamp
        op.wrench.force.z = 5.0 if t < REFLEX_T else 40.0
        put('/object/operator_wrench', op)
        for i, arm in enumerate(ARMS):
            on = not (reflex and t >= REFLEX_T)
            js = JointState(name=JOINTS, position=[0.0] * 7, velocity=[0.0] * 7, effort=[20.0 + i] * 7)
            js.header.stamp = stamp
            put(f'/{arm}/joint_states', js)     # torque sensors: non-zero under the brakes too
            cmd = JointState(name=JOINTS, effort=[(10.0 + i) if on else 0.0] * 7)
            cmd.header.stamp = stamp
            put(f'/{arm}/commanded_torque', cmd)
        if reflex and k == int(REFLEX_T * RATE):
            for arm, joint, demanded, limit, reason in (
                    ('left_arm', 'panda_joint2', -93.5, -87.0, 'torque_limit'),
                    ('right_arm', '', 0.0, 0.0, 'supervisor')):
                ev = ReflexEvent(arm=arm, joint=joint, demanded=demanded, limit=limit, reason=reason)
                ev.header.stamp = stamp
                put(f'/{arm}/reflex', ev)
    writer.close()
    return path


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    return write_bag(tmp_path_factory.mktemp('plot') / 'optimal')


@pytest.fixture(scope='module')
def figure(bag):
    import matplotlib.pyplot as plt

    from capacity_bringup.plot import make_figure

    fig = make_figure(bag)
    fig.canvas.draw()
    yield fig
    plt.close(fig)


def _panels(fig):
    """top, middle, bottom (the axes sharing x; the twin is extra)."""
    main = [ax for ax in fig.axes if ax.get_ylabel() != 'carriable mass [kg]']
    return sorted(main, key=lambda ax: -ax.get_position().y0)


def _legend_texts(ax):
    legend = ax.get_legend()
    return [t.get_text() for t in legend.get_texts()] if legend else []


def _by_gid(artists, gid):
    return [a for a in artists if a.get_gid() == gid]


def test_top_panel_says_setpoint_and_shows_what_the_arm_really_does(figure):
    top, _, _ = _panels(figure)
    labels = _legend_texts(top)
    for i, arm in enumerate(ARMS, 1):
        assert f'$f_{i}$ setpoint ({arm})' in labels
        assert any(f'$f_{i}$ applied: motors off' in lab and arm in lab for lab in labels), labels
    assert not any('applied force' in lab for lab in labels)
    assert any('operator' in lab for lab in labels)
    assert top.get_ylabel() == 'vertical hand force [N]'
    # the setpoint line stops at the reflex; after it the arm applies 0 N (joint effort 0)
    left = next(line for line in top.lines if line.get_label() == '$f_1$ setpoint (left_arm)')
    assert max(left.get_xdata()) == pytest.approx(REFLEX_T)
    np.testing.assert_allclose(left.get_ydata()[0], 50.0 / 160.0 * DEMAND)
    off = _by_gid(top.lines, 'motors-off')
    assert len(off) == 2
    for line in off:
        assert min(line.get_xdata()) == pytest.approx(REFLEX_T)
        assert max(line.get_xdata()) == pytest.approx(DURATION)
        assert np.all(np.asarray(line.get_ydata()) == 0.0)
    operator = next(line for line in top.lines if 'operator' in line.get_label())
    assert operator.get_ydata()[-1] == pytest.approx(40.0)


def test_simultaneous_reflex_and_supervisor_share_one_label(figure):
    top, middle, bottom = _panels(figure)
    labels = _by_gid(top.texts, 'reflex-label')
    assert len(labels) == 1
    text = labels[0].get_text()
    assert 't = 2.000 s' in text and 'left_arm reflex, panda_joint2' in text
    assert 'right_arm stopped by the supervisor' in text
    for ax in (top, middle, bottom):    # a solid reflex line and a dashed supervisor line per panel
        styles = sorted(line.get_linestyle() for line in _by_gid(ax.lines, 'reflex-marker'))
        assert styles == ['-', '--']
    legend = _legend_texts(top)
    assert any(lab.startswith('reflex') for lab in legend)
    assert any(lab.startswith('supervisor stop') for lab in legend)


def test_pose_markers_where_the_target_stops(figure):
    top, middle, bottom = _panels(figure)
    for ax in (top, middle, bottom):
        xs = [line.get_xdata()[0] for line in _by_gid(ax.lines, 'pose-marker')]
        np.testing.assert_allclose(xs, [a for a, _ in HOLDS], atol=1e-9)
    names = [t.get_text() for t in _by_gid(top.texts, 'pose-label')]
    assert names == ['pose 1', 'pose 2', 'pose 3', 'pose 4']


def test_capacity_panel_bands_and_legend_outside(figure, tmp_path):
    _, middle, _ = _panels(figure)
    labels = _legend_texts(middle)
    for expected in ('$F_{max} = \\sum_i f_{i,max}$', '0.5 G', 'G = M g', '0.5 G infeasible for an arm',
                     'after the pair stopped: arms on their brakes'):
        assert expected in labels, labels
    # the pair stopped at 2.0 s: the capacities after it are grey and no band says the stopped pair could not
    # carry (the synthetic F_max < G in [3.2, 3.6) is after the stop); only the left arm's start is banded
    assert not _by_gid(middle.patches, 'pair-infeasible')
    [half] = _by_gid(middle.patches, 'half-infeasible')
    assert half.get_bbox().x1 == pytest.approx(1.2)
    grey = _by_gid(middle.lines, 'stopped-capacity')
    assert len(grey) == 3 and all(line.get_xdata()[0] <= REFLEX_T + 1e-9 for line in grey)
    # without the reflex the same capacities are bands, both of them
    import matplotlib.pyplot as plt

    from capacity_bringup.plot import make_figure

    running = make_figure(write_bag(tmp_path / 'running', reflex=False))
    try:
        _, mid, _ = _panels(running)
        [pair] = _by_gid(mid.patches, 'pair-infeasible')
        box = pair.get_bbox()          # axvspan: a Rectangle in data x, axes y
        assert (box.x0, box.x1) == (pytest.approx(3.2), pytest.approx(3.6))
        assert len(_by_gid(mid.patches, 'half-infeasible')) == 2      # left arm at the start, both in [3.2, 3.6)
        assert 'G > $F_{max}$: the pair cannot carry' in _legend_texts(mid)
        assert not _by_gid(mid.lines, 'stopped-capacity')
    finally:
        plt.close(running)
    # every legend sits right of every panel: nothing (F_max included) is covered
    renderer = figure.canvas.get_renderer()
    right = max(ax.get_window_extent(renderer).x1 for ax in _panels(figure))
    for ax in figure.axes:
        if ax.get_legend() is not None:
            assert ax.get_legend().get_window_extent(renderer).x0 >= right - 1e-6


def test_bottom_shares_and_carriable_mass_twin(figure):
    _, _, bottom = _panels(figure)
    twins = [ax for ax in figure.axes if ax.get_ylabel() == 'carriable mass [kg]']
    assert len(twins) == 1
    mass = next(line for line in twins[0].lines if line.get_label().startswith('carriable mass'))
    assert mass.get_ydata()[0] == pytest.approx(160.0 / 9.81)
    labels = _legend_texts(bottom)
    assert '$\\lambda_1$ (left_arm)' in labels and '$\\lambda_2$ (right_arm)' in labels
    assert any(lab.startswith('carriable mass') for lab in labels)


def test_title_says_each_thing_once(figure):
    title = figure._suptitle.get_text()
    assert title.count('optimal') == 1
    assert 'G = M g = 117.7 N' in title and 'reflex at t = 2.000 s' in title


def test_adaptive_has_no_twin_and_no_reflex_marks(tmp_path):
    import matplotlib.pyplot as plt

    from capacity_bringup.analysis import load_run
    from capacity_bringup.plot import make_figure, plot_run

    bag = write_bag(tmp_path / 'adaptive', strategy='adaptive', reflex=False)
    fig = make_figure(load_run(bag))          # a RunSeries, as the experiment passes it
    try:
        assert not [ax for ax in fig.axes if ax.get_ylabel() == 'carriable mass [kg]']
        top = _panels(fig)[0]
        assert not _by_gid(top.texts, 'reflex-label') and not _by_gid(top.lines, 'motors-off')
        assert not any('after the stop' in lab for lab in _legend_texts(top))
        assert 'no reflex' in fig._suptitle.get_text()
    finally:
        plt.close(fig)
    out = plot_run(load_run(bag), tmp_path / 'adaptive.png')
    assert out.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'


def test_plot_comparison(bag, tmp_path):
    import matplotlib.pyplot as plt

    from capacity_bringup.analysis import load_run
    from capacity_bringup.plot import make_comparison_figure, plot_comparison

    adaptive = write_bag(tmp_path / 'adaptive', strategy='adaptive', reflex=False)
    bags = {'adaptive': load_run(adaptive), 'optimal': bag}
    out = plot_comparison(bags, tmp_path / 'comparison.png')
    assert out == tmp_path / 'comparison.png'
    assert out.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and out.stat().st_size > 20_000
    fig = make_comparison_figure(bags)
    try:
        panels = [ax for ax in fig.axes if ax.get_ylabel() != 'carriable mass [kg]']
        assert len(panels) == 6
        titles = [ax.get_title() for ax in panels if ax.get_title()]
        assert [t.split('\n')[0] for t in titles] == ['adaptive', 'optimal']
        assert len([ax for ax in fig.axes if ax.get_ylabel() == 'carriable mass [kg]']) == 1
        assert sum(len(_by_gid(ax.texts, 'reflex-label')) for ax in panels) == 1
    finally:
        plt.close(fig)
    with pytest.raises(ValueError):
        plot_comparison({}, tmp_path / 'none.png')


def test_pose_markers_and_reflex_groups_units():
    from capacity_bringup.plot import pose_markers, reflex_groups

    t = np.arange(0, 3.0, 0.025)
    x = np.where(t < 1.0, 0.0, np.where(t < 1.5, t - 1.0, np.where(t < 2.0, 0.5 - (t - 1.5), 0.0)))
    x[t > 2.5] = 0.2
    pos = np.stack((x, 0 * x, 0 * x), axis=1)
    # back at the start (same number), then a stop shorter than min_hold is no pose
    assert [m[2] for m in pose_markers(t, pos)] == ['pose 1', 'pose 1', 'pose 2']
    events = [{'time': 1.0, 'reason': 'supervisor'}, {'time': 1.0, 'reason': 'torque_limit'},
              {'time': 1.05, 'reason': 'torque_limit'}, {'time': 3.0, 'reason': 'torque_limit'}]
    groups = reflex_groups(events, tol=0.1)
    assert [len(g) for g in groups] == [3, 1]
    assert groups[0][0]['reason'] == 'torque_limit'       # the cause first, the supervisor after


# --- command line ------------------------------------------------------------------------------

def _plot_run(*args):
    return subprocess.run(['ros2', 'run', 'capacity_bringup', 'plot_run', *map(str, args)],
                          capture_output=True, text=True, timeout=120, cwd=REPO)


def test_command_line_writes_the_png(bag, tmp_path):
    out = tmp_path / 'fig.png'
    result = _plot_run(bag, out)
    assert result.returncode == 0, result.stderr
    assert result.stdout.strip() == str(out)
    assert out.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n' and out.stat().st_size > 50_000


@pytest.mark.parametrize('case', ['missing bag', 'missing folder', 'not a bag', 'no load_share', 'format'])
def test_command_line_bad_input_one_line_exit_2(case, bag, tmp_path):
    args = {
        'missing bag': (tmp_path / 'nope', tmp_path / 'out.png'),
        'missing folder': (bag, tmp_path / 'no' / 'such' / 'dir' / 'out.png'),
        'not a bag': ((tmp_path / 'empty').mkdir() or tmp_path / 'empty', tmp_path / 'out.png'),
        'no load_share': (write_bag(tmp_path / 'bare', load_share=False), tmp_path / 'out.png'),
        'format': (bag, tmp_path / 'out.xyz'),
    }[case]
    result = _plot_run(*args)
    assert result.returncode == 2, (result.stdout, result.stderr)
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('plot_run: error: '), result.stderr
    assert 'Traceback' not in result.stderr
    assert not (tmp_path / 'out.png').exists()


def test_main_usage():
    from capacity_bringup.plot import main

    assert main([]) == 2
    assert main(['a', 'b', 'c']) == 2
    assert main(['--help']) == 0


if __name__ == '__main__':
    sys.exit(pytest.main([__file__, '-v']))

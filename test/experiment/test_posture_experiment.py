"""`run_experiment --posture` in lockstep: the posture nodes act (the weak arm's capacity rises at a
held pose) and two runs give the same trajectory, because the sim waits for every arm's posture target
at each boundary (wait_for_posture_targets) as it does for the setpoints."""
import pytest

from capacity_testing import run_experiments

pytestmark = pytest.mark.slow
ARMS = ('left_arm', 'right_arm')


def run_posture_experiments(outs):
    """The runs go side by side, each in its own ROS domain (capacity_testing.run_experiments)."""
    # --no-markers: nothing here reads them (the bags' markers: test_experiment.py)
    run_experiments(outs, '--strategy', 'adaptive', '--posture', '--duration', '2.0', '--no-markers', '--no-figures')
    return [out / 'adaptive' for out in outs]


def messages(bag, topic):
    from capacity_bringup.bag import read_bag

    return [m for _, m in read_bag(bag, topics=[topic]).get(topic, [])]


def test_posture_runs_raise_the_weak_arm_and_reproduce(tmp_path):
    bags = run_posture_experiments([tmp_path / f'run{k}' for k in (1, 2)])
    # At pose 1 the left arm is the weak one (50 N < G/2 at the fixed posture); its posture node
    # moves the elbow in the null space up the capacity gradient while the object is held.
    caps = [m.max_force for m in messages(bags[0], '/left_arm/capacity')]
    assert len(caps) >= 2.0 * 40
    assert caps[-1] > caps[0] + 2.0, (caps[0], caps[-1])
    for arm in ARMS:
        runs = [[(m.header.stamp.sec, m.header.stamp.nanosec, tuple(m.position), tuple(m.velocity))
                 for m in messages(bag, f'/{arm}/joint_states')] for bag in bags]
        assert len(runs[0]) == len(runs[1]) >= 2.0 * 40
        assert runs[0] == runs[1], arm

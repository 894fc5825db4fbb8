"""The experiment runs that test files of this folder share (one run per scenario, read from its bags)."""
import pytest

from capacity_testing import grasp_file, run_experiments, spare_domain


@pytest.fixture(scope='session')
def experiment_runs(tmp_path_factory):
    """Side by side (each in its own ROS domain): the default experiment (markers on) of both strategies 2.5 s at
    pose 1 (the left arm holds less than half the weight there: 50 N < 58.9 N), which test_experiment.py and
    test_tf.py read; the weak grip's adaptive run of test_weak_grip_fails_the_run_with_its_grasp and the weak
    fixture's of test_fixture_below_the_commanded_wrench_fails_the_run_with_overload. run_tests.sh's shards run the
    files that share it in one process (capacity_testing.SHARED_RUN_FILES), so it runs once."""
    from concurrent.futures import ThreadPoolExecutor

    out = tmp_path_factory.mktemp('experiment')
    weak = tmp_path_factory.mktemp('weak_grip')
    short = ('--strategy', 'adaptive', '--duration', '0.5', '--no-markers', '--no-figures', '--object')
    shorts = [(weak / 'weak', (*short, grasp_file(weak, 'weak', 'parallel_gripper', grip_force=20.0))),
              (weak / 'overload', (*short, grasp_file(weak, 'fixture_2nm', 'fixture', moment_max=[2.0, 2.0, 2.0])))]
    # the short runs one after the other in the spare domain, beside the long one (in the session's)
    with ThreadPoolExecutor(2) as pool:
        long_run = pool.submit(run_experiments, [(out, ('--duration', '2.5'))])
        short_runs = pool.submit(lambda: [run_experiments([run], domain=spare_domain(1))[0] for run in shorts])
        both, (weak_result, overload_result) = long_run.result()[0], short_runs.result()
    return {'both': (out, both), 'weak': (weak / 'weak', weak_result),
            'overload': (weak / 'overload', overload_result)}

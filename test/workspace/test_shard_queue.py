"""run_tests.sh's shards (test/conftest.py --shard-queue): parallel pytest processes claiming whole test files from
one queue run every test exactly once, each file in one process, the longest file first."""
import os
import re
import subprocess
import sys

from capacity_testing import FILE_SECONDS, REPO, SHARED_RUN_FILES, longest_first

TEST_DIR = REPO / 'test'
# small ROS-free files, so the processes below take a few seconds
FILES = ['core/test_ellipsoid.py', 'core/test_geometry.py', 'core/test_grasp.py']


def test_parallel_processes_run_every_test_once_each_file_in_one_process(tmp_path):
    queue = tmp_path / 'queue'
    queue.mkdir()       # as run_tests.sh's, there before the processes start
    cmd = [sys.executable, '-m', 'pytest', '-v', '-p', 'no:cacheprovider', f'--shard-queue={queue}', *FILES]
    procs = [subprocess.Popen(cmd, cwd=TEST_DIR, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
             for _ in range(2)]
    outputs = [p.communicate(timeout=120)[0] for p in procs]
    assert all(p.returncode in (0, 5) for p in procs), outputs
    ran = [set(re.findall(r'^(\S+::.*) PASSED', out, re.M)) for out in outputs]
    # each process collected every test (passed + deselected), and every one ran in exactly one process
    collected = {sum(int(n) for n in re.findall(r'(\d+) (?:passed|deselected)', out.splitlines()[-1]))
                 for out in outputs}
    assert len(collected) == 1, outputs
    total = collected.pop()
    assert total > 20 and len(set().union(*ran)) == sum(map(len, ran)) == total, outputs
    files = [{node.split('::')[0] for node in r} for r in ran]
    assert all(not (a & b) for k, a in enumerate(files) for b in files[k + 1:]), files
    # the claims: one marker per file in the queue
    assert sorted(os.listdir(queue)) == sorted(f.replace('/', '__') for f in FILES)


def test_the_longest_file_is_claimed_first_with_the_files_sharing_its_run():
    slow = max(FILE_SECONDS, key=FILE_SECONDS.get)
    assert longest_first(['core/test_grasp.py', slow, 'core/test_geometry.py']) == [
        [slow], ['core/test_geometry.py'], ['core/test_grasp.py']]
    for follower, lead in SHARED_RUN_FILES.items():
        units = longest_first(['core/test_grasp.py', follower, lead])
        assert [lead, follower] in units and len(units) == 2

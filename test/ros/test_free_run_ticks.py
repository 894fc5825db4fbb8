"""Free run, as launch_scripts/run_sim.sh starts it: the capacity nodes (trigger stamp_grid) publish one
ArmCapacity per 25 ms of the joint states' stamps, from the sim's 200 Hz samples, so the stamps are 25 ms
apart. A 40 Hz timer on the sim's /clock gave 0-38 ms: a 25 ms timer on a 10 ms clock (20 / 30 ms), and
/clock delivered in bunches on a loaded machine (the tick then takes a later sample)."""
from collections import Counter

import pytest

from capacity_testing import CONFIG

pytestmark = pytest.mark.slow


def test_free_run_capacity_stamps_are_25_ms_apart(processes, ros):
    from capacity_msgs.msg import ArmCapacity

    # the arms stay braked (no load-sharing node): the joint states and /clock flow once startup_timeout passed
    processes.ros2_run('dual_arm_sim', 'dual_panda_sim', '-p', 'duration:=0', '-p', 'startup_timeout:=1.0')
    processes.ros2_run('capacity_ros', 'capacity_node', '-r', '__ns:=/left_arm', '--params-file',
                       CONFIG / 'capacity.yaml', '-p', 'use_sim_time:=true', '-p', 'trigger:=stamp_grid')
    stamps = []
    ros.node.create_subscription(ArmCapacity, '/left_arm/capacity',
                                 lambda m: stamps.append(m.header.stamp.sec * 10**9 + m.header.stamp.nanosec), 100)
    assert ros.spin_until(lambda: len(stamps) >= 88, 90.0), processes.dump()
    steady = stamps[8:]        # past the first 0.2 s, while the subscriptions complete their discovery
    intervals_ms = Counter((b - a) / 1e6 for a, b in zip(steady, steady[1:]))
    # Exactly 25 ms: the sample of each tick. On this loaded 2-core machine a capacity node stalled longer
    # than the 250 ms its joint-state queue holds (seen: 475 ms) loses that stretch's samples and takes the
    # next ones (seen: 70 + 5 ms, once in 80); with the /clock timer 0-40 % of the intervals were 25 ms.
    assert [s for s in steady if s % 5_000_000] == [], intervals_ms      # every stamp one of the sim's samples
    assert intervals_ms[25.0] >= 0.9 * sum(intervals_ms.values()), intervals_ms

"""Seeded random operator paths with the adaptive split: classified before the run, then simulated.

Every path whose pair capacity covers the 12 kg weight (with COVER_HEADROOM) must end without a
reflex and with every commanded torque within its limit; every path that the pair cannot carry must
have been detected ahead (split_load(...).feasible false along the path) and its reflex explained
by that prediction. The table is printed (pytest -s, or test/benchmarks/report_reliability.py).
"""
import numpy as np
import pytest

from reliability_util import COVER_HEADROOM, format_table, run_random, verdict

COUNT = 24     # seeds 0..23: 24 paths of 3 poses, 9.6 s each (about 20 s in all)
#: N, how far a simulated arm's capacity at the end of a hold may be from the prediction (see the test)
HOLD_END_ATOL = 4.0


@pytest.fixture(scope='module')
def runs(sim_config, panda):
    """(RandomScenario, PathClass, RunResult) of each seed: each run until its end or until a reflex has stopped
    both arms (what follows, the braked arms holding, changes nothing the tests read: no event, no torque)."""
    from capacity_bringup.random_scenarios import classify, random_scenarios

    rows = []
    for rs in random_scenarios(COUNT, 0, sim_config):
        pc = classify(sim_config, rs.scenario, capacities=rs.capacities)    # the generator's check, every 50 ms
        rows.append((rs, pc, run_random(sim_config, rs, panda, until_stopped=True)))
    print('\n' + format_table(rows))
    return rows


def test_generator_is_seeded_and_every_pose_is_reachable(sim_config, runs):
    from capacity_bringup.random_scenarios import (WORKSPACE, _Kinematics, pose_reachable,
                                               random_scenario)

    assert len(runs) >= 20
    again = random_scenario(runs[3][0].seed, sim_config)
    assert again.raw == runs[3][0].raw                       # same seed, same path
    assert len({rs.to_yaml() for rs, _, _ in runs}) == len(runs)   # different seeds, different paths
    kin = _Kinematics(sim_config)
    for rs, pc, _ in runs:
        for pos, rpy in rs.poses:
            for axis, v in zip('xyz', pos):
                assert WORKSPACE[axis][0] <= v <= WORKSPACE[axis][1]
            assert pose_reachable(kin, pos, rpy), (rs.seed, pos, rpy)
        # the warm-started IK followed the whole path: capacities at every 50 ms sample
        assert np.all(np.isfinite(pc.capacities.path.total))
        assert pc.capacities.path.t[-1] == pytest.approx(rs.scenario.duration)
    kinds = [verdict(pc) for _, pc, _ in runs]
    # both branches are exercised by the seeds (a generator change that loses one fails here)
    assert kinds.count('covered') >= 10 and kinds.count('INFEASIBLE') >= 3, kinds


def test_covered_paths_end_without_reflex_and_within_every_limit(runs):
    covered = [(rs, pc, r) for rs, pc, r in runs if pc.covers(COVER_HEADROOM)]
    assert covered
    for rs, pc, r in covered:
        assert r.reflexes == [], (rs.seed, r.reflexes)
        assert r.grasp_failures == {}, (rs.seed, r.grasp_failures)      # the hands held the box (no slip, overload)
        assert r.peak_ratio <= 1.0 and r.peak_applied_ratio <= 1.0, (rs.seed, r.peak_ratio)
        assert r.split_infeasible_updates == 0, rs.seed      # LoadShare.feasible all along
        assert r.max_object_error < 0.05, (rs.seed, r.max_object_error)
        # the most loaded joint works at about G / F_max of its reserve: a smaller pair ratio
        # leaves less, never more (a loose sanity bound on the classification)
        assert r.peak_ratio > 0.5


def test_predicted_capacities_are_what_the_simulated_arms_have(runs):
    """The classification is made at the IK-settled configurations; the simulated arms, at the
    end of each hold, have those capacities (so 'ahead of time' predicts the run).

    Compared: each arm's predicted capacity at the null-space fixed point of a pose against the simulated
    arm's at the 40 Hz update nearest the end of that pose's hold (0.6 s for the first pose, 1.0 s after
    each 3.5 s move). After a move the redundant joint is still converging on the fixed point (posture
    gains of a few Nm/rad), so the two differ by a few N: at most 2.96 N on seeds 0..23 (seed 17's right
    arm at the end of its last hold). The bound, 4 N per arm, leaves 1 N for platform differences and keeps
    the pair's error (8 N, 6.8 % of G) inside COVER_HEADROOM (10 % of G), which the covered verdict rests on."""
    for rs, pc, r in runs:
        if r.reflexes:
            continue
        times = np.array([t for t, _ in r.capacity_log])
        for pose in pc.capacities.poses:
            k = int(np.argmin(np.abs(times - pose.time)))
            for arm, c in pose.capacity.items():
                assert r.capacity_log[k][1][arm] == pytest.approx(c, abs=HOLD_END_ATOL), \
                    (rs.seed, pose.pose, arm)


def test_uncovered_paths_are_detected_ahead_and_reported(runs):
    from capacity_core.load_sharing import split_load

    infeasible = [(rs, pc, r) for rs, pc, r in runs if not pc.predicted_feasible]
    assert infeasible
    for rs, pc, r in infeasible:
        caps = pc.capacities.path
        k = int(np.argmin(np.abs(caps.t - pc.first_infeasible)))
        row = [caps.capacity[a][k] for a in caps.capacity]
        split = split_load(row, pc.weight)
        assert split.feasible is False and sum(row) < pc.weight        # what LoadShare.feasible says
        assert pc.min_pair_ratio < 1.0 + 1e-9
        # What happens when it is run anyway: the reflex, and not before the predicted moment
        # (within one 40 Hz update: the setpoint held from the last feasible update).
        assert r.reflexes, f'seed {rs.seed}: predicted infeasible but carried'
    # No reflex anywhere outside the predicted not-covered zone (pair < (1 + headroom) G).
    for rs, pc, r in runs:
        for e in r.reflexes:
            ratio = np.interp(e.time, pc.capacities.path.t, pc.capacities.path.total) / pc.weight
            assert ratio < 1.0 + COVER_HEADROOM, (rs.seed, e)


def test_prediction_error_is_within_the_cover_headroom(runs):
    """What COVER_HEADROOM rests on: the simulated pair capacity (40 Hz, until any reflex) never
    falls more than the headroom below the predicted minimum along the path."""
    for rs, pc, r in runs:
        t_trip = min((e.time for e in r.reflexes), default=np.inf)
        simulated = [sum(c.values()) / pc.weight for t, c in r.capacity_log if t <= t_trip]
        assert simulated and min(simulated) > pc.min_pair_ratio - COVER_HEADROOM, rs.seed
        if r.reflexes:       # the arms trip when the simulated pair capacity reaches G
            assert min(simulated) == pytest.approx(1.0, abs=0.05), rs.seed


def test_the_split_warns_before_the_reflex(runs):
    """LoadShare.feasible in a run: the load-sharing law's capacities are taken at the moments it commands and
    leave its torque reserve, so on every path that trips a torque reflex its split turns infeasible at least one
    40 Hz update before the reflex (once the run has started), and never on a covered path. The paper's
    gravity-only criterion (split_load on the capacity nodes' capacities) does so only with a safety_margin
    (0.05); without one it turned false at the update after the reflex."""
    from capacity_core.load_sharing import split_load

    def first_infeasible(log, weight, margin):
        return next((t for t, caps in log if not split_load(list(caps.values()), weight, margin=margin).feasible),
                    np.inf)

    def first_split_infeasible(splits):
        return next((t for t, split in splits if not split.feasible), np.inf)

    tripped = 0
    for rs, pc, r in runs:
        torque = [e.time for e in r.reflexes if e.reason == 'torque_limit']
        if torque:
            t_trip = min(torque)
            if t_trip < 0.025:       # infeasible at the start pose: flagged by the very first split
                assert first_split_infeasible(r.splits) == 0.0, rs.seed
                continue
            tripped += 1
            assert first_split_infeasible(r.splits) < t_trip - 0.02, rs.seed
            assert first_infeasible(r.capacity_log, pc.weight, 0.05) < t_trip - 0.02, rs.seed
        elif pc.covers(COVER_HEADROOM):
            assert first_split_infeasible(r.splits) == np.inf, rs.seed
            assert first_infeasible(r.capacity_log, pc.weight, 0.05) == np.inf, rs.seed
    assert tripped >= 1


def test_optimal_carries_every_path_the_lambda_rule_carries(sim_config, panda, runs):
    """The wrench-optimal split (capacity_core.optimal_split, as the node's strategy 'optimal') on the same
    seeded paths: every path the lambda rule carries (no reflex, the grasp held) it carries too; the paths only it
    carries are counted (printed)."""
    carried = {'both': 0, 'optimal only': 0, 'lambda only': 0, 'neither': 0}
    for rs, pc, r in runs:
        o = run_random(sim_config, rs, panda, strategy='optimal', until_stopped=True)
        lam_ok, opt_ok = not r.reflexes and not r.grasp_failures, not o.reflexes and not o.grasp_failures
        carried[{(True, True): 'both', (False, True): 'optimal only', (True, False): 'lambda only',
                 (False, False): 'neither'}[(lam_ok, opt_ok)]] += 1
        if lam_ok:
            assert opt_ok, (rs.seed, o.reflexes, o.grasp_failures)
            assert o.max_object_error < 0.05, (rs.seed, o.max_object_error)
    print(f'\nrandom paths carried: {carried}')
    assert carried['lambda only'] == 0 and carried['both'] >= 10


def test_no_torque_reflex_while_the_published_margin_is_positive(runs):
    """The lambda rule's published capacities are taken at the hand moments it commands, so a positive margin
    (capacity_i - setpoint_i > 0 for every arm, and feasible) is a true one: no torque reflex trips while the last
    split before it said so. Paths that do trip must have been marked infeasible before the reflex."""
    tripped = 0
    for rs, pc, r in runs:
        for e in r.reflexes:
            if e.reason != 'torque_limit':
                continue
            tripped += 1
            before = [split for t, split in r.splits if t <= e.time]
            assert before, (rs.seed, e)
            last = before[-1]
            margins = last.capacities - last.setpoints
            assert not (last.feasible and np.all(margins > 0.0)), (rs.seed, e, margins)
    assert tripped >= 1


#: The default path (config/scenarios/fig3_four_poses.yaml) with the lambda rule: at 12 kg (carried), at 14.4 kg
#: (beyond its max_mass: left joint 2 trips at 3.42 s, in the move out of pose 1) and at 15 kg (infeasible from the
#: start).
DEFAULT_PATH_MASSES = (12.0, 14.4, 15.0)


@pytest.fixture(scope='module')
def default_path_runs(sim_config, panda):
    """{mass: RunResult} of the lambda rule on the default path, in-process, each until its arms are stopped (about
    2 s in all: 14.4 kg stops at 3.42 s, 15 kg at 0 s)."""
    import types

    from dual_arm_sim.scenario import load_scenario

    path = types.SimpleNamespace(seed=-1, scenario=load_scenario(sim_config.scenario_path))
    return {m: run_random(sim_config.with_mass(m), path, panda, until_stopped=True) for m in DEFAULT_PATH_MASSES}


def _first_torque_reflex(run):
    return min((e.time for e in run.reflexes if e.reason == 'torque_limit'), default=np.inf)


def _margin_positive(split):
    """The published margin: every arm's capacity - setpoint > 0, and feasible."""
    return bool(split.feasible and np.all(split.capacities - split.setpoints > 0.0))


def _last_split_before(run, t):
    """The split the arms held at ``t`` (the last one computed at or before it)."""
    return [split for ts, split in run.splits if ts <= t][-1]


def test_default_path_carried_with_a_positive_margin_all_along(default_path_runs):
    run = default_path_runs[12.0]
    assert run.reflexes == [] and run.grasp_failures == {} and run.duration == pytest.approx(20.0)
    assert all(_margin_positive(split) for _, split in run.splits)
    margins = [float(np.min(s.capacities - s.setpoints)) for _, s in run.splits]
    assert len(margins) == 801 and min(margins) > 5.0       # 40 Hz for 20 s; measured 7.5 N


def test_default_path_infeasible_from_the_start_is_published_before_its_reflex(default_path_runs):
    run = default_path_runs[15.0]
    trip = _first_torque_reflex(run)
    assert trip == 0.0                # at the brake release: the split computed before it says so
    assert not _margin_positive(_last_split_before(run, trip))


def test_default_path_beyond_max_mass_trips_in_the_move(default_path_runs):
    trip = _first_torque_reflex(default_path_runs[14.4])
    assert 3.0 < trip < 4.0           # the move out of pose 1, not the brake release: the case below


def test_default_path_beyond_max_mass_publishes_a_nonpositive_margin_before_its_reflex(default_path_runs):
    """What the lambda rule's published margin promises: beyond its max_mass, the split the arms hold when a
    joint trips says so. It holds because the arm controllers clip their feedback to feedback_torque_max
    (config/controller.yaml), which the law's torque_reserve leaves free. With a 0.5 Nm reserve and unclipped
    feedback (up to 1.04 Nm on a shoulder joint at the start of a move, 1.14 Nm on a wrist) 15.25 kg published
    +0.19 N at 3.40 s and left joint 2 tripped at 3.42 s; a 1 % of each limit reserve moved the same failure to
    15.6 kg (+0.44 N, the trip at 3.575 s)."""
    run = default_path_runs[14.4]
    trip = _first_torque_reflex(run)
    last = _last_split_before(run, trip)
    assert not _margin_positive(last), (trip, last.capacities - last.setpoints)

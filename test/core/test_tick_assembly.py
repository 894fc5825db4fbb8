"""capacity_core.tick_assembly: the load-sharing loop's ticks from the arms' capacity samples, table-driven.

Each row is a stream the loop's clock and two (or three) arms produce, step by step, with what each
sample must cause: a split of exactly one tick's samples, a hold naming the stale arms, nothing yet,
an out-of-order drop, or a repeat ignored. ``holding`` follows the node: a hold is possible once a
split was given. The ROS node only feeds this class (its DDS behaviour: test_load_sharing_faults).
"""
import pytest

from capacity_core.tick_assembly import HOLD, OUT_OF_ORDER, REPEATED, SPLIT, WAIT, TickAssembler

TIMEOUT = 0.075          # s, config/load_sharing.yaml capacity_timeout
LAG = 1.0                # s, the node's default clock_lag_tolerance
L, R = 'left_arm', 'right_arm'


def ns(t):
    return int(round(t * 1e9))


def split(*values):
    return (SPLIT, values)


def hold(*arms):
    return (HOLD, arms)


# (now, arm, stamp, value, expected): expected is WAIT, OUT_OF_ORDER, REPEATED, split(values in the order of
# the arms) or hold(stale arms). A step's optional sixth entry: the clock's step back (s) the sample revealed.
STREAMS = {
    'same stamp, right first': [
        (10.0, R, 10.0, 90.0, WAIT),              # no split until both arms are there
        (10.0, L, 10.0, 60.0, split(60.0, 90.0)),
    ],
    'same stamp, left first': [
        (10.0, L, 10.0, 60.0, WAIT),
        (10.0, R, 10.0, 90.0, split(60.0, 90.0)),
    ],
    "an arm's next tick before the other's current one": [
        (1.0, L, 1.0, 50.0, WAIT),
        (1.0, L, 1.025, 51.0, WAIT),
        (1.0, R, 1.0, 100.0, split(50.0, 100.0)),          # the tick of stamp 1.0, not the left's newest
        (1.0, R, 1.025, 101.0, split(51.0, 101.0)),
    ],
    'two ticks, both of one arm first, then the other': [
        (1.0, R, 1.0, 100.0, WAIT),
        (1.0, R, 1.025, 101.0, WAIT),
        (1.0, L, 1.0, 50.0, split(50.0, 100.0)),
        (1.0, L, 1.025, 51.0, split(51.0, 101.0)),
    ],
    'independent drivers (stamps never coincide): each arm newer than the last split': [
        (1.0, L, 1.000, 50.0, WAIT),
        (1.0, R, 1.010, 100.0, split(50.0, 100.0)),
        (1.03, L, 1.025, 51.0, WAIT),
        (1.03, L, 1.030, 52.0, WAIT),                      # never on every arrival
        (1.04, R, 1.040, 101.0, split(52.0, 101.0)),       # each one's newest
    ],
    'the clock lags its capacities (up to the lag tolerance ahead): fresh, one split per tick': [
        (10.5, R, 10.5, 90.0, WAIT),
        (10.5, L, 10.5, 60.0, split(60.0, 90.0)),
        *[step for k in range(1, 9) for step in (
            (10.5, R, 10.5 + 0.025 * k, 90.0 + k, WAIT),
            (10.5, L, 10.5 + 0.025 * k, 60.0, split(60.0, 90.0 + k)))],
    ],
    'delayed within the timeout: used': [
        (10.0, R, 10.0, 90.0, WAIT),
        (10.0, L, 10.0, 60.0, split(60.0, 90.0)),
        (11.0, R, 10.95, 100.0, hold(L)),                  # the left's 10.0 is stale now
        (11.0, L, 10.95, 60.0, split(60.0, 100.0)),
    ],
    'delayed beyond the timeout: never used, the last split held': [
        (11.0, R, 11.0, 100.0, WAIT),
        (11.0, L, 11.0, 60.0, split(60.0, 100.0)),
        (12.0, R, 11.8, 110.0, hold(L, R)),
        (12.0, L, 12.0, 60.0, hold(R)),                    # not a split with the late 110
    ],
    "dropped: the left's next ticks wait for the right, held once its last sample is older than the timeout": [
        (13.0, R, 13.0, 90.0, WAIT),
        (13.0, L, 13.0, 60.0, split(60.0, 90.0)),
        (13.025, L, 13.025, 61.0, WAIT),
        (13.05, L, 13.05, 61.0, WAIT),
        (13.075, L, 13.075, 61.0, WAIT),                   # exactly the timeout old: still fresh
        (13.08, L, 13.08, 61.0, hold(R)),
        (13.08, L, 13.08, 61.0, WAIT),                     # held once per tick
        (13.15, L, 13.15, 61.0, hold(R)),
        (13.15, R, 13.15, 95.0, split(61.0, 95.0)),        # back: the tick of both, at once
    ],
    'out of order: a delayed older sample after a newer one is dropped': [
        (14.0, R, 14.0, 90.0, WAIT),
        (14.0, L, 14.0, 60.0, split(60.0, 90.0)),
        (14.0, R, 13.98, 30.0, OUT_OF_ORDER),
        (14.0, L, 14.0, 60.0, REPEATED),                   # the same tick again: nothing new
        (14.025, L, 14.025, 60.0, WAIT),                   # waits for the right arm's tick
        (14.025, R, 14.025, 90.0, split(60.0, 90.0)),      # still 90, never 30
    ],
    'from the future (another clock): never part of a split; a newer-than-fresh arm starts over': [
        (15.0, R, 15.0, 90.0, WAIT),
        (15.0, L, 15.0, 60.0, split(60.0, 90.0)),
        (15.0, R, 20.0, 80.0, hold(R)),
        (15.0, L, 15.025, 60.0, hold(R)),                  # its tick waits for a fresh right one
        (16.0, L, 16.0, 60.0, hold(R)),
        (16.0, R, 16.0, 85.0, split(60.0, 85.0)),          # older than the stale 20.0, yet accepted
    ],
    'the lag tolerance exactly ahead is fresh, a nanosecond more is from another clock': [
        (5.0, L, 5.0, 60.0, WAIT),
        (5.0, R, 5.0, 90.0, split(60.0, 90.0)),
        (5.0, L, 6.0, 61.0, WAIT),
        (5.0, R, 6.0, 91.0, split(61.0, 91.0)),
        (5.0, L, 6.000000001, 62.0, hold(L)),              # stale: never split, the right's 6.0 is fresh
        (5.0, R, 6.000000001, 92.0, WAIT),                 # stale as well; that stamp was held already
    ],
    'samples further apart than the timeout are never paired (an arm keeps only what can still split)': [
        (0.0, L, 0.0, 50.0, WAIT),
        (0.0, L, 0.1, 51.0, WAIT),                         # the clock lags: both fresh; 0.0 is dropped
        (0.0, R, 0.0, 100.0, split(51.0, 100.0)),          # not the left's 0.0
    ],
    'nothing to hold before the first split': [
        (1.0, L, 1.0, 50.0, WAIT),
        (1.2, L, 1.2, 50.0, WAIT),
        (1.2, R, 1.2, 100.0, split(50.0, 100.0)),
    ],
    'the clock steps back (the simulation restarted): every arm starts over': [
        (17.0, R, 17.0, 90.0, WAIT),
        (17.0, L, 17.0, 60.0, split(60.0, 90.0)),
        (2.0, R, 2.0, 70.0, hold(L), 15.0),                # not dropped as out of order; the left forgotten
        (2.0, L, 2.0, 70.0, split(70.0, 70.0)),
        # a step back smaller than the lag tolerance: the old samples are not from another clock, yet the
        # new run's are not out of order either
        (1.7, R, 1.7, 75.0, hold(L), 0.3),
        (1.7, L, 1.7, 75.0, split(75.0, 75.0)),
    ],
}


def _replay(assembler, steps, holding=False):
    """Each step's event, checked against the table; ``holding`` becomes true at the first split."""
    for i, (now, arm, stamp, value, expected, *step_back) in enumerate(steps):
        event = assembler.offer(arm, ns(stamp), value, ns(now), holding=holding)
        where = f'step {i}: {arm} {value} stamped {stamp} at {now}'
        if isinstance(expected, tuple):
            kind, detail = expected
            assert event.kind == kind, (where, event)
            assert (event.samples if kind == SPLIT else event.stale_arms) == detail, (where, event)
            holding = holding or kind == SPLIT
        else:
            assert event.kind == expected, (where, event)
            assert event.samples == () and event.stale_arms == (), (where, event)
        assert event.clock_step_back_ns == ns(step_back[0] if step_back else 0.0), (where, event)
    return assembler


@pytest.mark.parametrize('name', STREAMS)
def test_stream(name):
    _replay(TickAssembler((L, R), ns(TIMEOUT), ns(LAG)), STREAMS[name])


def test_out_of_order_reports_how_far_behind():
    a = _replay(TickAssembler((L, R), ns(TIMEOUT), ns(LAG)), STREAMS['same stamp, right first'])
    event = a.offer(R, ns(9.98), 30.0, ns(10.0), holding=True)
    assert event.kind == OUT_OF_ORDER and event.behind_ns == ns(0.02)
    assert a.latest_stamp(R) == ns(10.0)


@pytest.mark.parametrize('age, stale', [(0.0, False), (TIMEOUT, False), (TIMEOUT + 1e-9, True),
                                        (-LAG, False), (-LAG - 1e-9, True)])
def test_staleness_boundaries(age, stale):
    a = TickAssembler((L, R), ns(TIMEOUT), ns(LAG))
    assert a.is_stale(ns(10.0 - age), ns(10.0)) is stale
    # ahead of the clock beyond the lag tolerance: from another clock (what the weighing still refuses)
    assert a.is_ahead(ns(10.0 - age), ns(10.0)) is (age < -LAG)


def test_stale_arms_for_the_watchdog():
    a = TickAssembler((L, R), ns(TIMEOUT), ns(LAG))
    assert a.stale_arms(ns(1.0)) == [L, R]                 # nothing yet
    a.offer(L, ns(1.0), 50.0, ns(1.0), holding=False)
    assert a.stale_arms(ns(1.0)) == [R]
    a.offer(R, ns(1.0), 100.0, ns(1.0), holding=False)
    assert a.stale_arms(ns(1.075)) == []
    assert a.stale_arms(ns(1.1)) == [L, R]


def test_a_restarted_assembler_gives_each_arm_a_timeout_to_deliver():
    """A re-activated node (start_ns: its clock at activation) holding a split: the first arm's sample waits
    for the other's, which is not stale until a timeout has passed since the start; then it is."""
    a = TickAssembler((L, R), ns(TIMEOUT), ns(LAG), start_ns=ns(5.0))
    assert a.stale_arms(ns(5.0)) == [] and a.stale_arms(ns(5.0 + TIMEOUT)) == []
    assert a.stale_arms(ns(5.0 + TIMEOUT + 0.001)) == [L, R]
    _replay(a, [(5.01, L, 5.0, 50.0, WAIT), (5.012, R, 5.0, 100.0, split(50.0, 100.0)),
                (5.04, L, 5.025, 50.0, WAIT), (5.05, R, 5.025, 100.0, split(50.0, 100.0))], holding=True)
    late = TickAssembler((L, R), ns(TIMEOUT), ns(LAG), start_ns=ns(5.0))
    _replay(late, [(5.02, L, 5.0, 50.0, WAIT), (5.08, L, 5.075, 50.0, hold(R))], holding=True)
    # without start_ns: the right arm, silent since the start, is stale at once
    _replay(TickAssembler((L, R), ns(TIMEOUT), ns(LAG)), [(5.01, L, 5.0, 50.0, hold(R))], holding=True)


def test_three_arms_split_only_with_every_arms_sample_of_the_tick():
    arms = ('a', 'b', 'c')
    a = TickAssembler(arms, ns(TIMEOUT), ns(LAG))
    steps = [(1.0, 'a', 1.0, 1.0, WAIT), (1.0, 'c', 1.0, 3.0, WAIT), (1.0, 'a', 1.025, 1.5, WAIT),
             (1.0, 'b', 1.0, 2.0, split(1.0, 2.0, 3.0)), (1.03, 'b', 1.025, 2.5, WAIT),
             (1.03, 'c', 1.025, 3.5, split(1.5, 2.5, 3.5))]
    _replay(a, steps)

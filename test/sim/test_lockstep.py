"""The simulation's run protocol (dual_arm_sim.lockstep) without ROS: a fake simulation, a fake transport
and a fake wall clock that only moves when the runner waits, steps or publishes (no sleeps).

Expected sequences are written out from the protocol as the module documents it."""
import re

import numpy as np
import pytest

from dual_arm_sim.lockstep import Boundary, Inputs, Runner, RunSettings, WaitResult

DT_NS = 1_000_000          # 1 ms steps
ARMS = ('left_arm', 'right_arm')
SERVE = 0.0625             # s, binary-exact wall periods so the fake clock adds up exactly
PHYSICS = 2.0 ** -12       # s wall per physics step
PUBLISH = 2.0 ** -10       # s wall per publish_state


class Clock:
    def __init__(self):
        self.t = 0.0

    def __call__(self):
        return self.t


class Log:
    def __init__(self):
        self.lines = []            # (level, message, kwargs)

    def info(self, msg, **kw):
        self.lines.append(('info', msg, kw))

    def warning(self, msg, **kw):
        self.lines.append(('warning', msg, kw))

    def of(self, level):
        return [m for lv, m, _ in self.lines if lv == level]


class Event:
    def __init__(self, t):
        self.time = t

    def as_dict(self):
        return {'time': self.time}


class Sim:
    """Steps cost PHYSICS s of wall time each; ``events_at``: step -> events returned by the stretch
    that reaches it."""

    def __init__(self, clock, events_at=None):
        self.clock = clock
        self.steps = 0
        self.release_step = None
        self.events = []
        self.applied = []          # (steps, arm, wrench)
        self.events_at = events_at or {}

    @property
    def released(self):
        return self.release_step is not None

    @property
    def scenario_time(self):
        return 0.0 if self.release_step is None else (self.steps - self.release_step) * DT_NS * 1e-9

    def step(self, n):
        old = self.steps
        self.steps += n
        self.clock.t += n * PHYSICS
        new = [e for k, evs in self.events_at.items() if old < k <= self.steps for e in evs]
        self.events.extend(new)
        return new

    def release_brakes(self):
        self.release_step = self.steps

    def set_force_setpoint(self, arm, w):
        self.applied.append((self.steps, arm, float(w[2])))


class Transport:
    """Records every call; inputs arrive as scheduled deliveries (wall time, callable) that
    :meth:`wait` / :meth:`take` run when their time has come."""

    def __init__(self, clock):
        self.clock = clock
        self.calls = []
        self.deliveries = []
        self.alive = True
        self.peers = [[]]          # successive answers of missing_peers (the last one repeats)
        self.on_state = None       # hook(step, joints): the stand-in chain
        self.wait_takes = True     # False: only serve() runs the input callbacks (the executor's turn)

    def at(self, wall, fn):
        self.deliveries.append((wall, fn))
        self.deliveries.sort(key=lambda d: d[0])

    def _deliver_due(self):
        n = 0
        while self.deliveries and self.deliveries[0][0] <= self.clock.t:
            _, fn = self.deliveries.pop(0)
            fn()
            n += 1
        return n

    def publish_state(self, step, joints, telemetry):
        self.calls.append(('state', step, joints, telemetry))
        self.clock.t += PUBLISH
        if self.on_state is not None:
            self.on_state(step, joints)

    def publish_clock(self, t_ns):
        self.calls.append(('clock', t_ns, self.clock.t))

    def publish_reflexes(self, events):
        self.calls.append(('reflex', [e.time for e in events]))

    def take(self):
        self.calls.append(('take',))
        return self._deliver_due()

    def wait(self, timeout):
        self.calls.append(('wait', timeout))
        if not self.wait_takes:
            self.clock.t += timeout
            return 0
        n = self._deliver_due()
        if n:
            return n
        nxt = self.deliveries[0][0] if self.deliveries else float('inf')
        self.clock.t = min(nxt, self.clock.t + timeout)
        return self._deliver_due()

    def serve(self):
        self.calls.append(('serve', self.clock.t))
        if not self.wait_takes:
            self._deliver_due()

    def running(self):
        return self.alive

    def missing_peers(self):
        return self.peers.pop(0) if len(self.peers) > 1 else self.peers[0]

    def of(self, kind):
        return [c for c in self.calls if c[0] == kind]


def settings(**kw):
    base = dict(dt_ns=DT_NS, lockstep=True, chunk=4, telemetry_every=2, joint_state_every=2, duration_steps=8,
                lockstep_timeout=1.25, startup_timeout=2.0, serve_period=SERVE, clock_republish_period=0.5)
    base.update(kw)
    return RunSettings(**base)


def make(**kw):
    clock = Clock()
    sim = Sim(clock, kw.pop('events_at', None))
    tr = Transport(clock)
    log = Log()
    runner = Runner(sim, tr, settings(**kw), ARMS, log, clock=clock)
    return runner, sim, tr, log, clock


def chain(runner, tr, latency=0.25, arms=ARMS, posture=False, force=10.0):
    """The capacity + load-sharing chain: answers each boundary joint state after ``latency`` s of
    wall time with every arm's setpoint (and posture target) stamped with the state's time."""
    def on_state(step, joints):
        if not joints:
            return
        t = step * DT_NS

        def answer():
            for a in arms:
                runner.setpoints.put(a, t, np.array([0.0, 0.0, force + step, 0.0, 0.0, 0.0]))
                if posture:
                    runner.postures.put(a, t, np.zeros(7))
        tr.at(tr.clock.t + latency, answer)
    tr.on_state = on_state


# ------------------------------------------------------------------ inputs and settings
def test_inputs_hold_the_latest_per_arm_and_name_what_is_missing():
    inp = Inputs(ARMS, 'setpoint')
    assert inp.missing() == list(ARMS) and not inp.complete()
    inp.put('left_arm', 5_000_000, np.ones(6))
    assert inp.missing() == ['right_arm']
    inp.put('right_arm', 4_000_000, np.ones(6))
    assert inp.complete() and inp.complete(4_000_000)
    assert inp.missing(5_000_000) == ['right_arm'] and not inp.complete(5_000_000)
    assert inp.stamps() == {'left_arm': '0.005', 'right_arm': '0.004'}
    with pytest.raises(KeyError, match="unknown arm 'middle_arm'"):
        inp.put('middle_arm', 0, np.ones(6))


@pytest.mark.parametrize('field, value, words', [
    ('chunk', 0, 'chunk must be > 0'),
    ('telemetry_every', 3, 'telemetry_every (3) must divide the chunk (4 steps)'),
    ('duration_steps', 0, 'duration_steps must be > 0 or None'),
    ('lockstep_timeout', 0.0, 'lockstep_timeout must be > 0 s'),
    ('real_time_factor', -1.0, 'real_time_factor must be >= 0'),
    ('latency_steps', 5, 'latency_steps must be within [0, chunk = 4], got 5'),
    ('latency_steps', -1, 'latency_steps must be within [0, chunk = 4], got -1'),
])
def test_bad_settings_name_the_field(field, value, words):
    with pytest.raises(ValueError, match=re.escape(f'RunSettings.{words}')):
        settings(**{field: value})


# ------------------------------------------------------------------ one boundary
def test_braked_start_waits_for_nothing_at_t0():
    runner, sim, tr, log, clock = make()
    assert runner.boundary(0) is Boundary.BRAKED_START
    assert tr.calls == [] and clock.t == 0.0 and sim.applied == [] and not sim.released


def test_braked_boundary_waits_startup_timeout_then_lockstep_timeout_and_warns_once():
    runner, sim, tr, log, clock = make()
    assert runner.boundary(4) is Boundary.STILL_BRAKED
    assert clock.t == 2.0                                   # startup_timeout
    assert log.of('warning') == [
        "no force setpoints stamped >= 0.004 s yet (missing: left_arm setpoint, right_arm setpoint; latest "
        "stamps {'left_arm': None, 'right_arm': None}); arms stay braked (are the capacity and load-sharing "
        "nodes running with -p use_sim_time:=true?)"]
    assert runner.boundary(8) is Boundary.STILL_BRAKED
    assert clock.t == 2.0 + 1.25                            # then lockstep_timeout
    assert len(log.of('warning')) == 1                      # warned once
    assert runner.stats.waiting == 0.0                      # braked waits are not counted
    # the first inputs for t = 12 ms: applied, brakes released there
    for a in ARMS:
        runner.setpoints.put(a, 12_000_000, np.array([0.0, 0.0, 58.9, 0.0, 0.0, 0.0]))
    sim.steps = 12
    assert runner.boundary(12) is Boundary.RELEASED
    assert sim.release_step == 12 and sim.applied == [(12, 'left_arm', 58.9), (12, 'right_arm', 58.9)]
    assert log.of('info') == ['setpoints received; brakes released at 0.012 s']
    assert runner.stats.wall_release == clock.t and runner.stats.ages_ns == []   # the release itself: no age


def test_released_boundary_waits_for_inputs_stamped_at_the_boundary():
    runner, sim, tr, log, clock = make()
    sim.release_step = 0
    sim.steps = 4
    for a in ARMS:                                          # the previous boundary's: not enough
        runner.setpoints.put(a, 0, np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]))
    tr.at(0.25, lambda: runner.setpoints.put('left_arm', 4_000_000, np.array([0.0, 0.0, 2.0, 0, 0, 0])))
    tr.at(0.375, lambda: runner.setpoints.put('right_arm', 5_000_000, np.array([0.0, 0.0, 3.0, 0, 0, 0])))
    assert runner.boundary(4) is Boundary.APPLIED
    assert clock.t == 0.375 and runner.stats.waiting == 0.375
    assert sim.applied == [(4, 'left_arm', 2.0), (4, 'right_arm', 3.0)]
    assert runner.stats.ages_ns == [0, -1_000_000]          # sim time now minus each setpoint's stamp
    assert log.lines == [] and tr.of('clock') == []         # no republish before 0.5 s


def test_timeout_republishes_clock_applies_the_held_inputs_and_warns_throttled():
    runner, sim, tr, log, clock = make()
    sim.release_step = 0
    sim.steps = 4
    for a in ARMS:
        runner.setpoints.put(a, 0, np.array([0.0, 0.0, 7.0, 0.0, 0.0, 0.0]))
    assert runner.boundary(4) is Boundary.TIMED_OUT
    # waits in steps of serve_period (1/16 s) up to the 1.25 s timeout: 20 waits, 20 serves
    assert clock.t == 1.25 and runner.stats.waiting == 1.25
    assert tr.of('wait') == [('wait', SERVE)] * 20
    assert [c[1] for c in tr.of('serve')] == [k * SERVE for k in range(20)]
    # /clock(t) again once more than 0.5 s passed, then 0.5 s after that
    assert tr.of('clock') == [('clock', 4_000_000, 9 * SERVE), ('clock', 4_000_000, 18 * SERVE)]
    assert sim.applied == [(4, 'left_arm', 7.0), (4, 'right_arm', 7.0)]
    assert [(lv, kw) for lv, _, kw in log.lines] == [('warning', {'throttle_duration_sec': 1.0})]
    assert log.of('warning') == [
        "lockstep: no setpoints stamped >= 0.004 s for every arm within 1.25 s (missing: left_arm setpoint, "
        "right_arm setpoint; latest stamps {'left_arm': '0.000', 'right_arm': '0.000'}); continuing with "
        "the held ones"]


def test_posture_targets_are_waited_for_only_when_asked():
    for wait in (False, True):
        runner, sim, tr, log, clock = make(wait_for_posture_targets=wait)
        sim.release_step = 0
        sim.steps = 4
        for a in ARMS:
            runner.setpoints.put(a, 4_000_000, np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]))
        runner.postures.put('left_arm', 4_000_000, np.zeros(7))
        runner.postures.put('right_arm', 0, np.zeros(7))     # the previous boundary's
        got = runner.boundary(4)
        if not wait:
            assert got is Boundary.APPLIED and clock.t == 0.0 and log.lines == []
            continue
        assert got is Boundary.TIMED_OUT and clock.t == 1.25
        assert log.of('warning') == [
            "lockstep: no setpoints and posture targets stamped >= 0.004 s for every arm within 1.25 s (missing: "
            "right_arm posture target; latest stamps setpoints {'left_arm': '0.004', 'right_arm': '0.004'}, "
            "posture targets {'left_arm': '0.004', 'right_arm': '0.000'}); continuing with the held ones"]
        runner.postures.put('left_arm', 8_000_000, np.zeros(7))
        tr.at(clock.t + 0.125, lambda: runner.postures.put('right_arm', 8_000_000, np.zeros(7)))
        for a in ARMS:
            runner.setpoints.put(a, 8_000_000, np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]))
        sim.steps = 8
        assert runner.boundary(8) is Boundary.APPLIED and clock.t == 1.375


def test_shutdown_while_waiting_stops_without_applying_or_warning():
    runner, sim, tr, log, clock = make()
    sim.release_step = 0
    tr.at(0.25, lambda: setattr(tr, 'alive', False))
    assert runner.wait_inputs(4_000_000, 1.25) is WaitResult.STOPPED
    assert clock.t == 0.25
    assert runner.boundary(4) is Boundary.STOPPED
    sim.release_step = None
    assert runner.boundary(4) is Boundary.STOPPED           # braked too
    assert sim.applied == [] and log.lines == []


# ------------------------------------------------------------------ whole runs
def test_lockstep_run_publishes_waits_and_steps_in_order():
    runner, sim, tr, log, clock = make(events_at={10: [Event(0.010)]})
    chain(runner, tr)
    runner.run()
    # boundaries every 4 steps (joint states + /clock + telemetry), telemetry alone in between; the
    # answer to t = 0 comes while braked and is stale at t = 4: released at 4, end 8 steps later
    assert tr.of('state') == [('state', 0, True, True), ('state', 2, False, True),
                              ('state', 4, True, True), ('state', 6, False, True),
                              ('state', 8, True, True), ('state', 10, False, True),
                              ('state', 12, True, True)]
    assert sim.release_step == 4 and sim.steps == 12
    assert sim.applied == [(4, 'left_arm', 14.0), (4, 'right_arm', 14.0),
                           (8, 'left_arm', 18.0), (8, 'right_arm', 18.0)]
    assert tr.of('reflex') == [('reflex', [0.010])]        # published by the stretch that tripped
    assert runner.stats.ages_ns == [0, 0]
    # each boundary after the release waited exactly the chain's 0.25 s latency
    assert runner.stats.waiting == 0.25
    assert runner.stats.physics == 8 * PHYSICS and runner.stats.publishing == 4 * PUBLISH
    assert log.of('warning') == []
    assert log.of('info')[0] == 'setpoints received; brakes released at 0.004 s'
    done, after = log.of('info')[1:]
    assert done == (f'done at t=0.012 s sim time in {clock.t:.2f} s wall (real-time factor '
                    f'{0.012 / clock.t:.1f}; physics+control 0.00 s, publishing 0.00 s); reflex events: '
                    "[{'time': 0.01}]")
    run_wall = clock.t - runner.stats.wall_release
    assert after == (f'after the brake release: 0.008 s sim in {run_wall:.3f} s wall (RTF {0.008 / run_wall:.2f}); '
                     'physics+control 0.002 s, publishing 0.004 s, waiting for setpoints 0.250 s; setpoint age '
                     'when applied: mean 0.0 ms, max 0.0 ms')


@pytest.mark.parametrize('latency', [1, 2, 3, 4])
def test_chain_latency_steps_the_physics_first_then_applies_the_boundarys_inputs(latency):
    """latency_steps L: after the release, the inputs computed from the state of t act from t + L; the
    physics steps the first L steps of the chunk (on the held inputs) while the chain computes, and the
    next boundary's state goes out only after they are applied."""
    runner, sim, tr, log, clock = make(latency_steps=latency)
    chain(runner, tr)
    applied_before_state = []
    on_state = tr.on_state

    def check(step, joints):          # every input of the previous boundary is applied before this state
        if joints:
            applied_before_state.append((step, [a[0] for a in sim.applied]))
        on_state(step, joints)
    tr.on_state = check
    runner.run()
    # as without latency until the release at 4 (a braked boundary waits first: nothing moves yet)
    assert sim.release_step == 4 and sim.steps == 12
    assert sim.applied == [(4, 'left_arm', 14.0), (4, 'right_arm', 14.0),
                           (8 + latency, 'left_arm', 18.0), (8 + latency, 'right_arm', 18.0)]
    assert runner.stats.ages_ns == [latency * DT_NS] * 2
    # the state of 12 (and every boundary) is published after the inputs of the previous one are applied
    assert applied_before_state[-1] == (12, [4, 4, 8 + latency, 8 + latency])
    # the same telemetry and boundary states as without latency
    assert tr.of('state') == [('state', 0, True, True), ('state', 2, False, True),
                              ('state', 4, True, True), ('state', 6, False, True),
                              ('state', 8, True, True), ('state', 10, False, True),
                              ('state', 12, True, True)]
    # the wait after the release is the chain's 0.25 s minus the physics (and telemetry) stepped meanwhile
    hidden = latency * PHYSICS + (PUBLISH if latency > 2 else 0.0)
    assert runner.stats.waiting == pytest.approx(0.25 - hidden, abs=1e-12)
    assert runner.stats.physics == 8 * PHYSICS and log.of('warning') == []


def test_chain_latency_shutdown_while_waiting_mid_chunk_ends_the_run():
    runner, sim, tr, log, clock = make(latency_steps=2, duration_steps=None)
    chain(runner, tr)
    wait = tr.wait

    def ctrl_c_in_the_latency_wait(timeout):
        if sim.released and sim.steps % 4 == 2:
            tr.alive = False                 # Ctrl-C while the chain computes the inputs of 8
        return wait(timeout)
    tr.wait = ctrl_c_in_the_latency_wait
    runner.run()
    # stopped in the wait after the first 2 steps of the chunk at 8: nothing applied after the release at 4
    assert sim.release_step == 4 and sim.steps == 10
    assert [a[0] for a in sim.applied] == [4, 4] and log.of('warning') == []


def test_lockstep_without_duration_runs_until_shut_down():
    runner, sim, tr, log, clock = make(duration_steps=None)
    chain(runner, tr)
    tr.at(2.5, lambda: setattr(tr, 'alive', False))
    runner.run_lockstep()
    # stopped inside a boundary's wait: that boundary was published, nothing stepped after it
    assert clock.t == 2.5 and sim.release_step == 4
    last = tr.of('state')[-1]
    assert last[1:3] == (sim.steps, True) and sim.steps % 4 == 0 and sim.steps >= 4 * 8
    assert tr.calls[-1][0] == 'wait' and log.of('warning') == []


def test_start_up_waits_for_peers_and_says_what_is_missing_once_per_change():
    runner, sim, tr, log, clock = make()
    tr.peers = [['/left_arm/force_setpoint publisher', '/clock subscribers']] * 3 + [['/clock subscribers'], []]
    runner.wait_for_peers()
    assert log.of('info') == ['waiting (up to 2 s) for: /left_arm/force_setpoint publisher, /clock subscribers',
                              'waiting (up to 2 s) for: /clock subscribers',
                              'every subscriber and publisher is there: starting']
    assert log.of('warning') == []
    runner, sim, tr, log, clock = make()
    tr.peers = [['/clock subscribers']]
    runner.wait_for_peers()                                   # never there: starts after startup_timeout
    assert log.of('info') == ['waiting (up to 2 s) for: /clock subscribers']
    assert log.of('warning') == ['starting without: /clock subscribers']
    assert 2.0 < clock.t <= 2.0 + 0.05 + 1e-12
    runner, sim, tr, log, clock = make()
    runner.wait_for_peers()                                   # all there: silent
    assert log.lines == [] and clock.t == 0.0


def test_free_run_publishes_at_its_rates_releases_on_the_first_setpoints_and_paces():
    runner, sim, tr, log, clock = make(lockstep=False, joint_state_every=2, telemetry_every=3, duration_steps=12,
                                       real_time_factor=0.5)
    tr.at(0.0025, lambda: [runner.setpoints.put(a, 0, np.array([0.0, 0.0, 5.0, 0, 0, 0])) for a in ARMS])
    runner.run_free()
    # stretches end at the next multiple of 2 (joint states + /clock) or 3 (telemetry)
    assert tr.of('state')[:7] == [('state', 0, True, True), ('state', 2, True, False), ('state', 3, False, True),
                                  ('state', 4, True, False), ('state', 6, True, True), ('state', 8, True, False),
                                  ('state', 9, False, True)]
    # braked at real time: 0-2 ms in 2 ms; the setpoints of 2.5 ms wall are taken while pacing to 3 ms
    assert sim.release_step == 3
    assert log.of('info') == ['setpoints received; brakes released at 0.003 s']
    # then applied before every stretch, and paced at 0.5x: 12 steps = 24 ms wall after the release
    assert [s for s, a, f in sim.applied if a == 'left_arm'] == [3, 4, 6, 8, 9, 10, 12, 14]
    assert sim.steps == 15
    assert clock.t == pytest.approx(runner.stats.wall_release + 0.024, abs=1e-12)


def test_free_run_braked_warns_after_startup_timeout_once():
    runner, sim, tr, log, clock = make(lockstep=False, real_time_factor=0.0, duration_steps=None)
    tr.at(5.0, lambda: setattr(tr, 'alive', False))
    runner.run_free()
    assert log.of('warning') == [
        "no force setpoints for every arm after 2 s (latest stamps {'left_arm': None, 'right_arm': None}): the "
        "arms stay braked. Is the load-sharing node running, and are it and the capacity nodes started with -p "
        "use_sim_time:=true?"]
    assert not sim.released and sim.applied == []
    assert clock.t == pytest.approx(5.0, abs=0.002)           # braked at real time until shut down
    assert sim.steps == pytest.approx(5000, abs=2)


def test_inputs_taken_by_the_executor_while_serving_end_the_wait():
    runner, sim, tr, log, clock = make()
    sim.release_step = 0
    tr.wait_takes = False
    tr.at(0.2, lambda: [runner.setpoints.put(a, 0, np.zeros(6)) for a in ARMS])
    assert runner.wait_inputs(0, 1.25) is WaitResult.COMPLETE
    assert clock.t == 4 * SERVE                                # the first serve after 0.2 s
    assert tr.of('wait') == [('wait', SERVE)] * 4 and len(tr.of('serve')) == 5


def test_an_arm_that_never_sent_a_setpoint_is_left_alone():
    runner, sim, tr, log, clock = make()
    sim.release_step = 0
    runner.setpoints.put('right_arm', 0, np.array([0.0, 0.0, 9.0, 0.0, 0.0, 0.0]))
    assert runner.boundary(0) is Boundary.TIMED_OUT
    assert sim.applied == [(0, 'right_arm', 9.0)] and runner.stats.ages_ns == [0]
    assert '(missing: left_arm setpoint; ' in log.of('warning')[0]


def test_free_run_as_fast_as_possible_never_waits():
    runner, sim, tr, log, clock = make(lockstep=False, joint_state_every=2, telemetry_every=2, duration_steps=6,
                                       real_time_factor=0.0)
    for a in ARMS:
        runner.setpoints.put(a, 0, np.zeros(6))
    runner.run()
    assert sim.release_step == 0 and sim.steps == 6
    assert tr.of('wait') == [] and len(tr.of('take')) == 3      # one poll per stretch
    assert [c[1] for c in tr.of('state')] == [0, 2, 4, 6]
    assert [m.split(' (')[0] for m in log.of('info')] == [
        'setpoints received; brakes released at 0.000 s',
        f'done at t=0.006 s sim time in {6 * PHYSICS + 4 * PUBLISH:.2f} s wall',
        f'after the brake release: 0.006 s sim in {6 * PHYSICS + 3 * PUBLISH:.3f} s wall']


def test_a_run_stopped_before_the_release_reports_no_release_line():
    runner, sim, tr, log, clock = make(lockstep=False, real_time_factor=0.0, duration_steps=None)
    tr.at(0.5, lambda: setattr(tr, 'alive', False))
    runner.run()
    assert not sim.released and len(log.of('info')) == 1 and log.of('info')[0].startswith('done at t=0.')
    runner, sim, tr, log, clock = make()
    tr.alive = False
    runner.wait_for_peers()                                    # shut down during the start-up: silent
    assert log.lines == [] and tr.calls == []


def test_a_paced_start_hold_waits_for_every_arms_capacity_of_each_boundary():
    """pace_hold: each boundary of the hold waits for the capacities stamped >= it (the chain weighs every state),
    here 0.25 s of wall after its joint states; without pacing the hold waits for nothing."""
    def hold(pace):
        runner, sim, tr, log, clock = make(hold_steps=8, pace_hold=pace, duration_steps=4)
        waits = []
        for step in (0, 4):
            tr.publish_state(step, True, True)
            tr.at(clock.t + 0.25, lambda t=step * DT_NS: [runner.capacities.put(a, t, None) for a in ARMS])
            start = clock.t
            assert runner.boundary(step) is Boundary.BRAKED_START
            waits.append(clock.t - start)
        return waits, runner, log

    assert hold(pace=False)[0] == [0.0, 0.0]
    waits, runner, log = hold(pace=True)
    assert waits == [0.25, 0.25] and runner.stats.lockstep_timeouts == 0 and log.of('warning') == []
    # capacities that never come: each wait counted, a warning once, the hold goes on
    runner.capacities = Inputs(ARMS, 'capacity')
    assert runner.boundary(4) is Boundary.BRAKED_START and runner.boundary(4) is Boundary.BRAKED_START
    assert runner.stats.lockstep_timeouts == 2 and len(log.of('warning')) == 1
    assert 'start hold: no capacity stamped >= 0.004 s from left_arm, right_arm' in log.of('warning')[0]

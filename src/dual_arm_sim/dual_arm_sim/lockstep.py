"""How the simulation node runs, without ROS: the lockstep chunk boundary, free run, start-up.

:class:`Runner` drives a :class:`~dual_arm_sim.simulation.DualArmSimulation` (or anything with its
stepping interface, see :class:`SimulationLike`) through a :class:`Transport` — what the ROS node
provides: publishing, taking the messages that arrived, serving the rest of the node — on an injected
wall clock, so every branch is unit-tested with fakes (``test/sim/test_lockstep.py``).

Lockstep (deterministic): the simulation advances in chunks of ``chunk`` steps. At each boundary
``t`` it

1. publishes the state of ``t``: joint states, then ``/clock(t)``, then the telemetry
   (:meth:`Transport.publish_state`);
2. stops if the run's end is reached (``duration_steps`` after the brake release, or shutdown);
3. braked at ``t = 0`` and during the start hold (``hold_steps``: the arms stand on their brakes while the
   pair weighs the object through its torque sensors): waits for nothing (:attr:`Boundary.BRAKED_START`), or, with
   ``pace_hold``, during the hold for every arm's capacity stamped ``>= t`` (the weighing then sees every
   boundary's state; a timeout is counted and warned about once). Braked later: waits up to
   ``startup_timeout`` (after the first miss: ``lockstep_timeout``) for every arm's inputs stamped
   ``>= t``; when they are in, applies them and releases the brakes (:attr:`Boundary.RELEASED`), else
   stays braked (:attr:`Boundary.STILL_BRAKED`, a warning the first time). Released: waits up to
   ``lockstep_timeout`` for them (:attr:`Boundary.APPLIED`) or warns (throttled) and applies the held ones
   (:attr:`Boundary.TIMED_OUT`, each one counted in :attr:`RunStats.lockstep_timeouts`). A shutdown while waiting ends
   the run (:attr:`Boundary.STOPPED`);
4. steps the chunk, publishing the telemetry (no joint states) every ``telemetry_every`` steps.

With a chain latency (``latency_steps`` L > 0, once released) step 3 moves inside step 4: the
physics first steps L steps on the held inputs while the chain computes, then the runner waits for
and applies the inputs stamped ``>= t`` and steps the rest of the chunk. The inputs computed from
the state of ``t`` thus act from ``t + L`` (a real chain's latency: it computes while the robot
moves), and the trajectory is still the same whatever the timing: the state of the next boundary
is not published before they are applied, so nothing newer can arrive in their place.

"Every arm's inputs stamped >= t" are the force setpoints (the load-sharing node stamps a split with
the joint-state time its capacities used) and, with ``wait_for_posture_targets``, the posture targets
(the posture node stamps a target with the joint state it was computed from; it must then publish one
per boundary sample, ``trigger:=joint_state``). While it waits it re-sends ``/clock(t)`` every
``clock_republish_period`` s of wall time (a lost sample of a best-effort /clock subscriber would
stall a capacity node's tick; the same time twice fires no timer twice).

Free run: as fast as possible (``real_time_factor`` 0) or paced at that factor (the braked start at
real time: others need wall time to answer); joint states and ``/clock`` every ``joint_state_every``
steps, telemetry every ``telemetry_every``; the held setpoints are applied before each stretch of
steps; the brakes release as soon as every arm has sent a setpoint (a warning after
``startup_timeout`` without).

Start-up (both modes, :meth:`Runner.wait_for_peers`): until the transport reports no missing peer
(subscribers of the joint states and /clock, publishers of the setpoints) or ``startup_timeout``
passes, logging what it waits for once per change.

The run's statistics (:class:`RunStats`: where the wall time went, the setpoint ages, the lockstep
timeouts) end in its report, two log lines for people, and :meth:`Runner.statistics`, a dict for programs
(the node writes it as JSON to its ``run_stats_file``).
"""

from __future__ import annotations

import dataclasses
import enum
import math
import time
from typing import Callable, Dict, List, Optional, Protocol, Sequence, Tuple

import numpy as np

__all__ = ['Boundary', 'WaitResult', 'Inputs', 'RunSettings', 'RunStats', 'Transport', 'SimulationLike',
           'Runner', 'is_whole_ms']

NS = 1_000_000_000


def is_whole_ms(seconds: float) -> bool:
    """Whether ``seconds`` is a whole number of the 1 ms physics steps (to 1e-9 ms): a chunk or a latency."""
    return math.isfinite(seconds) and abs(seconds * 1e3 - round(seconds * 1e3)) <= 1e-9


class Boundary(enum.Enum):
    """What happened at a lockstep chunk boundary (:meth:`Runner.boundary`)."""

    BRAKED_START = 'braked start: nothing to wait for at t = 0'
    RELEASED = 'the first inputs arrived: applied, brakes released'
    STILL_BRAKED = 'no inputs for this boundary: the arms stay braked'
    APPLIED = 'every input of this boundary arrived: applied'
    TIMED_OUT = 'the wait timed out: the held inputs applied'
    STOPPED = 'shut down while waiting: the run ends'


class WaitResult(enum.Enum):
    """Outcome of :meth:`Runner.wait_inputs`."""

    COMPLETE = 'complete'
    TIMEOUT = 'timeout'
    STOPPED = 'stopped'


class Inputs:
    """The latest stamped input of every arm on one channel (force setpoints, posture targets)."""

    def __init__(self, arms: Sequence[str], what: str):
        """``what``: the input's name in log lines, singular (e.g. 'setpoint')."""
        self.what = what
        self.latest: Dict[str, Optional[Tuple[int, np.ndarray]]] = {a: None for a in arms}

    def put(self, arm: str, stamp_ns: int, value: np.ndarray) -> None:
        """Hold ``value`` (stamped ``stamp_ns``, sim time) as ``arm``'s latest; KeyError for another arm."""
        if arm not in self.latest:
            raise KeyError(f'unknown arm {arm!r}; arms are {list(self.latest)}')
        self.latest[arm] = (int(stamp_ns), value)

    def missing(self, min_stamp_ns: Optional[int] = None) -> List[str]:
        """The arms without an input (stamped ``>= min_stamp_ns`` unless it is None)."""
        return [a for a, v in self.latest.items()
                if v is None or (min_stamp_ns is not None and v[0] < min_stamp_ns)]

    def complete(self, min_stamp_ns: Optional[int] = None) -> bool:
        return not self.missing(min_stamp_ns)

    def stamps(self) -> Dict[str, Optional[str]]:
        """The latest stamps (s, 3 decimals; None: nothing yet), for log lines."""
        return {a: (None if v is None else f'{v[0] / NS:.3f}') for a, v in self.latest.items()}


@dataclasses.dataclass(frozen=True)
class RunSettings:
    """The run's timing (steps of the physics time step ``dt_ns``; wall time in s)."""

    dt_ns: int
    lockstep: bool
    chunk: int                         # steps per lockstep chunk
    telemetry_every: int               # steps between telemetry samples (divides chunk in lockstep)
    joint_state_every: int             # free run: steps between joint states and /clock
    duration_steps: Optional[int]      # steps after the brake release; None: until shut down
    lockstep_timeout: float            # s wall
    startup_timeout: float             # s wall
    real_time_factor: float = 0.0      # free run: 0 = as fast as possible
    wait_for_posture_targets: bool = False
    clock_republish_period: float = 0.5   # s wall
    serve_period: float = 0.05            # s wall between Transport.serve calls
    latency_steps: int = 0                # lockstep, released: steps between a boundary and its inputs' use
    hold_steps: int = 0                   # steps the arms stay braked whatever arrives (the pair weighs the object)
    pace_hold: bool = False               # lockstep: during the hold, wait at each boundary for every arm's capacity

    def __post_init__(self):
        for name in ('dt_ns', 'chunk', 'telemetry_every', 'joint_state_every'):
            if not getattr(self, name) > 0:
                raise ValueError(f'RunSettings.{name} must be > 0, got {getattr(self, name)}')
        if self.lockstep and self.chunk % self.telemetry_every:
            raise ValueError(f'RunSettings.telemetry_every ({self.telemetry_every}) must divide the chunk '
                             f'({self.chunk} steps)')
        if not 0 <= self.latency_steps <= self.chunk:
            raise ValueError(f'RunSettings.latency_steps must be within [0, chunk = {self.chunk}], '
                             f'got {self.latency_steps}')
        if not self.hold_steps >= 0:
            raise ValueError(f'RunSettings.hold_steps must be >= 0, got {self.hold_steps}')
        if self.duration_steps is not None and not self.duration_steps > 0:
            raise ValueError(f'RunSettings.duration_steps must be > 0 or None, got {self.duration_steps}')
        for name in ('lockstep_timeout', 'startup_timeout', 'clock_republish_period', 'serve_period'):
            if not getattr(self, name) > 0.0:
                raise ValueError(f'RunSettings.{name} must be > 0 s, got {getattr(self, name)}')
        if not self.real_time_factor >= 0.0:
            raise ValueError(f'RunSettings.real_time_factor must be >= 0, got {self.real_time_factor}')


@dataclasses.dataclass
class RunStats:
    """Where the wall time went (s, since the brake release once it happened), and the lockstep waits
    that timed out (every one, where the warning about them is throttled)."""

    physics: float = 0.0
    publishing: float = 0.0
    waiting: float = 0.0               # for inputs, after the release
    wall_release: Optional[float] = None   # clock() at the brake release
    ages_ns: List[int] = dataclasses.field(default_factory=list)   # sim-time age of each setpoint applied
    lockstep_timeouts: int = 0         # boundaries whose wait timed out (Boundary.TIMED_OUT): held inputs applied

    def as_dict(self) -> dict:
        """JSON-ready: the counts, the wall times (s) and the setpoint ages (their number, mean and max, ms)."""
        ages = np.array(self.ages_ns or [0]) * 1e-6
        return {'lockstep_timeouts': self.lockstep_timeouts, 'released': self.wall_release is not None,
                'physics_s': self.physics, 'publishing_s': self.publishing, 'waiting_s': self.waiting,
                'setpoints_applied': len(self.ages_ns), 'setpoint_age_mean_ms': float(ages.mean()),
                'setpoint_age_max_ms': float(ages.max())}


class Transport(Protocol):
    """What the runner needs from the ROS node."""

    def publish_state(self, step: int, joints: bool, telemetry: bool) -> None:
        """The state at ``step``: joint states then /clock (``joints``), then the telemetry."""

    def publish_clock(self, t_ns: int) -> None:
        """/clock at ``t_ns`` again (lockstep, while waiting)."""

    def publish_reflexes(self, events) -> None:
        """The reflex events of the last physics steps."""

    def take(self) -> int:
        """Run the callbacks of the inputs that have arrived; returns how many."""

    def wait(self, timeout: float) -> int:
        """:meth:`take`; if nothing had arrived, block up to ``timeout`` s for an input and take it."""

    def serve(self) -> None:
        """Let the node run everything else that is ready (parameter services ...)."""

    def running(self) -> bool:
        """False once the node is shut down."""

    def missing_peers(self) -> List[str]:
        """What the start still waits for (e.g. '/left_arm/force_setpoint publisher'); [] if nothing."""


class SimulationLike(Protocol):
    """The part of :class:`~dual_arm_sim.simulation.DualArmSimulation` the runner uses."""

    steps: int
    release_step: Optional[int]
    released: bool
    scenario_time: float
    events: list

    def step(self, n: int) -> list: ...
    def release_brakes(self) -> None: ...
    def set_force_setpoint(self, arm: str, wrench) -> None: ...


class Runner:
    """Runs ``sim`` over ``transport`` (see the module doc); ``log`` has ``info`` / ``warning``
    (``throttle_duration_sec`` keyword, as rclpy's logger), ``clock()`` is wall time in s."""

    def __init__(self, sim: SimulationLike, transport: Transport, settings: RunSettings, arms: Sequence[str],
                 log, clock: Callable[[], float] = time.monotonic):
        self.sim, self.transport, self.settings, self.log, self.clock = sim, transport, settings, log, clock
        self.arms = tuple(arms)
        self.setpoints = Inputs(self.arms, 'setpoint')
        self.postures = Inputs(self.arms, 'posture target')
        self.required = [self.setpoints] + ([self.postures] if settings.wait_for_posture_targets else [])
        self.capacities = Inputs(self.arms, 'capacity')   # pace_hold: what the start hold waits for
        self._warned_hold = False
        self.stats = RunStats()
        self._warned_start = False
        self._next_serve = -math.inf

    # ------------------------------------------------------------------ waiting
    def complete(self, t_ns: Optional[int], channels=None) -> bool:
        """Every required input (or those of ``channels``) of every arm is in (stamped ``>= t_ns`` unless None)."""
        return all(ch.complete(t_ns) for ch in (self.required if channels is None else channels))

    def missing(self, t_ns: Optional[int]) -> List[str]:
        """'<arm> <what>' for every required input not yet in, e.g. 'left_arm posture target'."""
        return [f'{a} {ch.what}' for ch in self.required for a in ch.missing(t_ns)]

    def serve(self) -> None:
        """:meth:`Transport.serve`, at most every ``serve_period`` s."""
        now = self.clock()
        if now >= self._next_serve:
            self._next_serve = now + self.settings.serve_period
            self.transport.serve()

    def spin_for(self, seconds: float) -> None:
        """Spend ``seconds`` of wall time taking inputs and serving the node."""
        deadline = self.clock() + seconds
        while self.transport.running():
            self.serve()
            left = deadline - self.clock()
            if left <= 0.0:
                return
            self.transport.wait(min(left, self.settings.serve_period))

    def poll(self) -> None:
        """Take the inputs that have arrived and serve the node (free run, between stretches)."""
        self.transport.take()
        self.serve()

    def wait_inputs(self, t_ns: int, timeout: float, channels=None) -> WaitResult:
        """Wait up to ``timeout`` s for every required input (or those of ``channels``) stamped ``>= t_ns``."""
        s = self.settings
        t0 = self.clock()
        deadline = t0 + timeout
        republish = t0 + s.clock_republish_period
        try:
            while not self.complete(t_ns, channels):
                if not self.transport.running():
                    return WaitResult.STOPPED
                now = self.clock()
                left = deadline - now
                if left <= 0.0:
                    return WaitResult.TIMEOUT
                if now > republish:
                    republish = now + s.clock_republish_period
                    self.transport.publish_clock(t_ns)
                self.serve()               # may itself run the input callbacks
                if self.complete(t_ns, channels):
                    break
                self.transport.wait(min(left, s.serve_period))
            return WaitResult.COMPLETE
        finally:
            if self.sim.released:
                self.stats.waiting += self.clock() - t0

    # ------------------------------------------------------------------ acting
    def apply(self) -> None:
        """Hand every arm's latest setpoint to the simulation (the posture targets are applied on arrival)."""
        now_ns = self.sim.steps * self.settings.dt_ns
        for arm, v in self.setpoints.latest.items():
            if v is not None:
                self.sim.set_force_setpoint(arm, v[1])
                if self.sim.released:
                    self.stats.ages_ns.append(now_ns - v[0])

    def release(self) -> None:
        self.sim.release_brakes()
        self.stats = RunStats(wall_release=self.clock())

    def publish(self, step: int, joints: bool = True, telemetry: bool = True) -> None:
        t0 = self.clock()
        try:
            self.transport.publish_state(step, joints, telemetry)
        finally:
            self.stats.publishing += self.clock() - t0

    def advance(self, n: int, step: int) -> int:
        """Step the physics ``n`` steps from ``step``; publishes the reflexes; returns the new step."""
        t0 = self.clock()
        events = self.sim.step(n)
        self.stats.physics += self.clock() - t0
        if events:
            self.transport.publish_reflexes(events)
        return step + n

    def end_reached(self, step: int) -> bool:
        if not self.transport.running():
            return True
        if self.settings.duration_steps is None or self.sim.release_step is None:
            return False
        return step >= self.sim.release_step + self.settings.duration_steps

    # ------------------------------------------------------------------ lockstep
    def boundary(self, step: int) -> Boundary:
        """Wait for and apply the inputs of the chunk boundary at ``step`` (see the module doc)."""
        s = self.settings
        t_ns = step * s.dt_ns
        if self.sim.released:
            got = self.wait_inputs(t_ns, s.lockstep_timeout)
            if got is WaitResult.STOPPED:
                return Boundary.STOPPED
            if got is WaitResult.TIMEOUT:
                self.stats.lockstep_timeouts += 1
                self.log.warning(
                    f'lockstep: no {" and ".join(ch.what + "s" for ch in self.required)} stamped >= {t_ns / NS:.3f} s '
                    f'for every arm within {s.lockstep_timeout:g} s (missing: {", ".join(self.missing(t_ns))}; '
                    f'latest stamps {self._stamps()}); continuing with the held ones',
                    throttle_duration_sec=1.0)
            self.apply()
            return Boundary.APPLIED if got is WaitResult.COMPLETE else Boundary.TIMED_OUT
        if step < s.hold_steps and s.pace_hold:
            if self.wait_hold(step) is WaitResult.STOPPED:
                return Boundary.STOPPED
            return Boundary.BRAKED_START
        if step == 0 or step < s.hold_steps:
            return Boundary.BRAKED_START
        got = self.wait_inputs(t_ns, s.lockstep_timeout if self._warned_start else s.startup_timeout)
        if got is WaitResult.COMPLETE:
            self.apply()
            self.release()
            self.log.info(f'setpoints received; brakes released at {t_ns / NS:.3f} s')
            return Boundary.RELEASED
        if got is WaitResult.STOPPED:
            return Boundary.STOPPED
        if not self._warned_start:
            self._warned_start = True
            self.log.warning(f'no force setpoints stamped >= {t_ns / NS:.3f} s yet (missing: '
                             f'{", ".join(self.missing(t_ns))}; latest stamps {self._stamps()}); arms stay '
                             'braked (are the capacity and load-sharing nodes running with -p use_sim_time:=true?)')
        return Boundary.STILL_BRAKED

    def wait_hold(self, step: int) -> WaitResult:
        """The start hold, paced (``pace_hold``): wait for every arm's capacity of this boundary, so the chain weighs
        every boundary's state whatever the machine's load (run ahead, the hold left some unweighed)."""
        s = self.settings
        t_ns = step * s.dt_ns
        got = self.wait_inputs(t_ns, s.lockstep_timeout if self._warned_hold or step else s.startup_timeout,
                               channels=[self.capacities])
        if got is WaitResult.TIMEOUT:
            self.stats.lockstep_timeouts += 1
            if not self._warned_hold:
                self._warned_hold = True
                self.log.warning(f'start hold: no capacity stamped >= {t_ns / NS:.3f} s from '
                                 f'{", ".join(self.capacities.missing(t_ns))}; the hold goes on unpaced there')
        return got

    def _stamps(self) -> str:
        if len(self.required) == 1:
            return str(self.setpoints.stamps())
        return ', '.join(f'{ch.what}s {ch.stamps()}' for ch in self.required)

    def run_lockstep(self) -> None:
        s = self.settings
        step = 0
        while True:
            self.publish(step)                      # joint_states(t) first, then /clock(t)
            if self.end_reached(step):
                return
            boundary_step = step
            # Released with a chain latency: the inputs of t are waited for and applied after
            # latency_steps of physics on the held ones (the chain computes meanwhile).
            wait_at = s.latency_steps if self.sim.released else 0
            if wait_at == 0 and self.boundary(step) is Boundary.STOPPED:
                return
            # Within the chunk only telemetry: a burst of intermediate joint states would queue up in
            # a capacity node, whose tick could then run on a stale sample.
            for k in range(0, s.chunk, s.telemetry_every):
                if k:
                    self.publish(step, joints=False)
                end = k + s.telemetry_every
                if k < wait_at <= end:
                    step = self.advance(wait_at - k, step)
                    if self.boundary(boundary_step) is Boundary.STOPPED:
                        return
                    if end > wait_at:
                        step = self.advance(end - wait_at, step)
                else:
                    step = self.advance(s.telemetry_every, step)

    # ------------------------------------------------------------------ free run
    def run_free(self) -> None:
        s = self.settings
        dt = s.dt_ns / NS
        step = 0
        wall0, sim0 = self.clock(), 0
        self.publish(step)
        warn_at = self.clock() + s.startup_timeout
        while not self.end_reached(step):
            if not self.sim.released:
                if self.clock() > warn_at:
                    warn_at = math.inf
                    self.log.warning(
                        f'no force setpoints for every arm after {s.startup_timeout:g} s (latest stamps '
                        f'{self.setpoints.stamps()}): the arms stay braked. Is the load-sharing node running, '
                        'and are it and the capacity nodes started with -p use_sim_time:=true?')
                if step >= s.hold_steps and self.setpoints.complete():
                    self.apply()
                    self.release()
                    self.log.info(f'setpoints received; brakes released at {step * dt:.3f} s')
                    wall0, sim0 = self.clock(), step
            else:
                self.apply()
            n = min(s.joint_state_every - step % s.joint_state_every,
                    s.telemetry_every - step % s.telemetry_every)
            step = self.advance(n, step)
            self.publish(step, joints=step % s.joint_state_every == 0, telemetry=step % s.telemetry_every == 0)
            # pacing: the braked start at real time (others need wall time to answer), then the factor
            pace = 1.0 if not self.sim.released else s.real_time_factor
            if pace > 0.0:
                ahead = wall0 + (step - sim0) * dt / pace - self.clock()
                if ahead > 0.0:
                    self.spin_for(ahead)
                    continue
            self.poll()

    # ------------------------------------------------------------------ start-up and the whole run
    def wait_for_peers(self) -> None:
        """Until no peer is missing or ``startup_timeout`` passes (then a warning), logging the wait."""
        timeout = self.settings.startup_timeout
        deadline = self.clock() + timeout
        said = None
        while self.transport.running():
            missing = self.transport.missing_peers()
            if not missing:
                if said:
                    self.log.info('every subscriber and publisher is there: starting')
                return
            if missing != said:   # what the start waits for, once per change
                said = missing
                self.log.info(f'waiting (up to {timeout:g} s) for: {", ".join(missing)}')
            if self.clock() > deadline:
                self.log.warning(f'starting without: {", ".join(missing)}')
                return
            self.spin_for(0.05)

    def run(self) -> None:
        """Start-up, the run in its mode, then its report (two log lines)."""
        self.wait_for_peers()
        self.stats = RunStats()
        wall0 = self.clock()
        if self.settings.lockstep:
            self.run_lockstep()
        else:
            self.run_free()
        self.report(self.clock() - wall0)

    def statistics(self) -> dict:
        """The run's statistics so far, JSON-ready: :meth:`RunStats.as_dict` and the sim time (s) reached
        (``sim_time``) and run after the brake release (``scenario_time``)."""
        return {'sim_time': self.sim.steps * self.settings.dt_ns / NS, 'scenario_time': float(self.sim.scenario_time),
                **self.stats.as_dict()}

    def report(self, wall: float) -> None:
        sim, st = self.sim, self.stats
        t = sim.steps * self.settings.dt_ns / NS
        self.log.info(
            f'done at t={t:.3f} s sim time in {wall:.2f} s wall (real-time factor {t / max(wall, 1e-9):.1f}; '
            f'physics+control {st.physics:.2f} s, publishing {st.publishing:.2f} s); reflex events: '
            f'{[e.as_dict() for e in sim.events] or "none"}')
        g = getattr(sim, 'grasp', None)      # (the runner's tests drive a stand-in without grasps)
        if g is not None:
            self.log.info('grasps: ' + '; '.join(
                f'{n}: max slip {g.run_max[k, 1]:.2f} mm / {g.run_max[k, 2]:.2f} deg, max grasp wrench ratio '
                f'{g.run_max[k, 0]:.2f}, failure {g.failure_name(k)}' for k, n in enumerate(sim.arm_names))
                + (f' (events: {sim.grasp_events})' if sim.grasp_events else ''))
        if st.wall_release is not None:
            run_wall = self.clock() - st.wall_release
            ages = np.array(st.ages_ns or [0]) * 1e-6
            self.log.info(
                f'after the brake release: {sim.scenario_time:.3f} s sim in {run_wall:.3f} s wall (RTF '
                f'{sim.scenario_time / max(run_wall, 1e-9):.2f}); physics+control {st.physics:.3f} s, '
                f'publishing {st.publishing:.3f} s, waiting for setpoints {st.waiting:.3f} s; setpoint age '
                f'when applied: mean {ages.mean():.1f} ms, max {ages.max():.1f} ms')

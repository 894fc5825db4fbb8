"""Assembling a load-sharing loop's ticks from the arms' capacity samples (no ROS: the node only feeds it).

One split per tick: a tick is complete when every arm's sample of it is in — the samples with the same
stamp (a lockstep simulation, synchronised drivers); arms whose stamps never coincide (independent
drivers) form a tick when every arm has sent a sample newer than the previous split's — never on every
arrival, never mixing a fresh and a superseded sample of an arm.

Ages are measured on the loop's clock (``now_ns``, e.g. a node's sim time). A sample is **stale** when it
is older than ``timeout_ns``, or stamped more than ``lag_ns`` ahead of the clock (from another clock:
it would otherwise count as fresh until the clock got there); one less far ahead is fresh (a clock
that lags, e.g. the last /clock message received). A stale sample is never part of a split. A tick that
waits for arms whose last sample is stale gives a hold — the last valid split again — once per stamp.
An arm that has sent nothing since the assembler started (``start_ns``, e.g. a re-activated node's clock)
is stale only once a timeout has passed since then: each arm gets a period to deliver (after a step back
of the clock, an arm without a sample is stale at once).
A sample older than the arm's newest fresh one (delivered out of order) is dropped; the same sample
again (a driver slower than the sample rate) is ignored; the clock stepping back (a restarted
simulation) forgets every arm's samples.

Stamps and times are integer nanoseconds; a sample is any object (the node passes its message).
"""
from dataclasses import dataclass
from typing import Any, Optional, Sequence, Tuple

__all__ = ['TickAssembler', 'TickEvent', 'SPLIT', 'HOLD', 'WAIT', 'OUT_OF_ORDER', 'REPEATED']

#: What a sample caused: a complete tick to split, a hold (the tick waits for stale arms), nothing yet,
#: the sample dropped as out of order, or ignored as already used.
SPLIT, HOLD, WAIT, OUT_OF_ORDER, REPEATED = 'split', 'hold', 'wait', 'out_of_order', 'repeated'


@dataclass(frozen=True)
class TickEvent:
    """What one sample caused (:meth:`TickAssembler.offer`)."""

    kind: str                          # SPLIT, HOLD, WAIT, OUT_OF_ORDER or REPEATED
    samples: Tuple[Any, ...] = ()      # SPLIT: every arm's sample of the tick, in the order of ``arms``
    stale_arms: Tuple[str, ...] = ()   # HOLD: the arms the tick waits for whose last sample is stale
    behind_ns: int = 0                 # OUT_OF_ORDER: how far the sample is stamped before the arm's newest
    clock_step_back_ns: int = 0        # > 0: the clock went back this much before the sample; all arms start over


class TickAssembler:
    """Pairs the arms' samples into ticks (see the module's docstring for the rules)."""

    def __init__(self, arms: Sequence[str], timeout_ns: int, lag_ns: int, start_ns: Optional[int] = None):
        self.arms = tuple(arms)
        self.timeout_ns = int(timeout_ns)
        self.lag_ns = int(lag_ns)
        self.start_ns = start_ns    # ns on the loop's clock (None: an arm without a sample is stale at once)
        self._latest = {arm: None for arm in self.arms}   # arm -> (stamp ns, sample) last accepted
        self._new = {arm: {} for arm in self.arms}        # arm -> {stamp ns: sample} not yet split
        self._used = {arm: None for arm in self.arms}     # arm -> stamp ns of its sample in the last split
        self._held_stamps = set()   # stamps a hold was already given for while waiting
        self._last_now = None       # ns, the clock at the last sample (detects a step back)

    def is_ahead(self, stamp_ns: int, now_ns: int) -> bool:
        """Further ahead of the clock than the lag tolerance: from another clock."""
        return stamp_ns - now_ns > self.lag_ns

    def is_stale(self, stamp_ns: int, now_ns: int) -> bool:
        """Older than the timeout, or from another clock (:meth:`is_ahead`)."""
        return now_ns - stamp_ns > self.timeout_ns or self.is_ahead(stamp_ns, now_ns)

    def _arm_stale(self, arm, now_ns):
        """The arm's last accepted sample is stale; an arm without one: once a timeout has passed since
        ``start_ns`` (at once without it)."""
        latest = self._latest[arm]
        if latest is None:
            return self.start_ns is None or now_ns - self.start_ns > self.timeout_ns
        return self.is_stale(latest[0], now_ns)

    def stale_arms(self, now_ns: int) -> list:
        """The arms without a sample (since ``start_ns``, for longer than the timeout) or whose last accepted
        sample is stale, in the order of ``arms``."""
        return [arm for arm in self.arms if self._arm_stale(arm, now_ns)]

    def latest_stamp(self, arm: str) -> Optional[int]:
        """The stamp (ns) of the arm's last accepted sample (None: none since the start or the last step back)."""
        latest = self._latest[arm]
        return None if latest is None else latest[0]

    def offer(self, arm: str, stamp_ns: int, sample: Any, now_ns: int, holding: bool) -> TickEvent:
        """Take one arm's sample at clock time ``now_ns``; ``holding``: a split exists that a hold would repeat."""
        step_back = self._step_back(now_ns)
        previous = self._latest[arm]
        if previous is not None and stamp_ns < previous[0]:
            if not self.is_stale(previous[0], now_ns):
                # A delayed sample arriving after a newer one: the newer one stays (a split never goes
                # back to superseded data).
                return TickEvent(OUT_OF_ORDER, behind_ns=previous[0] - stamp_ns, clock_step_back_ns=step_back)
            # The newer one is stale (e.g. from another clock, far ahead): this arm starts over.
            self._new[arm].clear()
            self._used[arm] = None
        self._latest[arm] = (stamp_ns, sample)
        if self._used[arm] is not None and stamp_ns <= self._used[arm]:
            return TickEvent(REPEATED, clock_step_back_ns=step_back)
        new = self._new[arm]
        new[stamp_ns] = sample
        for old in [k for k in new if k < stamp_ns - self.timeout_ns]:   # can no longer be part of a fresh split
            del new[old]
        return self._tick(stamp_ns, now_ns, holding, step_back)

    def _tick(self, stamp_ns, now_ns, holding, step_back):
        """The tick whose samples are all in; or, if the arms it waits for are stale, a hold."""
        for new in self._new.values():   # a stale sample can never be part of a fresh split
            for k in [k for k in new if self.is_stale(k, now_ns)]:
                del new[k]
        first, *others = self.arms
        common = set(self._new[first]).intersection(*(self._new[arm] for arm in others))
        if common:                                          # every arm's sample of one tick (same stamp)
            tick = min(common)
            stamps = [tick] * len(self.arms)
        elif all(self._new.values()):                       # arms whose stamps never coincide: each one's newest
            stamps = [max(self._new[arm]) for arm in self.arms]
        else:                                               # waiting for the others: the deadline
            if not holding:                                 # nothing to hold yet
                return TickEvent(WAIT, clock_step_back_ns=step_back)
            waiting = [arm for arm in self.arms if not self._new[arm]]
            stale = tuple(arm for arm in waiting if self._arm_stale(arm, now_ns))
            if stale and stamp_ns not in self._held_stamps:
                self._held_stamps.add(stamp_ns)
                return TickEvent(HOLD, stale_arms=stale, clock_step_back_ns=step_back)
            return TickEvent(WAIT, clock_step_back_ns=step_back)
        samples = tuple(self._new[arm][k] for arm, k in zip(self.arms, stamps))
        for arm, used in zip(self.arms, stamps):
            self._used[arm] = used
            self._new[arm] = {k: v for k, v in self._new[arm].items() if k > used}
        self._held_stamps.clear()
        return TickEvent(SPLIT, samples=samples, clock_step_back_ns=step_back)

    def _step_back(self, now_ns):
        """The clock went back (a restarted simulation): forget every arm's samples; returns by how much."""
        back = 0
        if self._last_now is not None and now_ns < self._last_now:
            back = self._last_now - now_ns
            for arm in self.arms:
                self._latest[arm], self._used[arm] = None, None
                self._new[arm].clear()
            self._held_stamps.clear()
            self.start_ns = None    # a restarted clock: an arm without a sample is stale at once
        self._last_now = now_ns
        return back

"""First-come dealing of a split evaluation's PyBullet rollouts across the workers.

A next-best-action evaluation runs on every worker at once with the same draws,
so every worker builds the same start states in the same order and screens them
the same way. The states the screen leaves to PyBullet are then handed out one at
a time, to whichever worker asks next, from a counter in shared memory. A fixed
deal (every other state) measured a 4 % spread between two workers run one after
the other, but 35-60 % on some queries with both running at once: the two vCPUs
here are not equally fast from moment to moment. With first-come dealing a slowed
worker simply takes fewer states.

Each deal owns one slot of (generation, next index) and one lock. The server only
writes a slot (never waits on its lock, so the event loop never waits on a worker):
it sets the generation when the deal starts and clears it when it ends, so a worker
still running a cancelled job stops taking states instead of taking them from a
later deal. A worker killed while it holds a slot's lock (a window of microseconds)
leaves that lock taken: the others give up on it after ``LOCK_TIMEOUT_S``, and when
the deal ends the server finds the lock taken (a try that does not wait) and
retires the slot. A deal that left states undecided, whatever the cause, is scored
again in full with a fixed deal (``evaluation._parts``).
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from cobra_ppm.core.physics import Share, StaticShare

SLOTS = 64  # concurrent split evaluations with a first-come deal; more fall back to fixed
LOCK_TIMEOUT_S = 0.5  # a worker waits this long for a slot's lock, then stops taking

# what crosses the pipe to a worker: ("static", part, parts) | ("counter", slot, gen, lead)
ShareSpec = tuple[Any, ...]


def fixed_deal(parts: int) -> list[ShareSpec]:
    """Every ``parts``-th state from each part: the deal when no slot can be used."""
    return [("static", k, parts) for k in range(parts)]


class Counters:
    """The slots in shared memory; created by the pool before any worker is spawned."""

    def __init__(self, ctx: Any, slots: int = SLOTS) -> None:
        self.array = ctx.RawArray("q", 2 * slots)
        self.locks = [ctx.Lock() for _ in range(slots)]
        self._free = list(range(slots))
        self._generation = 0
        self.retired = 0

    @property
    def shared(self) -> tuple[Any, list[Any]]:
        """What every worker gets at spawn."""
        return self.array, self.locks

    @contextlib.contextmanager
    def deal(self, parts: int) -> Iterator[list[ShareSpec]]:
        """The share of each of ``parts`` jobs for one evaluation."""
        if parts == 1 or not self._free:
            yield fixed_deal(parts)
            return
        slot = self._free.pop()
        self._generation += 1
        # Written without the lock. A straggler of an earlier deal inside its critical
        # section can at worst write its old index + 1 over the reset: states are then
        # skipped, never dealt twice, and the skip is caught as an undecided sample.
        self.array[2 * slot + 1] = 0
        self.array[2 * slot] = self._generation  # after the reset: the deal is open
        try:
            yield [("counter", slot, self._generation, k == 0) for k in range(parts)]
        finally:
            self.array[2 * slot] = 0  # stragglers of this deal stop taking states
            lock = self.locks[slot]
            if lock.acquire(block=False):  # free: the slot is healthy
                lock.release()
                self._free.insert(0, slot)
            else:  # held by a worker that died inside (or, rarely, one inside right now)
                self.retired += 1


@dataclass(frozen=True)
class CounterShare:
    """A worker's side of a first-come deal (one rollout call per deal)."""

    array: Any
    lock: Any
    slot: int
    generation: int
    lead: bool

    def indices(self, count: int) -> Iterator[int]:
        base = 2 * self.slot
        while True:
            if not self.lock.acquire(timeout=LOCK_TIMEOUT_S):
                return  # a worker died holding it: the server scores this again
            try:
                if self.array[base] != self.generation:
                    return  # the deal is over (its request failed or was cancelled)
                index = self.array[base + 1]
                if index >= count:
                    return
                self.array[base + 1] = index + 1
            finally:
                self.lock.release()
            yield index


def share_from_spec(spec: ShareSpec, shared: tuple[Any, list[Any]]) -> Share:
    if spec[0] == "static":
        return StaticShare(int(spec[1]), int(spec[2]))
    if spec[0] == "counter":
        array, locks = shared
        slot = int(spec[1])
        return CounterShare(array, locks[slot], slot, int(spec[2]), bool(spec[3]))
    raise ValueError(f"unknown share {spec!r}")

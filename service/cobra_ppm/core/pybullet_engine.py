"""The model's transition function: headless PyBullet rigid-body simulation.

One ``p.DIRECT`` client per simulator object (so one per worker process: PyBullet
is single-threaded per client and not fork-safe once connected). Every start state
gets fresh bodies: SPEC §5 notes that a pose reset or ``restoreState`` leaves
contact caches behind, so the same start state would give bit-different end
states depending on what ran before. Removing the blocks and creating new ones on
the kept table (with ``resetSimulation`` only every ``REBUILD_EVERY`` rollouts)
measured bit-for-bit equal to a fresh world after any history, at half the cost
of a full rebuild; every rollout is a pure function of its start state, so the
same seed gives the same answer whatever ran before (tested).

Two ways to run a rollout, behind the same ``rollout(batch)``:

* ``early_stop=False`` (the reference): every start state is simulated for the
  full horizon and judged on its end state.
* ``early_stop=True``: a rollout stops as soon as its verdict is known. Once the
  placed block has landed, a block tilted past ``fall_tilt`` or moved past
  ``fall_move`` (or past the verdict's own thresholds) decides "unstable"; every
  block at rest for ``rest_window`` seconds decides "stable" and the current pose
  is taken as the end pose.

The stop thresholds are measured, not guessed: ``benchmarks/calibrate_stop.py``
records full-horizon traces of the start states the screen leaves to PyBullet
(two independent recordings, 3,063 and 2,485 states, from queries on towers the
benchmark does not use) and replays candidate rules on them. The rule below needs
46.5 physics steps per rollout on average, against 73.2 for the first, more
cautious rule (at rest for 0.08 s at 2 mm/s and 0.02 rad/s, no early fall), and
decided 3,063 / 3,063 and 2,482 / 2,485 as the full horizon did (the first rule:
all and 2,484). The angular speed is what matters: a block that has stopped
turning 0.05 s after landing stays, while sliding dies out within a millimetre;
a 0.04 rad/s threshold or a 6° fall tilt began to differ more.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from cobra_ppm.core.physics import WHOLE, RolloutBatch, RolloutResult, Share, up_axes
from cobra_ppm.core.types import PhysicsConfig
from cobra_ppm.errors import DeadlineExceeded

# the table world is kept between rollouts (blocks are added, simulated and removed,
# which was measured bit-for-bit equal to a fresh world); a periodic full rebuild
# bounds whatever a long-lived client accumulates
REBUILD_EVERY = 5000


@dataclass(frozen=True)
class EarlyStop:
    """When a rollout may stop before the horizon (thresholds in SI units)."""

    check_every: int = 4  # physics steps between checks
    rest_linear: float = 1e-2  # m/s: at most this, every block counts as at rest ...
    rest_angular: float = 3e-2  # rad/s
    rest_window: float = 0.015  # s ... for this long (0.015 s: one check)
    min_time: float = 0.05  # s, never decide before this (plus a drop's fall)
    fall_tilt: float = 7.0  # degrees: a landed block tilted this far does not come back
    fall_move: float = 0.008  # m: nor one moved this far from its rest pose


class PyBulletSimulator:
    """A :class:`~cobra_ppm.core.physics.Simulator` backed by one headless PyBullet client."""

    def __init__(
        self,
        config: PhysicsConfig | None = None,
        *,
        early_stop: bool = True,
        stop_rule: EarlyStop | None = None,
    ) -> None:
        self.config = config or PhysicsConfig()
        self.early_stop = early_stop
        self.stop_rule = stop_rule or EarlyStop()
        self._p: Any = None
        self._client: int | None = None
        self._table: int | None = None
        self._shapes: dict[tuple[float, float, float], int] = {}
        self._since_rebuild = 0
        self.rollouts = 0
        self.steps = 0
        # checked between rollouts; a worker sets it to its cancel event's is_set
        self.interrupt: Callable[[], bool] | None = None
        # which start states this engine simulates itself (see physics.Share)
        self.share: Share = WHOLE

    # -- lifecycle ---------------------------------------------------------------

    def _connect(self) -> tuple[Any, int]:
        if self._client is None:
            import pybullet  # imported here: the module must import without a client

            self._p = pybullet
            self._client = pybullet.connect(pybullet.DIRECT)
        return self._p, self._client

    def close(self) -> None:
        """Disconnect the client; safe to call twice."""
        if self._client is not None:
            try:
                self._p.disconnect(physicsClientId=self._client)
            finally:
                self._client = None
                self._table = None

    def __enter__(self) -> PyBulletSimulator:
        self._connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:  # best effort; close() is the real API
        with contextlib.suppress(Exception):
            self.close()

    # -- the transition ----------------------------------------------------------

    def rollout(self, batch: RolloutBatch) -> RolloutResult:
        n = batch.count
        stable = np.zeros(n, dtype=bool)
        displacement = np.full(n, np.nan)
        tilt = np.full(n, np.nan)
        steps = np.zeros(n, dtype=np.int64)
        decided = np.zeros(n, dtype=bool)
        for i in self.share.indices(n):
            if self.interrupt is not None and self.interrupt():
                raise DeadlineExceeded("computation cancelled: the request's deadline passed")
            stable[i], displacement[i], tilt[i], steps[i] = self._simulate(batch, i)
            decided[i] = True
        self.rollouts += int(decided.sum())
        self.steps += int(steps.sum())
        return RolloutResult(stable, displacement, tilt, steps, None if decided.all() else decided)

    def _world(self) -> tuple[Any, int]:
        """The table world, built once per client and rebuilt every ``REBUILD_EVERY`` rollouts."""
        p, cid = self._connect()
        if self._table is None or self._since_rebuild >= REBUILD_EVERY:
            cfg = self.config
            p.resetSimulation(physicsClientId=cid)
            p.setGravity(0.0, 0.0, cfg.gravity, physicsClientId=cid)
            p.setTimeStep(1.0 / cfg.rate_hz, physicsClientId=cid)
            plane = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=cid)
            self._table = p.createMultiBody(0.0, plane, physicsClientId=cid)
            p.changeDynamics(
                self._table, -1, lateralFriction=cfg.table_friction, physicsClientId=cid
            )
            self._shapes = {}
            self._since_rebuild = 0
        self._since_rebuild += 1
        return p, cid

    def _build(self, batch: RolloutBatch, index: int) -> list[int]:
        """Add the blocks of one start state to the table world."""
        p, cid = self._world()
        bodies = []
        for b in range(batch.n_blocks):
            size = (float(batch.sizes[b, 0]), float(batch.sizes[b, 1]), float(batch.sizes[b, 2]))
            shape = self._shapes.get(size)
            if shape is None:
                shape = p.createCollisionShape(
                    p.GEOM_BOX, halfExtents=[s / 2 for s in size], physicsClientId=cid
                )
                self._shapes[size] = shape
            body = p.createMultiBody(
                float(batch.masses[b]),
                shape,
                basePosition=batch.positions[index, b].tolist(),
                baseOrientation=batch.orientations[index, b].tolist(),
                physicsClientId=cid,
            )
            p.changeDynamics(
                body, -1, lateralFriction=float(batch.frictions[b]), physicsClientId=cid
            )
            bodies.append(body)
        return bodies

    def _clear(self, bodies: list[int]) -> None:
        for body in bodies:
            self._p.removeBody(body, physicsClientId=self._client)

    def _judge(
        self,
        reference: list[tuple[float, float, float]],
        up0: list[tuple[float, float, float]],
        bodies: list[int],
    ) -> tuple[bool, float, float]:
        """IsStable of the current poses (plain floats: this runs every few steps)."""
        p, cid = self._p, self._client
        disp = 0.0
        min_cos = 1.0
        for body, ref, up in zip(bodies, reference, up0, strict=True):
            (x, y, z), (qx, qy, qz, qw) = p.getBasePositionAndOrientation(body, physicsClientId=cid)
            disp = max(disp, math.dist((x, y, z), ref))
            ux, uy = 2 * (qx * qz + qw * qy), 2 * (qy * qz - qw * qx)
            uz = 1 - 2 * (qx * qx + qy * qy)
            min_cos = min(min_cos, ux * up[0] + uy * up[1] + uz * up[2])
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, min_cos))))
        cfg = self.config
        return disp < cfg.move_threshold and tilt < cfg.tilt_threshold_deg, disp, tilt

    def _simulate(self, batch: RolloutBatch, index: int) -> tuple[bool, float, float, int]:
        bodies = self._build(batch, index)
        try:
            return self._run(batch, index, bodies)
        finally:
            self._clear(bodies)

    def _run(
        self, batch: RolloutBatch, index: int, bodies: list[int]
    ) -> tuple[bool, float, float, int]:
        p, cid = self._p, self._client
        total = self.config.steps
        reference = [tuple(map(float, r)) for r in batch.rest_positions[index]]
        up0 = [tuple(map(float, u)) for u in up_axes(batch.orientations[index])]
        if not self.early_stop:
            for _ in range(total):
                p.stepSimulation(physicsClientId=cid)
            stable, disp, tilt = self._judge(reference, up0, bodies)  # type: ignore[arg-type]
            return stable, disp, tilt, total

        rule = self.stop_rule
        dt = 1.0 / self.config.rate_hz
        window = max(1, math.ceil(rule.rest_window / dt / rule.check_every))
        # the drop of a released block must be over before "at rest" means anything
        drop = float(np.max(batch.positions[index, :, 2] - batch.rest_positions[index, :, 2]))
        min_steps = int(max(rule.min_time, math.sqrt(max(drop, 0.0) * 2 / 9.81) + 0.05) / dt)
        # no check can decide before min_steps: step straight to the first one that can
        # (the same check steps as checking all along, so the same verdicts)
        every = rule.check_every
        step = min(total, max(0, math.ceil(min_steps / every) - 1) * every)
        for _ in range(step):
            p.stepSimulation(physicsClientId=cid)
        quiet = 0
        while step < total:
            for _ in range(min(rule.check_every, total - step)):
                p.stepSimulation(physicsClientId=cid)
            step = min(step + rule.check_every, total)
            stable, disp, tilt = self._judge(reference, up0, bodies)  # type: ignore[arg-type]
            # before min_steps a released block is still falling, which is not toppling
            falling = not stable or tilt >= rule.fall_tilt or disp >= rule.fall_move
            if falling and step >= min_steps:
                return False, disp, tilt, step
            resting = True
            for body in bodies:
                lin, ang = p.getBaseVelocity(body, physicsClientId=cid)
                if math.hypot(*lin) > rule.rest_linear or math.hypot(*ang) > rule.rest_angular:
                    resting = False
                    break
            quiet = quiet + 1 if resting and step >= min_steps else 0
            if quiet >= window:
                return True, disp, tilt, step
        stable, disp, tilt = self._judge(reference, up0, bodies)  # type: ignore[arg-type]
        return stable, disp, tilt, total

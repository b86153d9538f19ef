"""Calibrate the early-stop rule and the dropped-block screen band on recorded trajectories.

The fast path simulates only the start states the static screen leaves ambiguous.
This script collects exactly those states from real queries (next-best-action and
stability queries on random towers drawn with seeds the benchmark does not use),
simulates each for the full 2 s horizon while recording, at every physics step, the
largest displacement and tilt of any block and the largest linear and angular speed,
and then replays candidate stop rules offline on those recordings: for each rule,
the mean number of physics steps it needs and how many verdicts differ from the
full-horizon verdict on the same start state.

    python benchmarks/calibrate_stop.py record --towers 14 --seed 777 --out /tmp/a.npz  # ~7 min
    python benchmarks/calibrate_stop.py record --towers 12 --seed 999 --out /tmp/b.npz
    python benchmarks/calibrate_stop.py analyse /tmp/a.npz /tmp/b.npz

The defaults of ``cobra_ppm.core.pybullet_engine.EarlyStop`` come from these tables
(both recordings, seeds 777 and 999).
"""

from __future__ import annotations

import argparse
import math
from typing import Any

import numpy as np

from cobra_ppm.bench.workload import action_towers, stability_towers
from cobra_ppm.core.envelope import EarlyStop, Envelope
from cobra_ppm.core.physics import REFERENCE, RolloutBatch, RolloutOptions, RolloutResult, up_axes
from cobra_ppm.core.pybullet_engine import PyBulletSimulator
from cobra_ppm.core.reasoner import Reasoner
from cobra_ppm.core.screen import (
    ScreenedSimulator,
    ScreenThresholds,
    contact_margins,
    screen_applies,
)
from cobra_ppm.core.types import PhysicsConfig


class Recorder(PyBulletSimulator):
    """Full-horizon rollouts that keep per-step traces (disp, tilt, |v|, |ω|)."""

    def __init__(self) -> None:
        super().__init__()
        self.traces: list[np.ndarray] = []
        self.kinds: list[str] = []
        self.kind = ""
        self.drops: list[float] = []
        self.margins: list[float] = []
        self.top_limited: list[bool] = []
        self.applies: list[bool] = []
        self.verdicts: list[bool] = []

    def rollout(self, batch: RolloutBatch, options: RolloutOptions = REFERENCE) -> RolloutResult:
        # every state the screen leaves is recorded over the full horizon (no early stop)
        per_contact = contact_margins(batch)
        lift = batch.positions[..., 2] - batch.rest_positions[..., 2]
        drops = lift.max(axis=1)
        top = (drops > 1e-9) & (lift[:, -1] == drops)
        top &= np.argmin(per_contact, axis=1) == batch.n_blocks - 1
        self.margins.extend(per_contact.min(axis=1).tolist())
        self.drops.extend(drops.tolist())
        self.top_limited.extend(top.tolist())
        self.applies.extend(screen_applies(batch, ScreenThresholds()).tolist())
        self.kinds.extend([self.kind] * batch.count)
        return super().rollout(batch)

    def _run_full(self, batch: RolloutBatch, index: int, bodies: list[int]) -> Any:
        p, cid = self._p, self._client
        reference = [tuple(map(float, r)) for r in batch.rest_positions[index]]
        up0 = [tuple(map(float, u)) for u in up_axes(batch.orientations[index])]
        total = self.config.steps
        trace = np.zeros((total, 4))
        for step in range(total):
            p.stepSimulation(physicsClientId=cid)
            _, disp, tilt = self._judge(reference, up0, bodies)  # type: ignore[arg-type]
            lin = ang = 0.0
            for body in bodies:
                v, w = p.getBaseVelocity(body, physicsClientId=cid)
                lin, ang = max(lin, math.hypot(*v)), max(ang, math.hypot(*w))
            trace[step] = disp, tilt, lin, ang
        self.traces.append(trace)
        stable, disp, tilt = self._judge(reference, up0, bodies)  # type: ignore[arg-type]
        self.verdicts.append(stable)  # the engine's own horizon verdict, in float64
        return stable, disp, tilt, total


# the screen without the rules this script calibrates: everything they could decide
# is recorded, so their effect can be replayed
BASE_SCREEN = ScreenThresholds(
    fall_margin_drop=-math.inf, top_stable_margin=math.inf, top_fall_margin=-math.inf
)


def record(args: argparse.Namespace) -> None:
    fast = Reasoner(
        simulator=ScreenedSimulator(PyBulletSimulator()),
        envelope=Envelope(screen_thresholds=BASE_SCREEN),
    )
    recorder = Recorder()
    # the screen's ambiguous states go to the recorder instead of the early-stop engine
    fast.simulator.inner = recorder  # type: ignore[attr-defined]
    recorder.kind = "action"
    for i, tower in enumerate(action_towers(args.towers, seed=args.seed)):
        fast.next_best_action(tower, seed=10_000 + i)
        print(f"action tower {i}: {len(recorder.traces)} states so far", flush=True)
    recorder.kind = "stability"
    for i, tower in enumerate(stability_towers(args.towers * 4, seed=args.seed + 1)):
        fast.stability(tower, seed=20_000 + i)
    print(f"{len(recorder.traces)} states recorded", flush=True)
    np.savez_compressed(
        args.out,
        traces=np.stack(recorder.traces),
        verdicts=np.array(recorder.verdicts),
        applies=np.array(recorder.applies),
        kinds=np.array(recorder.kinds),
        drops=np.array(recorder.drops),
        margins=np.array(recorder.margins),
        top_limited=np.array(recorder.top_limited),
    )


def replay(
    traces: np.ndarray,
    drops: np.ndarray,
    *,
    check_every: int,
    rest_linear: float,
    rest_angular: float,
    rest_window: float,
    min_time: float,
    settle: float,
    fall_tilt: float = math.inf,
    fall_move: float = math.inf,
    final: np.ndarray,
    config: PhysicsConfig | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Verdicts and steps of one stop rule on recorded traces (n, T, 4); mirrors ``_run_early``.

    ``final`` is each state's full-horizon verdict, returned where the rule never stops.
    """
    config = config or PhysicsConfig()
    n, total, _ = traces.shape
    dt = 1.0 / config.rate_hz
    move_threshold, tilt_threshold = config.move_threshold, config.tilt_threshold_deg
    window = max(1, math.ceil(rest_window / dt / check_every))
    min_steps = np.maximum(min_time, np.sqrt(np.maximum(drops, 0) * 2 / 9.81) + settle) / dt
    min_steps = min_steps.astype(int)
    verdict = final.copy()
    steps = np.full(n, total)
    open_ = np.ones(n, dtype=bool)
    quiet = np.zeros(n, dtype=int)
    checks = list(range(check_every, total + 1, check_every))
    if total % check_every:
        checks.append(total)  # the engine checks at the horizon too
    for step in checks:
        disp, tilt, lin, ang = (traces[:, step - 1, k] for k in range(4))
        late = step >= min_steps
        falling = (disp >= move_threshold) | (tilt >= tilt_threshold)
        falling |= (tilt >= fall_tilt) | (disp >= fall_move)
        stop = open_ & late & falling
        verdict[stop], steps[stop] = False, step
        open_ &= ~stop
        resting = (lin <= rest_linear) & (ang <= rest_angular) & late
        quiet = np.where(resting, quiet + 1, 0)
        stop = open_ & (quiet >= window)
        verdict[stop], steps[stop] = True, step
        open_ &= ~stop
        if not open_.any():
            break
    return verdict, steps


# the first rule (before this calibration) and the rule the engine runs now
FIRST = dict(
    check_every=4,
    rest_linear=2e-3,
    rest_angular=2e-2,
    rest_window=0.08,
    min_time=0.05,
    settle=0.05,
    fall_tilt=math.inf,
    fall_move=math.inf,
)
_rule = EarlyStop()
CURRENT = dict(
    check_every=_rule.check_every,
    rest_linear=_rule.rest_linear,
    rest_angular=_rule.rest_angular,
    rest_window=_rule.rest_window,
    min_time=_rule.min_time,
    settle=0.05,
    fall_tilt=_rule.fall_tilt,
    fall_move=_rule.fall_move,
)


def analyse(args: argparse.Namespace) -> None:
    loaded = [dict(np.load(path)) for path in args.paths]  # each file read once
    recordings = []
    for path, data in zip(args.paths, loaded, strict=True):
        traces = data["traces"].astype(float)
        final = horizon_verdicts(data)
        recordings.append((traces, data["drops"], final))
        print(
            f"{path}: {len(traces)} ambiguous states "
            f"({np.sum(data['kinds'] == 'action')} from placements), "
            f"{100 * final.mean():.1f} % stand at the horizon"
        )
    print("per recording: mean physics steps / verdicts that differ from the full horizon")

    def row(label: str, **rule: Any) -> None:
        cells = []
        for traces, drops, final in recordings:
            verdict, steps = replay(traces, drops, final=final, **{**CURRENT, **rule})
            cells.append(f"{steps.mean():5.1f} / {int(np.sum(verdict != final)):3d}")
        print(f"  {label:58s}", "   ".join(cells))

    screen_rules(loaded)
    row("first rule (0.08 s at 2 mm/s, 0.02 rad/s; no early fall)", **FIRST)
    row("current rule (EarlyStop defaults)")
    print("at rest (linear / angular speed, window), current fall rule:")
    for window in (0.03, 0.015):
        for lin in (3e-3, 1e-2):
            for ang in (2e-2, 3e-2, 4e-2):
                row(
                    f"window {window} s, {lin} m/s, {ang} rad/s",
                    rest_window=window,
                    rest_linear=lin,
                    rest_angular=ang,
                )
    print("falling (tilt / displacement that decide 'unstable' once landed), current rest rule:")
    for fall_tilt in (math.inf, 8.0, 7.0, 6.0, 5.0):
        for fall_move in (math.inf, 0.01, 0.008, 0.006):
            row(
                f"fall tilt {fall_tilt} deg, move {fall_move} m",
                fall_tilt=fall_tilt,
                fall_move=fall_move,
            )


def horizon_verdicts(data: Any) -> np.ndarray:
    """The full-horizon verdicts of a recording (older ones: from the last trace row)."""
    if "verdicts" in data:
        return np.asarray(data["verdicts"], dtype=bool)
    traces, config = data["traces"], PhysicsConfig()
    return np.asarray(
        (traces[:, -1, 0] < config.move_threshold) & (traces[:, -1, 1] < config.tilt_threshold_deg)
    )


def screen_rules(recordings: list[dict[str, np.ndarray]]) -> None:
    """What the drop rules of the screen decide, and how many of those differ."""
    t = ScreenThresholds()
    rules: dict[str, Any] = {
        f"dropped >= {t.fall_drop} m, margin < {t.fall_margin_drop} m: unstable": (
            lambda m, d, top: (d >= t.fall_drop) & (m < t.fall_margin_drop),
            False,
        ),
        f"own contact narrowest, margin < {t.top_fall_margin} m: unstable": (
            lambda m, d, top: top & (m < t.top_fall_margin),
            False,
        ),
        f"own contact narrowest, margin >= {t.top_stable_margin} m, "
        f"drop < {t.top_stable_drop} m: stable": (
            lambda m, d, top: top & (m >= t.top_stable_margin) & (d < t.top_stable_drop),
            True,
        ),
    }
    print("screen rules for a released block: states decided / decided differently")
    finals = [horizon_verdicts(data) for data in recordings]
    decided_by_any = [np.zeros(len(data["drops"]), dtype=bool) for data in recordings]
    for label, (rule, verdict) in rules.items():
        cells = []
        for k, (data, final) in enumerate(zip(recordings, finals, strict=True)):
            chosen = rule(data["margins"], data["drops"], data["top_limited"])
            if "applies" in data:
                chosen &= data["applies"]  # the screen decides only where it applies
            decided_by_any[k] |= chosen
            cells.append(f"{int(chosen.sum()):4d} / {int(np.sum(final[chosen] != verdict)):3d}")
        print(f"  {label:78s}", "   ".join(cells))
    shares = [f"{100 * d.mean():.1f} %" for d in decided_by_any]
    print("  share of the recorded states these rules decide:", ", ".join(shares))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    rec = sub.add_parser("record")
    rec.add_argument("--towers", type=int, default=12)
    rec.add_argument("--seed", type=int, default=777)
    rec.add_argument("--out", default="stop-traces.npz")
    ana = sub.add_parser("analyse")
    ana.add_argument("paths", nargs="+")
    args = parser.parse_args()
    record(args) if args.command == "record" else analyse(args)


if __name__ == "__main__":
    main()

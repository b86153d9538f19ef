"""Calibrate the early-stop rule and the dropped-block screen band on recorded trajectories.

The fast path simulates only the start states the static screen leaves ambiguous.
This script collects exactly those states from real queries (next-best-action and
stability queries on random towers drawn with seeds the benchmark does not use),
simulates each for the full 2 s horizon while recording, at every physics step, the
largest displacement and tilt of any block and the largest linear and angular speed,
and then replays candidate stop rules offline on those recordings: for each rule,
the mean number of physics steps it needs and how many verdicts differ from the
full-horizon verdict on the same start state.

    python benchmarks/calibrate_stop.py record --towers 12 --out /tmp/stop.npz   # ~3 min
    python benchmarks/calibrate_stop.py analyse /tmp/stop.npz

The defaults of ``cobra_ppm.core.pybullet_engine.EarlyStop`` come from this table.
"""

from __future__ import annotations

import argparse
import math
from typing import Any

import numpy as np

from cobra_ppm.bench.workload import action_towers, stability_towers
from cobra_ppm.core.physics import RolloutBatch, RolloutResult, up_axes
from cobra_ppm.core.pybullet_engine import PyBulletSimulator
from cobra_ppm.core.reasoner import Reasoner
from cobra_ppm.core.screen import static_margins


class Recorder(PyBulletSimulator):
    """Full-horizon rollouts that keep per-step traces (disp, tilt, |v|, |ω|)."""

    def __init__(self) -> None:
        super().__init__(early_stop=False)
        self.traces: list[np.ndarray] = []
        self.kinds: list[str] = []
        self.kind = ""
        self.drops: list[float] = []
        self.margins: list[float] = []

    def rollout(self, batch: RolloutBatch) -> RolloutResult:
        margins = static_margins(batch)
        drops = np.max(batch.positions[..., 2] - batch.rest_positions[..., 2], axis=1)
        self.margins.extend(margins.tolist())
        self.drops.extend(drops.tolist())
        self.kinds.extend([self.kind] * batch.count)
        return super().rollout(batch)

    def _run(self, batch: RolloutBatch, index: int, bodies: list[int]) -> Any:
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
        return stable, disp, tilt, total


def record(args: argparse.Namespace) -> None:
    fast = Reasoner(mode="fast")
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
        traces=np.stack(recorder.traces).astype(np.float32),
        kinds=np.array(recorder.kinds),
        drops=np.array(recorder.drops),
        margins=np.array(recorder.margins),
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
    rate_hz: float = 240.0,
    move_threshold: float = 0.02,
    tilt_threshold: float = 15.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Verdicts and steps of one stop rule on recorded traces (n, T, 4); mirrors ``_run``."""
    n, total, _ = traces.shape
    dt = 1.0 / rate_hz
    window = max(1, math.ceil(rest_window / dt / check_every))
    min_steps = np.maximum(min_time, np.sqrt(np.maximum(drops, 0) * 2 / 9.81) + settle) / dt
    min_steps = min_steps.astype(int)
    final = (traces[:, -1, 0] < move_threshold) & (traces[:, -1, 1] < tilt_threshold)
    verdict = final.copy()
    steps = np.full(n, total)
    open_ = np.ones(n, dtype=bool)
    quiet = np.zeros(n, dtype=int)
    for step in range(check_every, total + 1, check_every):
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


CURRENT = dict(
    check_every=4, rest_linear=2e-3, rest_angular=2e-2, rest_window=0.08, min_time=0.05, settle=0.05
)


def analyse(args: argparse.Namespace) -> None:
    data = np.load(args.path)
    traces, drops, kinds = data["traces"].astype(float), data["drops"], data["kinds"]
    final = (traces[:, -1, 0] < 0.02) & (traces[:, -1, 1] < 15.0)
    n = len(traces)
    print(
        f"{n} ambiguous states ({np.sum(kinds == 'action')} from placements), "
        f"{100 * final.mean():.1f} % stand at the horizon"
    )

    def row(label: str, **rule: Any) -> tuple[float, int]:
        verdict, steps = replay(traces, drops, **{**CURRENT, **rule})
        wrong = int(np.sum(verdict != final))
        print(
            f"  {label:58s} steps {steps.mean():6.1f}  differ {wrong:3d} ({100 * wrong / n:.2f} %)"
        )
        return float(steps.mean()), wrong

    row("current rule")
    print("stable side (rest window / thresholds / settle):")
    for window in (0.08, 0.06, 0.04, 0.03, 0.02):
        for lin, ang in ((2e-3, 2e-2), (5e-3, 5e-2), (1e-2, 1e-1)):
            for settle in (0.05, 0.02, 0.0):
                row(
                    f"window {window} lin {lin} ang {ang} settle {settle}",
                    rest_window=window,
                    rest_linear=lin,
                    rest_angular=ang,
                    settle=settle,
                    min_time=min(0.05, settle + 0.02),
                )
    print("falling side (tilt / displacement that decide 'unstable'):")
    for fall_tilt in (math.inf, 10.0, 8.0, 6.0, 5.0, 4.0, 3.0):
        for fall_move in (math.inf, 0.015, 0.01, 0.008, 0.006):
            row(f"fall tilt {fall_tilt} move {fall_move}", fall_tilt=fall_tilt, fall_move=fall_move)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    rec = sub.add_parser("record")
    rec.add_argument("--towers", type=int, default=12)
    rec.add_argument("--seed", type=int, default=777)
    rec.add_argument("--out", default="stop-traces.npz")
    ana = sub.add_parser("analyse")
    ana.add_argument("path")
    args = parser.parse_args()
    record(args) if args.command == "record" else analyse(args)


if __name__ == "__main__":
    main()

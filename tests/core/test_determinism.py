"""Same seed, same numbers: in this process, after unrelated work, and in a fresh process."""

from __future__ import annotations

import json
import subprocess
import sys

from cobra_ppm.core.reasoner import Reasoner
from cobra_ppm.core.types import Block, Tower

TOWER = Tower((Block((0.0, 0.0, 0.0375)), Block((0.02, 0.01, 0.1125)), Block((0.035, 0.0, 0.1875))))

SCRIPT = """
import json
from cobra_ppm.core.reasoner import Reasoner
from cobra_ppm.core.types import Block, Tower
tower = Tower((Block((0.0, 0.0, 0.0375)), Block((0.02, 0.01, 0.1125)),
               Block((0.035, 0.0, 0.1875))))
with Reasoner() as r:
    s = r.stability(tower, samples=30, seed=99).to_dict()
    a = r.next_best_action(Tower(tower.blocks[:2]), samples=8, seed=99, grid=(3, 3)).to_dict()
print(json.dumps({"s": s, "a": a}))
"""


def numbers(answer: dict) -> dict:
    return {k: v for k, v in answer.items() if k != "elapsed_ms"}


def test_same_seed_gives_identical_numbers_after_other_work_and_in_a_fresh_process():
    with Reasoner() as r:
        r.stability(Tower(TOWER.blocks[:1]), samples=5, seed=1)  # unrelated history
        here_s = r.stability(TOWER, samples=30, seed=99).to_dict()
        r.next_best_action(Tower(TOWER.blocks[:1]), samples=3, seed=4, grid=(2, 2))
        here_a = r.next_best_action(
            Tower(TOWER.blocks[:2]), samples=8, seed=99, grid=(3, 3)
        ).to_dict()
    out = subprocess.run(
        [sys.executable, "-c", SCRIPT], capture_output=True, text=True, check=True, timeout=240
    )
    fresh = json.loads(out.stdout.strip().splitlines()[-1])
    assert numbers(here_s) == numbers(fresh["s"])
    assert numbers(here_a) == numbers(fresh["a"])
    assert 0.0 < here_s["p_stable"] < 1.0  # a borderline tower, so the check means something


def test_different_seeds_draw_different_samples():
    with Reasoner() as r:
        a = r.stability(TOWER, samples=30, seed=1, return_samples=True)
        b = r.stability(TOWER, samples=30, seed=2, return_samples=True)
    assert a.samples_detail is not None and b.samples_detail is not None
    assert a.samples_detail[0].positions != b.samples_detail[0].positions

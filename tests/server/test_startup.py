"""The server process starts light: no torch, Pyro or PyBullet in it (the workers hold
them), and its imports run without the cyclic collector, then frozen."""

from __future__ import annotations

import subprocess
import sys


def run(code: str) -> str:
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout.strip()


def test_the_server_process_imports_no_torch_pyro_or_pybullet() -> None:
    loaded = run(
        "import sys, cobra_ppm.server.app, cobra_ppm.cli.serve;"
        "print(sorted(m for m in ('torch', 'pyro', 'pybullet') if m in sys.modules))"
    )
    assert loaded == "[]"


def test_startup_runs_without_the_collector_and_freezes_what_it_built() -> None:
    out = run(
        "import gc\n"
        "from cobra_ppm.server.startup import without_gc\n"
        "before = gc.get_freeze_count()\n"
        "with without_gc():\n"
        "    inside = gc.isenabled()\n"
        "    import cobra_ppm.server.app\n"
        "print(inside, gc.isenabled(), gc.get_freeze_count() > before + 10000)"
    )
    assert out == "False True True"

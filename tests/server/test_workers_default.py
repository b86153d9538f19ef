"""COBRA_WORKERS defaults to the container's CPU quota, read from fake cgroup files."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from cobra_ppm.server.settings import Settings, cgroup_cpu_quota, default_workers

CORES = len(os.sched_getaffinity(0))


def _write(folder: Path, **files: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in files.items():
        (folder / name.replace("__", ".")).write_text(text + "\n")
    return folder


@pytest.mark.parametrize(
    ("cpu_max", "quota"),
    [("150000 100000", 1.5), ("100000 100000", 1.0), ("max 100000", None), ("50000 100000", 0.5)],
)
def test_cgroup_v2_cpu_max_gives_the_quota_in_cpus(
    tmp_path: Path, cpu_max: str, quota: float | None
) -> None:
    root = _write(tmp_path, cpu__max=cpu_max)
    assert cgroup_cpu_quota(root) == quota


def test_cgroup_v1_quota_and_period_are_the_fallback(tmp_path: Path) -> None:
    _write(tmp_path / "cpu,cpuacct", cpu__cfs_quota_us="250000", cpu__cfs_period_us="100000")
    assert cgroup_cpu_quota(tmp_path) == 2.5
    _write(tmp_path / "cpu", cpu__cfs_quota_us="-1", cpu__cfs_period_us="100000")
    assert cgroup_cpu_quota(tmp_path) is None  # cpu/ is read first: -1 means no quota


def test_no_cgroup_files_means_no_quota(tmp_path: Path) -> None:
    assert cgroup_cpu_quota(tmp_path) is None
    assert default_workers(tmp_path) == CORES


def test_default_workers_rounds_a_fractional_quota_up_and_never_exceeds_the_cores(
    tmp_path: Path,
) -> None:
    assert default_workers(_write(tmp_path / "a", cpu__max="50000 100000")) == 1
    assert default_workers(_write(tmp_path / "b", cpu__max="150000 100000")) == min(2, CORES)
    assert default_workers(_write(tmp_path / "c", cpu__max="6400000 100000")) == CORES


def test_settings_take_the_quota_when_cobra_workers_is_unset(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    root = _write(tmp_path, cpu__max="100000 100000")
    monkeypatch.delenv("COBRA_WORKERS", raising=False)
    monkeypatch.setattr("cobra_ppm.server.settings.CGROUP_ROOT", root)
    assert Settings().workers == 1
    monkeypatch.setenv("COBRA_WORKERS", "3")
    assert Settings().workers == 3  # an explicit setting wins

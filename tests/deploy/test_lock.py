"""Checks of docker/requirements-server.lock, offline: would ``pip install --require-hashes``
accept it, and does it lock what pyproject.toml asks for?

pip's hash-checking mode refuses a requirements file unless every requirement is pinned
with ``==`` and carries a hash, and every dependency of every requirement is itself in
the file. The checks below say the same of the lock without a download:

- its form: each entry ``name==version`` with sha256 hashes, nothing else (no URL, no
  editable, no index of this machine);
- its roots: pyproject's base dependencies, the ``[server]`` extra and the build
  requirements are each locked at a version their specifier admits; torch is the README's
  release, CPU build;
- its closure: pip-compile's ``# via`` annotations (the dependency graph it read from the
  packages' metadata) name only locked packages or pyproject itself, and every package
  installed here at the locked version has all its dependencies locked at admitted
  versions.

How the lock is made, and how to remake it, is in docs/deploy.md.
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass, field
from importlib import metadata
from pathlib import Path

import pytest
from packaging.requirements import Requirement
from packaging.utils import canonicalize_name
from packaging.version import Version

ROOT = Path(__file__).resolve().parents[2]
LOCK = ROOT / "docker" / "requirements-server.lock"
CONSTRAINTS = ROOT / "docker" / "constraints-server.txt"
PYPROJECT = ROOT / "pyproject.toml"
ENTRY = re.compile(
    r"^(?P<name>[A-Za-z0-9][A-Za-z0-9._-]*)==(?P<version>[A-Za-z0-9.+!_-]+)"
    r"(?P<hashes>(?:\s+--hash=sha256:[0-9a-f]{64})+)$"
)
PROJECT_VIA = re.compile(r"^cobra-ppm \(pyproject\.toml(::build-system\.requires)?\)$")
CONSTRAINT_VIA = "-c docker/constraints-server.txt"


@dataclass
class Pin:
    name: str
    version: str
    hashes: list[str]
    via: list[str] = field(default_factory=list)


def parse_lock(text: str) -> tuple[dict[str, Pin], list[str]]:
    """The lock's entries by canonical name, and every line that is not a valid entry."""
    pins: dict[str, Pin] = {}
    problems: list[str] = []
    logical: list[str] = []
    pending = ""
    for raw in text.splitlines():
        if raw.rstrip().endswith("\\"):
            pending += raw.rstrip()[:-1] + " "
            continue
        logical.append(pending + raw)
        pending = ""
    if pending:
        problems.append(f"continued past the end: {pending!r}")
    last: Pin | None = None
    for line in logical:
        stripped = line.strip()
        if not stripped:
            last = None
            continue
        if stripped.startswith("#"):
            comment = stripped.lstrip("#").strip()
            if last is not None and comment:
                last.via.append(comment.removeprefix("via").strip())
            continue
        match = ENTRY.match(" ".join(stripped.split()))
        if match is None:
            problems.append(stripped[:120])
            last = None
            continue
        name = canonicalize_name(match["name"])
        if name in pins:
            problems.append(f"{name} locked twice")
        hashes = re.findall(r"sha256:([0-9a-f]{64})", match["hashes"])
        last = pins[name] = Pin(name, match["version"], hashes)
    for pin in pins.values():
        pin.via = [v for v in pin.via if v]
    return pins, problems


def project_requirements() -> dict[str, list[Requirement]]:
    project = tomllib.loads(PYPROJECT.read_text())
    return {
        "dependencies": [Requirement(r) for r in project["project"]["dependencies"]],
        "server": [Requirement(r) for r in project["project"]["optional-dependencies"]["server"]],
        "build": [Requirement(r) for r in project["build-system"]["requires"]],
    }


def root_problems(pins: dict[str, Pin]) -> list[str]:
    problems = []
    for group, requirements in project_requirements().items():
        for req in requirements:
            if req.marker is not None and not req.marker.evaluate():
                continue
            pin = pins.get(canonicalize_name(req.name))
            if pin is None:
                problems.append(f"{req} ({group}) is not locked")
            elif not req.specifier.contains(pin.version, prereleases=True):
                problems.append(f"{req} ({group}) but the lock has {pin.version}")
    return problems


def via_problems(pins: dict[str, Pin]) -> list[str]:
    """pip-compile's graph: every entry is wanted by pyproject or by another entry."""
    problems = []
    for pin in pins.values():
        if not pin.via:
            problems.append(f"{pin.name}: no '# via' (not wanted by anything?)")
        for parent in pin.via:
            if PROJECT_VIA.match(parent) or parent == CONSTRAINT_VIA:
                continue
            if canonicalize_name(parent) not in pins:
                problems.append(f"{pin.name} via {parent}, which is not locked")
    return problems


def installed_version(name: str) -> str | None:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def closure_problems(pins: dict[str, Pin]) -> tuple[list[str], list[str]]:
    """Dependencies missing from the lock, by the metadata of the packages installed here at
    the locked version; and the packages whose edges could be read that way."""
    readable = {
        pin.name: [Requirement(t) for t in metadata.requires(pin.name) or []]
        for pin in pins.values()
        if installed_version(pin.name) == pin.version
    }
    extras = requested_extras(
        [r for group in project_requirements().values() for r in group]
        + [r for reqs in readable.values() for r in reqs]
    )
    problems = []
    for name, requirements in readable.items():
        for req in requirements:
            if req.marker is not None and not any(
                req.marker.evaluate({"extra": extra}) for extra in ("", *extras.get(name, ()))
            ):
                continue
            dep = pins.get(canonicalize_name(req.name))
            if dep is None:
                problems.append(f"{name} {pins[name].version} needs {req}, which is not locked")
            elif not req.specifier.contains(dep.version, prereleases=True):
                problems.append(f"{name} needs {req}, the lock has {dep.version}")
    return problems, sorted(readable)


def requested_extras(wanted: list[Requirement]) -> dict[str, set[str]]:
    """The extras asked for, by canonical package name. Only unconditional asks count: an
    extra asked for under an extra of the asker (fastapi[standard]'s uvicorn[standard])
    is not installed."""
    extras: dict[str, set[str]] = {}
    for req in wanted:
        if req.extras and (req.marker is None or req.marker.evaluate({"extra": ""})):
            extras.setdefault(canonicalize_name(req.name), set()).update(req.extras)
    return extras


@pytest.fixture(scope="module")
def lock() -> dict[str, Pin]:
    pins, problems = parse_lock(LOCK.read_text())
    assert problems == [], "not a hash-pinned requirement (pip --require-hashes refuses)"
    return pins


def test_every_entry_is_pinned_with_sha256_hashes(lock: dict[str, Pin]) -> None:
    assert len(lock) >= 30
    for pin in lock.values():
        assert pin.hashes, pin.name
        assert len(set(pin.hashes)) == len(pin.hashes), pin.name
    text = LOCK.read_text()
    # nothing of this machine (its wheel folder, its local index) and no other index
    assert "/opt/" not in text and "file://" not in text
    assert not re.search(r"^\s*-(-index-url|-extra-index-url|-find-links|e|i|f)\b", text, re.M)


def test_the_lock_covers_pyproject_and_its_server_extra(lock: dict[str, Pin]) -> None:
    assert root_problems(lock) == []
    roots = {canonicalize_name(r.name) for group in project_requirements().values() for r in group}
    declared = {p.name for p in lock.values() if any(PROJECT_VIA.match(v) for v in p.via)}
    assert declared == roots  # the lock was made from this pyproject, not an older one


def test_torch_is_the_readmes_release_as_the_cpu_build(lock: dict[str, Pin]) -> None:
    torch = lock["torch"]
    assert torch.version == "2.13.0+cpu"
    readme = (ROOT / "README.md").read_text()
    assert f"torch=={Version(torch.version).public}" in readme
    assert "torch==2.13.0+cpu" in CONSTRAINTS.read_text().splitlines()
    # a CUDA build of torch drags these in; the CPU build needs none of them
    assert not [n for n in lock if n.startswith(("nvidia-", "triton", "cuda-"))]


def test_the_dependency_graph_is_closed(lock: dict[str, Pin]) -> None:
    assert via_problems(lock) == []
    problems, checked = closure_problems(lock)
    assert problems == []
    # the packages that matter were checked against their real metadata here
    for name in ("torch", "pyro-ppl", "fastapi", "pydantic", "grpcio", "numpy", "uvicorn"):
        if installed_version(name) == lock[name].version:
            assert name in checked


def test_the_checks_catch_a_broken_lock(lock: dict[str, Pin]) -> None:
    text = LOCK.read_text()
    # an entry without a hash, and an unpinned one: pip --require-hashes refuses both
    assert parse_lock(text.replace("    --hash=sha256:", "    # sha256:", 1))[1]
    assert parse_lock(text + "\nrequests>=2\n")[1]
    assert parse_lock(text + "\n-e .\n")[1]
    # a dependency left out: pip would fetch it without a hash and refuse
    pins = dict(lock)
    del pins["typing-extensions"]
    assert any("needs typing-extensions" in p for p in closure_problems(pins)[0])
    # an entry nothing wants any more (left over from an older pyproject)
    pins = dict(lock)
    pins["six"] = Pin("six", "1.16.0", ["0" * 64], ["cobra-ppm-old"])
    assert via_problems(pins)
    # a pin outside pyproject's range
    pins = dict(lock)
    pins["fastapi"] = Pin("fastapi", "0.100.0", ["0" * 64], lock["fastapi"].via)
    assert root_problems(pins)
    pins = dict(lock)
    del pins["pyro-ppl"]
    assert root_problems(pins)

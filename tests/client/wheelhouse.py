"""An offline wheelhouse: installed distributions of this venv packed back into wheels.

The distribution tests install ``cobra-ppm-client`` into fresh venvs with
``pip install --no-index --find-links WHEELHOUSE`` so that pip itself resolves its
dependencies from the wheel's metadata, with no network. The wheelhouse holds the
client's wheel and, re-packed from this venv's ``site-packages`` (the files its
RECORD lists, with a fresh RECORD), the dependency closure of the requirements.
"""

from __future__ import annotations

import base64
import hashlib
import re
import shutil
import subprocess
import sys
import tempfile
import zipfile
from collections.abc import Iterable
from importlib import metadata
from pathlib import Path

from packaging.requirements import Requirement
from packaging.utils import canonicalize_name

CLIENT = Path(__file__).resolve().parents[2] / "client"

# Files the installer writes, not part of a wheel.
_INSTALLER_FILES = {"INSTALLER", "REQUESTED", "direct_url.json", "RECORD"}


def closure(requirements: Iterable[str]) -> set[str]:
    """Canonical names of the installed distributions ``requirements`` pull in, transitively."""
    seen: set[str] = set()
    todo = [Requirement(r) for r in requirements]
    while todo:
        requirement = todo.pop()
        name = canonicalize_name(requirement.name)
        if name in seen:
            continue
        seen.add(name)
        for raw in metadata.distribution(requirement.name).requires or ():
            dependency = Requirement(raw)
            wanted = [{"extra": extra} for extra in requirement.extras] or [{"extra": ""}]
            if dependency.marker is None or any(dependency.marker.evaluate(e) for e in wanted):
                todo.append(dependency)
    return seen


def _record_hash(data: bytes) -> str:
    digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=")
    return f"sha256={digest.decode()}"


def repack(name: str, out_dir: Path) -> Path:
    """The installed distribution ``name`` as a wheel file in ``out_dir``."""
    dist = metadata.distribution(name)
    wheel_info = dist.read_text("WHEEL") or ""
    tags = re.findall(r"^Tag: (\S+)$", wheel_info, flags=re.MULTILINE) or ["py3-none-any"]
    stem = re.sub(r"[-_.]+", "_", dist.metadata["Name"])
    path = out_dir / f"{stem}-{dist.version}-{tags[0]}.whl"
    records: list[str] = []
    record_name = ""
    with zipfile.ZipFile(path, "w", zipfile.ZIP_STORED) as wheel:
        for file in dist.files or ():
            parts = Path(str(file)).parts
            if parts[0] == ".." or "__pycache__" in parts:
                continue  # scripts outside site-packages, bytecode
            if parts[0].endswith(".dist-info"):
                if parts[-1] == "RECORD":
                    record_name = str(file)
                if parts[-1] in _INSTALLER_FILES:
                    continue
            data = Path(str(file.locate())).read_bytes()
            wheel.writestr(str(file), data)
            records.append(f"{file},{_record_hash(data)},{len(data)}")
        records.append(f"{record_name},,")
        wheel.writestr(record_name, "\n".join(records) + "\n")
    return path


def wheelhouse(out_dir: Path, requirements: Iterable[str]) -> set[str]:
    """Re-pack the closure of ``requirements`` into ``out_dir``; returns the names packed."""
    names = closure(requirements)
    for name in sorted(names):
        repack(name, out_dir)
    return names


def client_wheel(out_dir: Path) -> Path:
    """The client's wheel, built into ``out_dir`` from a copy of ./client (the tree stays clean)."""
    with tempfile.TemporaryDirectory(prefix="cobra-client-src-") as folder:
        source = Path(folder) / "client"
        shutil.copytree(
            CLIENT, source, ignore=shutil.ignore_patterns("__pycache__", "build", "*.egg-info")
        )
        subprocess.run(
            [sys.executable, "-m", "pip", "--disable-pip-version-check", "wheel", "-q",
             "--no-deps", "--no-build-isolation", "-w", str(out_dir), str(source)],
            capture_output=True, text=True, timeout=300, check=True,
        )  # fmt: skip
    (wheel,) = out_dir.glob("cobra_ppm_client-*.whl")
    return wheel

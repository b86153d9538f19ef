"""``cobra-ppm-client`` as its own distribution: a wheel for Python >= 3.8 that needs only
httpx, installs offline into a fresh venv and answers a live server; ``[grpc]`` over gRPC.

Fresh venvs get their packages with ``pip install --no-index --find-links``: the client's
wheel, built here, and its dependencies re-packed from this venv (``wheelhouse.py``), so
pip resolves from the wheel's own metadata and nothing is downloaded.
"""

from __future__ import annotations

import ast
import json
import re
import subprocess
import sys
import venv
import zipfile
from email.parser import Parser
from pathlib import Path
from typing import Any

import pytest
from packaging.utils import canonicalize_name

from tests.client import wheelhouse

ROOT = Path(__file__).resolve().parents[2]
CLIENT = ROOT / "client"
PACKAGE = CLIENT / "cobra_ppm_client"
TOWER = {"blocks": [{"position": [0.0, 0.0, 0.0375]}, {"position": [0.02, 0.0, 0.1125]}]}
VERMIN = [
    str(Path(sys.executable).parent / "vermin"), "--no-tips", "--violations", "--eval-annotations",
    "--feature", "union-types", "-t=3.8-",
]  # fmt: skip


def pip(*args: str, timeout: float = 300) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "pip", "--disable-pip-version-check", *args],
        capture_output=True, text=True, timeout=timeout, check=True,
    )  # fmt: skip


@pytest.fixture(scope="module")
def wheel_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The client's wheel, built from a copy of ./client (the tree stays clean)."""
    out = tmp_path_factory.mktemp("wheels")
    wheelhouse.client_wheel(out)
    return out


@pytest.fixture(scope="module")
def client_wheel(wheel_dir: Path) -> Path:
    (wheel,) = wheel_dir.glob("cobra_ppm_client-*.whl")
    return wheel


def wheel_metadata(wheel: Path) -> Any:
    with zipfile.ZipFile(wheel) as archive:
        name = next(n for n in archive.namelist() if n.endswith(".dist-info/METADATA"))
        return Parser().parsestr(archive.read(name).decode())


def fresh_venv(path: Path) -> Path:
    venv.create(path, with_pip=False)
    return path / "bin" / "python"


def installed(python: Path) -> set[str]:
    code = "import json, importlib.metadata as m; print(json.dumps([d.metadata['Name'] for d in m.distributions()]))"  # noqa: E501
    out = subprocess.run(
        [str(python), "-c", code], capture_output=True, text=True, check=True, cwd="/"
    )
    return {canonicalize_name(n) for n in json.loads(out.stdout)}


def run_in(python: Path, code: str) -> Any:
    out = subprocess.run(
        [str(python), "-c", code], capture_output=True, text=True, timeout=120, cwd="/"
    )
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


# -- the code runs on Python 3.8 -------------------------------------------------------


def test_vermin_reports_python_3_8_for_the_whole_client_package() -> None:
    out = subprocess.run([*VERMIN, str(PACKAGE)], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stdout + out.stderr
    minimum = re.search(r"Minimum required versions: (\d+)\.(\d+)", out.stdout)
    assert minimum, out.stdout
    assert (int(minimum[1]), int(minimum[2])) <= (3, 8)
    files = re.search(r"Analyzing (\d+) files", out.stdout)
    assert files and int(files[1]) >= 15  # the generated stubs and convert.py included


def test_the_vermin_check_fails_on_code_newer_than_3_8(tmp_path: Path) -> None:
    (tmp_path / "new.py").write_text(
        "from __future__ import annotations\n"
        "def f(x: int | None) -> dict[str, int]:\n    return {}\n"
        "print(isinstance(1, int | float))\n"
    )
    out = subprocess.run([*VERMIN, str(tmp_path)], capture_output=True, text=True, timeout=60)
    assert out.returncode != 0
    assert "union types" in out.stdout and "3.10" in out.stdout


def test_the_client_imports_nothing_of_the_server() -> None:
    for path in PACKAGE.rglob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                names = [node.module]
            for name in names:
                assert name.split(".")[0] != "cobra_ppm", f"{path.name} imports {name}"


# -- the wheel -------------------------------------------------------------------------


def test_the_wheel_declares_python_3_8_httpx_and_a_grpc_extra(client_wheel: Path) -> None:
    meta = wheel_metadata(client_wheel)
    assert meta["Name"] == "cobra-ppm-client"
    assert meta["Requires-Python"] == ">=3.8"
    requires = meta.get_all("Requires-Dist")
    plain = [r for r in requires if "extra ==" not in r]
    assert [re.split(r"[<>=!~ ;]", r)[0] for r in plain] == ["httpx"]
    grpc_extra = {re.split(r"[<>=!~ ;]", r)[0] for r in requires if 'extra == "grpc"' in r}
    assert grpc_extra == {"grpcio", "protobuf"}
    assert "grpc" in meta.get_all("Provides-Extra")


def test_the_grpc_floors_are_the_stubs_stamps_and_install_on_3_8(client_wheel: Path) -> None:
    spec = __import__("importlib.util").util.spec_from_file_location(
        "gen_proto", ROOT / "scripts" / "gen_proto.py"
    )
    gen = __import__("importlib.util").util.module_from_spec(spec)
    spec.loader.exec_module(gen)
    requires = wheel_metadata(client_wheel).get_all("Requires-Dist")
    assert any(r.startswith(f"grpcio>={gen.GRPC_FLOOR.rsplit('.', 1)[0]}") for r in requires)
    protobuf = ".".join(str(v) for v in gen.PROTOBUF_FLOOR[:2])
    assert any(r.startswith(f"protobuf>={protobuf}") for r in requires)
    # the last releases for Python 3.8 (grpcio 1.70, protobuf 5.29)
    assert gen.GRPC_FLOOR.startswith("1.70.") and gen.PROTOBUF_FLOOR[:2] == (5, 29)


def test_the_wheel_ships_the_stubs_and_the_conversion_and_no_server(client_wheel: Path) -> None:
    with zipfile.ZipFile(client_wheel) as archive:
        names = set(archive.namelist())
    for module in ("cobra_ppm_pb2.py", "cobra_ppm_pb2.pyi", "cobra_ppm_pb2_grpc.py", "convert.py"):
        assert f"cobra_ppm_client/v1/{module}" in names
    assert "cobra_ppm_client/py.typed" in names
    assert not [n for n in names if n.startswith("cobra_ppm/")]


# -- fresh venvs -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def offline_index(wheel_dir: Path) -> Path:
    """The client's wheel and its dependencies (with the [grpc] extra's) as wheels."""
    wheelhouse.wheelhouse(wheel_dir, ["httpx", "grpcio", "protobuf"])
    return wheel_dir


STABILITY_CODE = """
import json, sys
from cobra_ppm_client import {cls}
with {cls}({address!r}) as client:
    result = client.stability({tower!r}, samples=8, seed=21)
    print(json.dumps(result.to_dict()))
"""


def test_a_fresh_venv_gets_httpx_only_and_answers_a_live_server(
    tmp_path: Path, offline_index: Path, server: Any
) -> None:
    python = fresh_venv(tmp_path / "venv")
    pip("--python", str(python), "install", "-q", "--no-index", "--find-links",
        str(offline_index), "cobra-ppm-client")  # fmt: skip
    assert installed(python) == {"cobra-ppm-client"} | wheelhouse.closure(["httpx"])
    assert "grpcio" not in installed(python) and "protobuf" not in installed(python)

    code = STABILITY_CODE.format(cls="HttpClient", address=server.http_url, tower=TOWER)
    answer = run_in(python, code)
    from cobra_ppm_client import HttpClient

    with HttpClient(server.http_url) as client:
        here = client.stability(TOWER, samples=8, seed=21).to_dict()
    assert {k: v for k, v in answer.items() if k != "elapsed_ms"} == {
        k: v for k, v in here.items() if k != "elapsed_ms"
    }
    location = run_in(python, "import json, cobra_ppm_client as c; print(json.dumps(c.__file__))")
    assert location.startswith(str(tmp_path))  # the wheel's copy, not the checkout

    missing = run_in(
        python,
        "import json, cobra_ppm_client\n"
        "try:\n    cobra_ppm_client.GrpcClient\nexcept ImportError as e:\n"
        "    print(json.dumps(str(e)))\n",
    )
    assert "cobra-ppm-client[grpc]" in missing


def test_the_grpc_extra_answers_over_grpc(tmp_path: Path, offline_index: Path, server: Any) -> None:
    python = fresh_venv(tmp_path / "venv")
    pip("--python", str(python), "install", "-q", "--no-index", "--find-links",
        str(offline_index), "cobra-ppm-client[grpc]")  # fmt: skip
    assert {"grpcio", "protobuf", "httpx"} <= installed(python)
    over_grpc = run_in(
        python, STABILITY_CODE.format(cls="GrpcClient", address=server.grpc_target, tower=TOWER)
    )
    over_rest = run_in(
        python, STABILITY_CODE.format(cls="HttpClient", address=server.http_url, tower=TOWER)
    )
    assert over_grpc.pop("elapsed_ms") >= 0 and over_rest.pop("elapsed_ms") >= 0
    assert over_grpc == over_rest

"""The image built and run for real with podman: one build per test run, started in the
background as soon as the container tests are collected (they run last, so the build
overlaps the rest of the suite), and containers that publish their ports on 127.0.0.1
only, at ports the engine picks.

podman reads docker/podman/containers.conf (runc, ulimits the host allows) unless
CONTAINERS_CONF is set already, as scripts/build_image.sh does.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import threading
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from tests.deploy.harness import DOCKER, ROOT

BUILD_SCRIPT = ROOT / "scripts" / "build_image.sh"
TAG = "localhost/cobra-ppm:test"
LOG = ROOT / ".pytest_cache" / "cobra-ppm-image.log"
BUILD_TIMEOUT_S = 1500.0  # a cold build (base image included) took 4.5 min here under load
START_TIMEOUT_S = 120.0
HTTP, GRPC = "8000/tcp", "50051/tcp"


def podman() -> str | None:
    return shutil.which("podman")


def engine_env() -> dict[str, str]:
    env = dict(os.environ)
    if "CONTAINERS_CONF" not in env and shutil.which("runc"):
        env["CONTAINERS_CONF"] = str(DOCKER / "podman" / "containers.conf")
    return env


def engine(
    *args: str, timeout: float = 120.0, check: bool = True
) -> subprocess.CompletedProcess[str]:
    assert podman(), "podman not installed"
    out = subprocess.run(
        [str(podman()), *args], capture_output=True, text=True, timeout=timeout, env=engine_env()
    )
    if check and out.returncode != 0:
        raise AssertionError(
            f"podman {' '.join(args)}: exit {out.returncode}\n{out.stderr[-3000:]}"
        )
    return out


# ---------------------------------------------------------------------------
# the build, once per run


@dataclass
class ImageBuild:
    """``scripts/build_image.sh`` running niced in the background; ``image()`` waits."""

    log: Path
    process: subprocess.Popen[bytes]
    started: float = field(default_factory=time.monotonic)

    @classmethod
    def start(cls, log: Path) -> ImageBuild:
        with log.open("wb") as sink:
            process = subprocess.Popen(
                ["nice", "-n", "10", str(BUILD_SCRIPT), TAG],
                cwd=ROOT, stdout=sink, stderr=subprocess.STDOUT, env=engine_env(),
                start_new_session=True,  # its own process group, so stop() ends podman too
            )  # fmt: skip
        return cls(log, process)

    def image(self) -> str:
        """The built image (its tag), or an error with the build log's tail."""
        left = BUILD_TIMEOUT_S - (time.monotonic() - self.started)
        try:
            code = self.process.wait(timeout=max(left, 1.0))
        except subprocess.TimeoutExpired:
            self.process.kill()
            raise AssertionError(
                f"image build over {BUILD_TIMEOUT_S:.0f} s: {self.tail()}"
            ) from None
        assert code == 0, f"scripts/build_image.sh failed ({code}): {self.tail()}"
        return TAG

    def stop(self) -> None:
        if self.process.poll() is None:
            os.killpg(self.process.pid, signal.SIGTERM)
            try:
                self.process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(self.process.pid, signal.SIGKILL)
                self.process.wait()

    def tail(self) -> str:
        return "\n".join(self.log.read_text(errors="replace").splitlines()[-40:])


_build: ImageBuild | None = None
_lock = threading.Lock()


def start_build() -> ImageBuild:
    """The run's build, started once; its log is .pytest_cache/cobra-ppm-image.log."""
    global _build
    with _lock:
        if _build is None:
            LOG.parent.mkdir(parents=True, exist_ok=True)
            _build = ImageBuild.start(LOG)
        return _build


def stop_build() -> None:
    with _lock:
        if _build is not None:
            _build.stop()


# ---------------------------------------------------------------------------
# containers


@dataclass
class Container:
    id: str
    http_port: int
    grpc_port: int
    host: str = "127.0.0.1"  # a published port's; a pod's own address for play kube

    @property
    def address(self) -> str:
        return f"{self.host}:{self.http_port}"

    @property
    def grpc_target(self) -> str:
        return f"{self.host}:{self.grpc_port}"

    def inspect(self) -> dict[str, object]:
        return dict(json.loads(engine("container", "inspect", self.id).stdout)[0])

    def logs(self) -> str:
        out = engine("logs", self.id, check=False)
        return out.stdout + out.stderr

    def exec(self, *command: str) -> subprocess.CompletedProcess[str]:
        return engine("exec", self.id, *command, check=False, timeout=60)

    def healthcheck(self) -> subprocess.CompletedProcess[str]:
        """The image's HEALTHCHECK, run by the engine now (no systemd timer here)."""
        return engine("healthcheck", "run", self.id, check=False, timeout=60)

    def stop(self, timeout_s: int = 45) -> float:
        """``podman stop``: SIGTERM, SIGKILL after ``timeout_s``; returns the seconds taken."""
        began = time.monotonic()
        engine("stop", "-t", str(timeout_s), self.id, timeout=timeout_s + 30)
        return time.monotonic() - began

    def remove(self) -> None:
        engine("rm", "-f", "-t", "0", self.id, check=False)


def run_container(
    image: str, *options: str, env: dict[str, str] | None = None, args: tuple[str, ...] = ()
) -> Container:
    """``podman run -d`` the image the way the deployments do (read-only root with a tmpfs
    on /tmp, no capabilities, no privilege escalation, 1 CPU), ports on 127.0.0.1 only,
    then wait for /readyz (a 200 from the server, not just an open port)."""
    command = [
        "run", "-d", "--name", f"cobra-ppm-test-{uuid.uuid4().hex[:8]}",
        "--read-only", "--read-only-tmpfs=false", "--tmpfs", "/tmp:rw,size=64m",
        "--cap-drop", "ALL", "--security-opt", "no-new-privileges",
        "--cpus", "1", "--memory", "1536m",
        "-p", f"127.0.0.1::{HTTP.split('/')[0]}", "-p", f"127.0.0.1::{GRPC.split('/')[0]}",
    ]  # fmt: skip
    for key, value in (env or {}).items():
        command += ["-e", f"{key}={value}"]
    container_id = engine(*command, *options, image, *args).stdout.strip().splitlines()[-1]
    ports = json.loads(engine("container", "inspect", container_id).stdout)[0]["NetworkSettings"][
        "Ports"
    ]
    bound = {name: ports[name][0] for name in (HTTP, GRPC)}
    assert {b["HostIp"] for b in bound.values()} == {"127.0.0.1"}, bound
    container = Container(container_id, int(bound[HTTP]["HostPort"]), int(bound[GRPC]["HostPort"]))
    scheme = "https" if (env or {}).get("COBRA_TLS_CERT") else "http"
    try:
        wait_ready(f"{scheme}://{container.address}/readyz", container)
    except BaseException:
        container.remove()
        raise
    return container


def wait_ready(url: str, container: Container) -> None:
    """Until ``url`` (a /readyz) answers 200; fails at once if the container exits."""
    import httpx

    deadline = time.monotonic() + START_TIMEOUT_S
    while time.monotonic() < deadline:
        state = container.inspect()["State"]
        assert isinstance(state, dict) and state["Running"], container.logs()[-3000:]
        try:
            if httpx.get(url, timeout=2, verify=False).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.5)
    raise AssertionError(f"not ready in {START_TIMEOUT_S:.0f} s:\n{container.logs()[-3000:]}")


# ---------------------------------------------------------------------------
# Kubernetes manifests, with `podman play kube`


@contextmanager
def play_kube(docs: list[dict[str, Any]], folder: Path) -> Iterator[Container]:
    """``podman play kube`` rendered manifests (podman takes the Deployment and the
    ConfigMap, and skips the Namespace, Service, HPA and PDB); yields the server's
    container, reached at its pod's address on podman's bridge (nothing is published),
    once /readyz answers. ``podman play kube --down`` afterwards."""
    manifest = folder / "manifest.yaml"
    manifest.write_text(yaml.safe_dump_all(docs))
    try:
        out = engine("play", "kube", str(manifest), timeout=180)
        ids = re.findall(r"^[0-9a-f]{64}$", out.stdout, flags=re.MULTILINE)
        pod_id, container_id = ids[0], ids[-1]  # "Pod:\n<id>\nContainer:\n<id>"
        pod = json.loads(engine("pod", "inspect", pod_id).stdout)
        pod = pod[0] if isinstance(pod, list) else pod  # a list from podman 4.4 on
        (infra,) = json.loads(engine("container", "inspect", pod["InfraContainerID"]).stdout)
        networks = infra["NetworkSettings"]["Networks"]
        address = next(iter(networks.values()))["IPAddress"]
        container = Container(container_id, 8000, 50051, host=address)
        wait_ready(f"http://{container.address}/readyz", container)
        yield container
    finally:
        engine("play", "kube", "--down", str(manifest), check=False, timeout=120)

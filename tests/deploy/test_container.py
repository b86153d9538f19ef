"""The image, built by scripts/build_image.sh and run with podman the way the deployments
run it: read-only root filesystem with a tmpfs on /tmp, all capabilities dropped, one CPU,
ports published on 127.0.0.1 only.

It answers REST and gRPC queries with the Python API's numbers for the same seed, passes
its HEALTHCHECK, runs as uid 10001, starts one worker per CPU of its limit, drains
in-flight queries on ``podman stop``, and works with API keys (compose's environment)
and with TLS and keys (the production overlay's ConfigMap and Secrets). The build's
inputs (CA bundle, wheels folder, torch index) leave nothing in the image.

These tests run last (tests/deploy/conftest.py): the build starts when they are
collected, so a cold one overlaps the rest of the suite.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import ssl
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import grpc
import httpx
import pytest

from cobra_ppm_client import GrpcClient, HttpClient, Unauthenticated
from tests.client.test_live import GRID, OFFSET, OVERHANG, SAMPLES, without_elapsed
from tests.deploy.conftest import ROBOT_KEY, SCRAPE_KEY, SERVICE_DNS
from tests.deploy.container import Container, engine, play_kube, run_container
from tests.deploy.harness import (
    ROOT,
    Certificates,
    compose_service_env,
    make_certificates,
    render,
)

UID = "10001"
# what the build mounted (and the recipe this replaced baked in as empty files and folders)
BUILD_INPUTS = ["/etc/pip.conf", "/opt/wheels", "/torch-index", "/run/wheels", "/run/secrets"]
# what the build leaves out of the venv (docker/Dockerfile, step 1 and 2)
PRUNED = [
    "torch/include", "torch/share", "torch/bin/test_api", "torch/test",
    "torch/lib/libtorchbind_test.so",
    "pybullet_data", "pybullet_envs", "sympy", "networkx", "mpmath", "numpy/_core/tests",
    "pip", "setuptools", "wheel", "distutils-precedence.pth", "isympy.py",
]  # fmt: skip


def metric(container: Container, name: str, **kwargs: Any) -> float:
    text = httpx.get(f"http://{container.address}/metrics", timeout=10, **kwargs).text
    (value,) = re.findall(rf"^{name} (\S+)$", text, flags=re.MULTILINE)
    return float(value)


@pytest.fixture(scope="module")
def python_answers() -> tuple[dict[str, Any], dict[str, Any]]:
    """The Python API's answers, in this process."""
    from cobra_ppm.core.reasoner import Reasoner

    with Reasoner() as reasoner:
        stability = reasoner.stability(OVERHANG, samples=SAMPLES, seed=11, return_samples=True)
        action = reasoner.next_best_action(OFFSET, grid=GRID, samples=SAMPLES, seed=5)
        return without_elapsed(stability.to_dict()), without_elapsed(action.to_dict())


@pytest.fixture(scope="module")
def served(image: str) -> Iterator[Container]:
    """The image as it ships: its own environment, no COBRA_WORKERS given."""
    container = run_container(image)
    try:
        yield container
    finally:
        container.remove()


# ---------------------------------------------------------------------------
# the image itself


def test_image_keeps_no_build_input_and_no_unused_file(image: str) -> None:
    probe = (
        "import json, os, sysconfig; site = sysconfig.get_path('purelib'); "
        f"print(json.dumps({{p: os.path.lexists(p) for p in {BUILD_INPUTS!r}}})); "
        f"print(json.dumps({{p: os.path.lexists(os.path.join(site, p)) for p in {PRUNED!r}}}))"
    )
    out = engine("run", "--rm", "--entrypoint", "python", image, "-c", probe).stdout.splitlines()
    assert [path for path, found in json.loads(out[-2]).items() if found] == []
    assert [path for path, found in json.loads(out[-1]).items() if found] == []
    history = engine("history", "--no-trunc", "--format", "{{.CreatedBy}}", image).stdout
    assert "pip-ca" not in history and "/run/wheels" not in history  # the build stage's only
    (config,) = json.loads(engine("image", "inspect", image).stdout)
    # podman keeps HEALTHCHECK only in the docker format (scripts/build_image.sh asks for it)
    assert config["Healthcheck"]["Test"] == ["CMD", "python", "/opt/cobra-ppm/healthcheck.py"]
    assert config["User"] == f"{UID}:{UID}"
    assert not [e for e in config["Config"]["Env"] if e.startswith("COBRA_WORKERS=")]


# ---------------------------------------------------------------------------
# the image as it ships


def test_rest_and_grpc_answer_with_the_python_apis_numbers(
    served: Container, python_answers: tuple[dict[str, Any], dict[str, Any]]
) -> None:
    stability, action = python_answers
    with HttpClient(f"http://{served.address}") as client:
        rest = client.stability(OVERHANG, samples=SAMPLES, seed=11, return_samples=True)
        rest_action = client.next_best_action(OFFSET, grid=GRID, samples=SAMPLES, seed=5)
    with GrpcClient(served.grpc_target) as client:
        over_grpc = client.stability(OVERHANG, samples=SAMPLES, seed=11, return_samples=True)
    assert 0.0 < stability["p_stable"] < 1.0  # borderline: a disagreement would show
    assert without_elapsed(rest.to_dict()) == stability == without_elapsed(over_grpc.to_dict())
    assert without_elapsed(rest_action.to_dict()) == action


def test_grpc_health_says_serving(served: Container) -> None:
    from grpc_health.v1 import health_pb2, health_pb2_grpc

    with grpc.insecure_channel(served.grpc_target) as channel:
        stub = health_pb2_grpc.HealthStub(channel)
        answer = stub.Check(health_pb2.HealthCheckRequest(service=""), timeout=10)
    assert answer.status == health_pb2.HealthCheckResponse.SERVING


def test_healthcheck_passes(served: Container) -> None:
    probe = served.healthcheck()
    assert probe.returncode == 0, probe.stdout + probe.stderr
    state = served.inspect()["State"]
    assert isinstance(state, dict)
    health = state.get("Health") or state.get("Healthcheck")
    assert isinstance(health, dict) and health["Status"] == "healthy", health


def test_one_worker_per_cpu_of_the_limit(served: Container) -> None:
    """``--cpus 1``: the server reads the CFS quota from its cgroup (the image sets no
    COBRA_WORKERS), whatever the number of CPUs the container may run on."""
    assert served.inspect()["HostConfig"]["NanoCpus"] == 1_000_000_000  # type: ignore[index]
    assert metric(served, "cobra_workers") == 1.0
    assert metric(served, "cobra_workers_alive") == 1.0


def test_every_process_runs_as_uid_10001_on_a_read_only_root(served: Container) -> None:
    users = engine("top", served.id, "user").stdout.split()[1:]
    assert len(users) >= 3 and set(users) == {"cobra"}  # server, resource tracker, worker
    assert served.exec("id", "-u").stdout.strip() == UID
    denied = served.exec("touch", "/opt/venv/x")
    assert denied.returncode != 0 and "Read-only file system" in denied.stderr
    assert served.exec("touch", "/tmp/x").returncode == 0  # the tmpfs


# ---------------------------------------------------------------------------
# stopping


def test_podman_stop_drains_the_queries_in_flight(image: str) -> None:
    """SIGTERM: the server stops taking queries, finishes the ones it holds (queued behind
    the one worker, ~1.3 s each here) and exits 0, well before podman's SIGKILL."""
    container = run_container(image)
    try:
        answers: list[int | str] = []

        def query(seed: int) -> None:  # distinct seeds: the answer cache serves none
            body = {"tower": OVERHANG, "samples": 1000, "seed": seed}
            try:
                reply = httpx.post(
                    f"http://{container.address}/v1/stability", json=body, timeout=60
                )
                answers.append(reply.status_code)
            except httpx.HTTPError as exc:
                answers.append(repr(exc))

        threads = [threading.Thread(target=query, args=(seed,)) for seed in range(5)]
        for thread in threads:
            thread.start()
        in_flight = 0.0
        for _ in range(100):  # bounded: 10 s
            in_flight = metric(container, "cobra_inflight_requests")
            if in_flight >= 3:
                break
            threading.Event().wait(0.05)
        assert in_flight >= 3
        answered_before_stop = len(answers)
        took = container.stop(timeout_s=45)
        for thread in threads:
            thread.join(timeout=60)
        assert answers == [200] * len(threads)
        assert answered_before_stop < len(threads) - 1  # so at least two were drained
        state = container.inspect()["State"]
        assert isinstance(state, dict) and state["ExitCode"] == 0, container.logs()[-2000:]
        assert took < 40  # the drain, not the SIGKILL at 45 s
        assert "drain" in container.logs().lower()
    finally:
        container.remove()


# ---------------------------------------------------------------------------
# the variants: API keys (compose), TLS and keys (production overlay)


def test_api_keys_from_composes_environment(image: str) -> None:
    env = compose_service_env(
        "cobra-ppm", {"COBRA_API_KEYS": f"{ROBOT_KEY},{SCRAPE_KEY}", "COBRA_METRICS_KEY": ""}
    )
    env["COBRA_WORKERS"] = "1"  # the machine is shared
    container = run_container(image, env=env)
    try:
        url = f"http://{container.address}"
        assert httpx.get(f"{url}/v1/info", timeout=10).status_code == 401
        keyed = {"Authorization": f"Bearer {ROBOT_KEY}"}
        assert httpx.get(f"{url}/v1/info", headers=keyed, timeout=10).status_code == 200
        with GrpcClient(container.grpc_target) as client, pytest.raises(Unauthenticated):
            client.stability(OVERHANG, samples=SAMPLES, seed=11)
        with GrpcClient(container.grpc_target, api_key=ROBOT_KEY) as client:
            assert client.stability(OVERHANG, samples=SAMPLES, seed=11).samples == SAMPLES
        probe = container.healthcheck()  # /readyz needs no key
        assert probe.returncode == 0, probe.stdout + probe.stderr
    finally:
        container.remove()


def mounted_secret(certificates: Certificates, folder: Path) -> Path:
    """The TLS Secret's files as the pod sees them: group 10001 (fsGroup), mode 0440."""
    folder.mkdir()
    for source, name in ((certificates.cert, "tls.crt"), (certificates.key, "tls.key")):
        shutil.copy(source, folder / name)
        if os.geteuid() == 0:
            os.chown(folder / name, 0, int(UID))
            (folder / name).chmod(0o440)
        else:  # rootless podman: the files' owner is root inside
            (folder / name).chmod(0o444)
    return folder


def test_tls_and_api_keys_from_the_production_overlay(image: str, tmp_path: Path) -> None:
    certificates = make_certificates(tmp_path / "ca", SERVICE_DNS)
    docs = render(ROOT / "deploy" / "overlays" / "production")
    (config_map,) = [d for d in docs if d["kind"] == "ConfigMap"]
    env = {**config_map["data"], "COBRA_WORKERS": "1", "COBRA_API_KEYS": ROBOT_KEY}
    mount = str(Path(env["COBRA_TLS_CERT"]).parent)
    secret = mounted_secret(certificates, tmp_path / "secret")
    container = run_container(image, "-v", f"{secret}:{mount}:ro", env=env)
    try:
        trust = ssl.create_default_context(cafile=str(certificates.ca))
        url = f"https://{container.address}"
        sni = {"sni_hostname": SERVICE_DNS}  # the certificate names the Service only
        with httpx.Client(verify=trust, timeout=10) as client:
            assert client.get(f"{url}/v1/info", extensions=sni).status_code == 401
            keyed = {"Authorization": f"Bearer {ROBOT_KEY}"}
            assert client.get(f"{url}/v1/info", headers=keyed, extensions=sni).status_code == 200
        credentials = grpc.ssl_channel_credentials(root_certificates=certificates.ca.read_bytes())
        options = [("grpc.ssl_target_name_override", SERVICE_DNS)]
        with GrpcClient(
            container.grpc_target, api_key=ROBOT_KEY, credentials=credentials, options=options
        ) as grpc_client:
            assert grpc_client.stability(OVERHANG, samples=SAMPLES, seed=11).samples == SAMPLES
        probe = container.healthcheck()  # HTTPS to 127.0.0.1, trusting the mounted cert
        assert probe.returncode == 0, probe.stdout + probe.stderr
        with pytest.raises(httpx.HTTPError):  # plain HTTP on the TLS port
            httpx.get(f"http://{container.address}/readyz", timeout=5)
    finally:
        container.remove()


# ---------------------------------------------------------------------------
# the dev overlay's manifests, with `podman play kube`


def fs_group_folder(folder: Path) -> Path:
    folder.mkdir()
    if os.geteuid() == 0:
        os.chown(folder, 0, int(UID))
        folder.chmod(0o2770)
    else:  # rootless podman: the folder's owner is root inside
        folder.chmod(0o1777)
    return folder


def test_dev_overlay_runs_under_podman_play_kube(
    image: str, tmp_path: Path, python_answers: tuple[dict[str, Any], dict[str, Any]]
) -> None:
    """``kubectl kustomize deploy/overlays/dev`` as podman plays it: the pod's security
    context (uid 10001, read-only root, the /tmp emptyDir) and the ConfigMap's settings
    (COBRA_WORKERS=1) take effect, and the server answers as in process."""
    docs = render(ROOT / "deploy" / "overlays" / "dev")
    (deployment,) = [d for d in docs if d["kind"] == "Deployment"]
    (server,) = deployment["spec"]["template"]["spec"]["containers"]
    assert server["image"] == "cobra-ppm:dev"
    server["image"] = image  # `kustomize edit set image cobra-ppm=...`
    # podman (4.3) ignores fsGroup: it makes an emptyDir a root-owned volume that uid 10001
    # cannot write (the workers' /dev/shm then fails, PermissionError). What the kubelet
    # makes of an emptyDir with fsGroup 10001, a folder of group 10001, takes its place.
    pod = deployment["spec"]["template"]["spec"]
    assert pod["securityContext"]["fsGroup"] == int(UID)
    for volume in pod["volumes"]:
        if "emptyDir" in volume:
            volume.pop("emptyDir")
            volume["hostPath"] = {"path": str(fs_group_folder(tmp_path / volume["name"]))}
    with play_kube(docs, tmp_path) as container:
        with HttpClient(f"http://{container.address}") as client:
            answer = client.stability(OVERHANG, samples=SAMPLES, seed=11, return_samples=True)
        assert without_elapsed(answer.to_dict()) == python_answers[0]
        assert metric(container, "cobra_workers") == 1.0
        assert container.exec("id", "-u").stdout.strip() == UID
        denied = container.exec("touch", "/opt/venv/x")
        assert denied.returncode != 0 and "Read-only file system" in denied.stderr
        assert container.exec("touch", "/tmp/x").returncode == 0

"""The deploy tests share the client tests' ``server`` fixture (a real local server), and
start the image's entry command twice, once per way the image is configured:

- ``keyed_server``: compose.yaml's environment with API keys on (plain HTTP);
- ``tls_server``: the production overlay's pod settings, TLS from the mounted Secret
  (here a folder of certificates a test CA signed) and API keys from the other Secret.

Both from the venv the Dockerfile's last build step makes, one worker each, on loopback.
The image itself, built with podman and run, is ``image`` (tests/deploy/container.py).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from tests.client.conftest import _own_live_server, server, stop_server
from tests.deploy import container
from tests.deploy.harness import (
    ROOT,
    Certificates,
    ImageServer,
    build_image_venv,
    compose_service_env,
    make_certificates,
    render,
    start_image_server,
)

__all__ = ["_own_live_server", "server"]

ROBOT_KEY = "robot-key-0123456789"
SCRAPE_KEY = "scrape-key-9876543210"
SERVICE_DNS = "cobra-ppm.cobra-ppm.svc"  # the ServiceMonitor's tlsConfig.serverName


@pytest.fixture(scope="session")
def image_python(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return build_image_venv(tmp_path_factory.mktemp("image"))


@pytest.fixture(scope="session")
def certificates(tmp_path_factory: pytest.TempPathFactory) -> Certificates:
    return make_certificates(tmp_path_factory.mktemp("tls"), SERVICE_DNS)


@pytest.fixture(scope="session")
def keyed_server(
    tmp_path_factory: pytest.TempPathFactory, image_python: Path
) -> Iterator[ImageServer]:
    env = compose_service_env(
        "cobra-ppm", {"COBRA_API_KEYS": f"{ROBOT_KEY},{SCRAPE_KEY}", "COBRA_METRICS_KEY": ""}
    )
    running = start_image_server(tmp_path_factory.mktemp("keyed"), image_python, env)
    try:
        yield running
    finally:
        stop_server(running.server.process)


@pytest.fixture(scope="session")
def tls_server(
    tmp_path_factory: pytest.TempPathFactory, image_python: Path, certificates: Certificates
) -> Iterator[ImageServer]:
    docs = render(ROOT / "deploy" / "overlays" / "production")
    (config_map,) = [d for d in docs if d["kind"] == "ConfigMap"]
    env = dict(config_map["data"])
    # the Secret's files, mounted where the pod has them, are here in the test's folder
    mounted = {"tls.crt": certificates.cert, "tls.key": certificates.key}
    for key in ("COBRA_TLS_CERT", "COBRA_TLS_KEY"):
        env[key] = str(mounted[Path(env[key]).name])
    env["COBRA_API_KEYS"] = f"{ROBOT_KEY},{SCRAPE_KEY}"  # the Secret's api-keys
    running = start_image_server(tmp_path_factory.mktemp("tls-server"), image_python, env)
    try:
        yield running
    finally:
        stop_server(running.server.process)


# ---------------------------------------------------------------------------
# the image built and run with podman (tests/deploy/test_container.py)

CONTAINER_TESTS = Path(__file__).with_name("test_container.py")


def pytest_collection_modifyitems(
    session: pytest.Session, config: pytest.Config, items: list[pytest.Item]
) -> None:
    """The container tests go last, so that the image build, started when collection
    ends, has the rest of the suite's time: a cold build (base image, dependencies)
    takes minutes, a warm one (the layer cache) seconds."""
    ours = [item for item in items if item.path == CONTAINER_TESTS]
    items[:] = [item for item in items if item.path != CONTAINER_TESTS] + ours


def pytest_collection_finish(session: pytest.Session) -> None:
    selected = any(item.path == CONTAINER_TESTS for item in session.items)
    if selected and container.podman() and not session.config.option.collectonly:
        container.start_build()


def pytest_sessionfinish(session: pytest.Session) -> None:
    container.stop_build()  # a build no test waited for (the run stopped early)


@pytest.fixture(scope="session")
def image() -> str:
    """The image scripts/build_image.sh built in this run."""
    if not container.podman():
        pytest.skip("podman not installed (scripts/system_deps.sh installs it)")
    return container.start_build().image()

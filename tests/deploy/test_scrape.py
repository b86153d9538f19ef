"""A real Prometheus (Debian's, installed by scripts/system_deps.sh) scrapes the image's entry
command with API keys on, and over TLS, the way each deployment configures it:

- compose: docker/prometheus/prometheus.yml as it is, the target and key file moved here;
- Kubernetes: the scrape job the Prometheus Operator makes of the production overlay's
  ServiceMonitor (scheme, path, Bearer key from the Secret, CA and server name), with the
  labels the operator puts on the series (namespace, service), so that the query KEDA
  runs to scale on in-flight requests is run here too.

Two jobs that must fail show the scrapes depend on what they test: a wrong key (401) and
a server name the certificate does not carry.
"""

from __future__ import annotations

import copy
import shutil
import socket
import subprocess
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import httpx
import pytest
import yaml

from tests.deploy.conftest import SCRAPE_KEY
from tests.deploy.harness import (
    COMPOSE,
    DOCKER,
    ROOT,
    Certificates,
    ImageServer,
    interpolate,
    render,
)

SCRAPE_INTERVAL = "2s"  # the files say 5 s (compose) and 15 s (ServiceMonitor); tests wait less
WAIT_S = 90.0
# what each ServiceMonitor endpoint field becomes in the scrape job the operator writes
ENDPOINT_FIELDS = {"port", "path", "interval", "scrapeTimeout", "scheme", "tlsConfig",
                   "authorization"}  # fmt: skip


def prometheus_binary(name: str) -> str:
    found = shutil.which(name)
    assert found, f"{name} not found: scripts/system_deps.sh installs Debian's prometheus"
    return found


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def compose_job(target: str, key_file: Path) -> dict[str, Any]:
    """docker/prometheus/prometheus.yml's job, scraping ``target`` with ``key_file``."""
    (job,) = yaml.safe_load((DOCKER / "prometheus" / "prometheus.yml").read_text())[
        "scrape_configs"
    ]
    job = copy.deepcopy(job)
    job["static_configs"] = [{"targets": [target]}]
    job["authorization"]["credentials_file"] = str(key_file)
    return dict(job)


def service_monitor_job(
    endpoint: dict[str, Any],
    target: str,
    secret_files: dict[tuple[str, str], Path],
    labels: dict[str, str],
) -> dict[str, Any]:
    """The scrape job the Prometheus Operator makes of one ServiceMonitor endpoint, with
    the Secrets it references as files (the operator mounts or inlines them)."""
    assert set(endpoint) <= ENDPOINT_FIELDS, set(endpoint) - ENDPOINT_FIELDS
    job: dict[str, Any] = {
        "metrics_path": endpoint["path"],
        "scheme": endpoint.get("scheme", "http"),
        "static_configs": [{"targets": [target], "labels": labels}],
    }
    if "authorization" in endpoint:
        credentials = endpoint["authorization"]["credentials"]
        job["authorization"] = {
            "type": endpoint["authorization"].get("type", "Bearer"),
            "credentials_file": str(secret_files[(credentials["name"], credentials["key"])]),
        }
    if "tlsConfig" in endpoint:
        tls = endpoint["tlsConfig"]
        ca = tls["ca"]["secret"]
        job["tls_config"] = {
            "ca_file": str(secret_files[(ca["name"], ca["key"])]),
            "server_name": tls["serverName"],
        }
    return job


@dataclass
class Prometheus:
    url: str
    production: dict[str, list[dict[str, Any]]]

    def ready(self) -> bool:
        try:
            return httpx.get(f"{self.url}/-/ready", timeout=5).status_code == 200
        except httpx.HTTPError:
            return False

    def targets(self) -> dict[str, dict[str, Any]]:
        data = httpx.get(f"{self.url}/api/v1/targets", timeout=10).json()["data"]
        return {t["labels"]["job"]: t for t in data["activeTargets"]}

    def query(self, promql: str) -> list[dict[str, Any]]:
        body = httpx.get(f"{self.url}/api/v1/query", params={"query": promql}, timeout=10).json()
        assert body["status"] == "success", body
        assert body["data"]["resultType"] == "vector"
        return list(body["data"]["result"])


def by_kind(docs: list[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    kinds: dict[str, list[dict[str, Any]]] = {}
    for doc in docs:
        kinds.setdefault(doc["kind"], []).append(doc)
    return kinds


@pytest.fixture(scope="module")
def prometheus(
    tmp_path_factory: pytest.TempPathFactory,
    keyed_server: ImageServer,
    tls_server: ImageServer,
    certificates: Certificates,
) -> Iterator[Prometheus]:
    folder = tmp_path_factory.mktemp("prometheus")
    production = by_kind(render(ROOT / "deploy" / "overlays" / "production"))
    (monitor,) = production["ServiceMonitor"]
    (endpoint,) = monitor["spec"]["endpoints"]
    (service,) = [s for s in production["Service"] if s["metadata"]["name"] == "cobra-ppm"]
    labels = {"namespace": service["metadata"]["namespace"], "service": "cobra-ppm"}

    # compose writes the key into the file prometheus.yml names; the Secret holds it too
    compose = yaml.safe_load(COMPOSE.read_text())
    (mounted,) = compose["services"]["prometheus"]["configs"]
    compose_key = folder / "compose-metrics-key"
    content = compose["configs"][mounted["source"]]["content"]
    compose_key.write_text(interpolate(content, {"COBRA_METRICS_KEY": SCRAPE_KEY}))
    secret_key = folder / "metrics-key"
    secret_key.write_text(SCRAPE_KEY)
    wrong_key = folder / "wrong-key"
    wrong_key.write_text("not-a-key")
    secrets = {
        ("cobra-ppm-api-keys", "metrics-key"): secret_key,
        ("cobra-ppm-tls", "ca.crt"): certificates.ca,
    }
    misnamed = copy.deepcopy(endpoint)
    misnamed["tlsConfig"]["serverName"] = "elsewhere.cobra-ppm.svc"
    jobs = {
        "compose": compose_job(keyed_server.address, compose_key),
        "compose-wrong-key": compose_job(keyed_server.address, wrong_key),
        "servicemonitor": service_monitor_job(endpoint, tls_server.address, secrets, labels),
        "servicemonitor-wrong-name": service_monitor_job(
            misnamed, tls_server.address, secrets, {"service": "elsewhere"}
        ),
    }
    config = {
        "global": {"scrape_interval": SCRAPE_INTERVAL, "scrape_timeout": SCRAPE_INTERVAL},
        "scrape_configs": [{**job, "job_name": name} for name, job in jobs.items()],
    }
    config_file = folder / "prometheus.yml"
    config_file.write_text(yaml.safe_dump(config))
    check = subprocess.run(
        [prometheus_binary("promtool"), "check", "config", str(config_file)],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert check.returncode == 0, check.stdout + check.stderr

    port = free_port()
    log = (folder / "prometheus.log").open("wb")
    process = subprocess.Popen(
        [prometheus_binary("prometheus"), f"--config.file={config_file}",
         f"--storage.tsdb.path={folder / 'data'}", f"--web.listen-address=127.0.0.1:{port}"],
        stdout=log, stderr=subprocess.STDOUT,
    )  # fmt: skip
    running = Prometheus(f"http://127.0.0.1:{port}", production)
    try:
        deadline = time.monotonic() + WAIT_S
        while time.monotonic() < deadline:
            assert process.poll() is None, (folder / "prometheus.log").read_text()[-3000:]
            if running.ready():
                scraped = [t for t in running.targets().values() if t["health"] != "unknown"]
                if len(scraped) == len(jobs) and running.query("up{job='servicemonitor'}"):
                    break
            time.sleep(0.5)
        else:
            raise AssertionError(f"Prometheus did not scrape every job in {WAIT_S} s")
        yield running
    finally:
        process.terminate()
        try:
            process.wait(timeout=30)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()
        log.close()


def test_compose_prometheus_scrapes_a_keyed_server_with_its_key(prometheus: Prometheus) -> None:
    target = prometheus.targets()["compose"]
    assert target["health"] == "up", target["lastError"]


def test_prometheus_scrapes_a_tls_keyed_pod_as_the_service_monitor_says(
    prometheus: Prometheus,
) -> None:
    target = prometheus.targets()["servicemonitor"]
    assert target["health"] == "up", target["lastError"]
    assert target["scrapeUrl"].startswith("https://")


def test_a_wrong_key_or_server_name_fails_the_scrape(prometheus: Prometheus) -> None:
    targets = prometheus.targets()
    assert targets["compose-wrong-key"]["health"] == "down"
    assert "401" in targets["compose-wrong-key"]["lastError"]
    assert targets["servicemonitor-wrong-name"]["health"] == "down"
    assert "certificate" in targets["servicemonitor-wrong-name"]["lastError"]


def test_the_keda_query_reads_one_in_flight_figure_for_the_service(
    prometheus: Prometheus,
) -> None:
    """KEDA's Prometheus scaler needs a query answering one sample; the one in the
    ScaledObject picks this service's series (not those of the compose jobs, which lack the
    operator's labels) and sums them."""
    (scaled,) = prometheus.production["ScaledObject"]
    (trigger,) = [t for t in scaled["spec"]["triggers"] if t["type"] == "prometheus"]
    (sample,) = prometheus.query(trigger["metadata"]["query"])
    assert float(sample["value"][1]) >= 0
    series = prometheus.query("cobra_inflight_requests")
    assert len(series) >= 2  # the other jobs' series exist; the query left them out

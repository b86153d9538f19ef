"""Checks of deploy/: the kustomize base, components and overlays render, validate offline
(Kubernetes objects against the Kubernetes schemas with kubernetes-validate; the two CRDs,
the Prometheus Operator's ServiceMonitor and KEDA's ScaledObject, against the pydantic
models cloudcoil generates from those projects' CRD schemas), and agree with the server
(ports, probe paths, TLS files, the key header, the scaling metric, drain time, settings).
"""

from __future__ import annotations

import copy
import functools
import os
import re
from pathlib import Path
from typing import Any

import httpx
import kubernetes_validate
import pytest
import yaml
from cloudcoil.models.keda.v1alpha1 import ScaledObject
from cloudcoil.models.prometheus_operator.v1 import ServiceMonitor
from pydantic import BaseModel

from cobra_ppm.server.settings import Settings
from tests.deploy.harness import render

ROOT = Path(__file__).resolve().parents[2]
BASE = ROOT / "deploy" / "base"
COMPONENTS = ROOT / "deploy" / "components"
OVERLAYS = sorted(p.parent for p in (ROOT / "deploy" / "overlays").glob("*/kustomization.yaml"))
PRODUCTION = ROOT / "deploy" / "overlays" / "production"
DEV = ROOT / "deploy" / "overlays" / "dev"
K8S_VERSIONS = ("1.29.0", kubernetes_validate.latest_version())
PRESTOP_SLACK_SECONDS = 5
CUSTOM_RESOURCES: dict[tuple[str, str], type[BaseModel]] = {
    ("monitoring.coreos.com/v1", "ServiceMonitor"): ServiceMonitor,
    ("keda.sh/v1alpha1", "ScaledObject"): ScaledObject,
}
INFLIGHT_METRIC = "cobra_inflight_requests"


@functools.cache
def _rendered(path: Path) -> list[dict[str, Any]]:
    return render(path)


def rendered(path: Path) -> list[dict[str, Any]]:
    """``render(path)``, once per path for the module; a copy the test may change."""
    return copy.deepcopy(_rendered(path))


def unknown_fields(given: Any, kept: Any, path: str = "") -> list[str]:
    """Paths in ``given`` that did not survive the model (fields the CRD does not have)."""
    if isinstance(given, dict):
        if not isinstance(kept, dict):
            return [path or "/"]
        out = []
        for key, value in given.items():
            if key not in kept:
                out.append(f"{path}/{key}")
            else:
                out += unknown_fields(value, kept[key], f"{path}/{key}")
        return out
    if isinstance(given, list):
        if not isinstance(kept, list) or len(kept) != len(given):
            return [path]
        return [p for i, (a, b) in enumerate(zip(given, kept, strict=True))
                for p in unknown_fields(a, b, f"{path}/{i}")]  # fmt: skip
    return [] if given == kept else [f"{path} ({given!r} read as {kept!r})"]


def validate_custom_resource(doc: dict[str, Any]) -> None:
    """Strict, like ``kubectl apply --validate=strict``: every field known to the CRD's
    schema, every value of its type, the required fields there."""
    model = CUSTOM_RESOURCES[(doc["apiVersion"], doc["kind"])]
    kept = model.model_validate(doc).model_dump(by_alias=True, exclude_unset=True, mode="json")
    assert unknown_fields(doc, kept) == [], doc["kind"]


def render_with(tmp_path: Path, components: list[str]) -> list[dict[str, Any]]:
    """The base with some components, as an overlay of one's own would have them."""
    (tmp_path / "kustomization.yaml").write_text(
        yaml.safe_dump(
            {
                "apiVersion": "kustomize.config.k8s.io/v1beta1",
                "kind": "Kustomization",
                # kustomize takes relative paths only
                "resources": [os.path.relpath(BASE, tmp_path)],
                "components": [os.path.relpath(COMPONENTS / c, tmp_path) for c in components],
            }
        )
    )
    return render(tmp_path)


def by_kind(docs: list[dict[str, Any]]) -> dict[str, list[dict[str, Any]]]:
    kinds: dict[str, list[dict[str, Any]]] = {}
    for doc in docs:
        kinds.setdefault(doc["kind"], []).append(doc)
    return kinds


@pytest.fixture(scope="module")
def base() -> dict[str, list[dict[str, Any]]]:
    return by_kind(rendered(BASE))


def container(base: dict[str, list[dict[str, Any]]]) -> dict[str, Any]:
    (deployment,) = base["Deployment"]
    (first,) = deployment["spec"]["template"]["spec"]["containers"]
    return dict(first)


def config(base: dict[str, list[dict[str, Any]]]) -> dict[str, str]:
    (config_map,) = base["ConfigMap"]
    return dict(config_map["data"])


def test_base_renders_every_expected_object(base: dict[str, list[dict[str, Any]]]) -> None:
    counts = {kind: len(docs) for kind, docs in base.items()}
    assert counts == {
        "Namespace": 1,
        "ConfigMap": 1,
        "Deployment": 1,
        "Service": 2,
        "HorizontalPodAutoscaler": 1,
        "PodDisruptionBudget": 1,
    }


@pytest.mark.parametrize("path", [BASE, *OVERLAYS], ids=lambda p: p.name)
@pytest.mark.parametrize("version", K8S_VERSIONS)
def test_manifests_validate_against_the_kubernetes_schemas(path: Path, version: str) -> None:
    custom = 0
    docs = rendered(path)
    for doc in docs:
        if (doc["apiVersion"], doc["kind"]) in CUSTOM_RESOURCES:
            validate_custom_resource(doc)
            custom += 1
        else:
            kubernetes_validate.validate(doc, version, strict=True)
    expected = {"base": 0, "dev": 0, "production": 2}[path.name]
    assert custom == expected  # ServiceMonitor and ScaledObject where the operators are
    assert len(docs) >= 7


def test_the_validator_rejects_a_broken_deployment() -> None:
    (deployment,) = [d for d in rendered(BASE) if d["kind"] == "Deployment"]
    deployment["spec"]["template"]["spec"]["containers"][0]["livenessProbe"]["httpGet"]["pathh"] = (
        "/healthz"
    )
    with pytest.raises(kubernetes_validate.ValidationError):
        kubernetes_validate.validate(deployment, K8S_VERSIONS[-1], strict=True)


def test_the_crd_check_rejects_broken_custom_resources() -> None:
    docs = by_kind(rendered(PRODUCTION))
    (scaled,) = docs["ScaledObject"]
    (monitor,) = docs["ServiceMonitor"]
    typo = copy.deepcopy(scaled)
    typo["spec"]["triggers"][0]["metricTyp"] = "Value"
    with pytest.raises(AssertionError):
        validate_custom_resource(typo)
    missing = copy.deepcopy(scaled)
    del missing["spec"]["scaleTargetRef"]
    with pytest.raises(ValueError, match="scaleTargetRef"):
        validate_custom_resource(missing)
    wrong_type = copy.deepcopy(monitor)
    wrong_type["spec"]["endpoints"][0]["tlsConfig"]["serverName"] = ["a", "b"]
    with pytest.raises(ValueError, match="serverName"):
        validate_custom_resource(wrong_type)
    nested = copy.deepcopy(monitor)
    nested["spec"]["endpoints"][0]["authorization"]["credential"] = {"name": "x"}
    with pytest.raises(AssertionError):
        validate_custom_resource(nested)


def production() -> dict[str, list[dict[str, Any]]]:
    return by_kind(rendered(PRODUCTION))


def test_service_monitor_scrapes_the_service_metrics_port() -> None:
    docs = production()
    (monitor,) = docs["ServiceMonitor"]
    assert monitor["metadata"]["namespace"] == "cobra-ppm"
    selector = monitor["spec"]["selector"]["matchLabels"]
    (service,) = [s for s in docs["Service"] if s["metadata"]["name"] == "cobra-ppm"]
    assert selector.items() <= service["metadata"]["labels"].items()
    (endpoint,) = monitor["spec"]["endpoints"]
    assert endpoint["path"] == "/metrics"
    assert endpoint["port"] in {p["name"] for p in service["spec"]["ports"]}
    assert set(monitor["spec"]) == {"selector", "endpoints"}
    assert set(endpoint) == {
        "port", "path", "interval", "scrapeTimeout", "scheme", "tlsConfig", "authorization"
    }  # fmt: skip


def test_dev_overlay_needs_no_operator() -> None:
    """Plain Kubernetes: no ServiceMonitor (Prometheus Operator), no ScaledObject (KEDA)."""
    kinds = by_kind(rendered(DEV))
    assert not [k for k in kinds if k in {kind for _, kind in CUSTOM_RESOURCES}]
    assert all("." not in d["apiVersion"].split("/")[0] or d["apiVersion"].split("/")[0]
               .endswith(".k8s.io") for docs in kinds.values() for d in docs)  # fmt: skip
    assert "HorizontalPodAutoscaler" in kinds


@pytest.mark.parametrize("path", [BASE, *OVERLAYS], ids=lambda p: p.name)
def test_the_deployment_leaves_replicas_to_the_autoscaler(path: Path) -> None:
    kinds = by_kind(rendered(path))
    (deployment,) = kinds["Deployment"]
    assert "replicas" not in deployment["spec"]
    scalers = kinds.get("HorizontalPodAutoscaler", []) + kinds.get("ScaledObject", [])
    (scaler,) = scalers  # exactly one owner of the count (KEDA refuses a second HPA)
    target = scaler["spec"]["scaleTargetRef"]
    assert (target.get("kind"), target["name"]) == ("Deployment", deployment["metadata"]["name"])


def test_ports_match_the_server_defaults_and_the_config(
    base: dict[str, list[dict[str, Any]]],
) -> None:
    ports = {p["name"]: p["containerPort"] for p in container(base)["ports"]}
    fields = Settings.model_fields
    assert ports == {"http": fields["http_port"].default, "grpc": fields["grpc_port"].default}
    data = config(base)
    assert int(data["COBRA_HTTP_PORT"]) == ports["http"]
    assert int(data["COBRA_GRPC_PORT"]) == ports["grpc"]
    assert data["COBRA_HOST"] == "0.0.0.0"
    for service in base["Service"]:
        for port in service["spec"]["ports"]:
            assert port["targetPort"] in ports
            assert port["port"] == ports[port["targetPort"]]


def test_probes_use_the_server_health_paths(base: dict[str, list[dict[str, Any]]]) -> None:
    spec = container(base)
    assert spec["livenessProbe"]["httpGet"] == {"path": "/healthz", "port": "http"}
    assert spec["readinessProbe"]["httpGet"] == {"path": "/readyz", "port": "http"}
    assert spec["startupProbe"]["httpGet"]["path"] == "/readyz"


def test_probe_paths_answer_on_a_real_server(server: Any) -> None:
    for path in ("/healthz", "/readyz", "/metrics"):
        response = httpx.get(f"{server.http_url}{path}", timeout=10)
        assert response.status_code == 200, (path, response.text)


def test_grace_period_covers_the_drain(base: dict[str, list[dict[str, Any]]]) -> None:
    (deployment,) = base["Deployment"]
    pod = deployment["spec"]["template"]["spec"]
    drain = float(config(base)["COBRA_DRAIN_TIMEOUT_S"])
    assert drain == Settings.model_fields["drain_timeout_s"].default == 30
    pre_stop = container(base)["lifecycle"]["preStop"]["exec"]["command"]
    assert pre_stop[0] == "sleep"
    assert pod["terminationGracePeriodSeconds"] == 45
    assert pod["terminationGracePeriodSeconds"] >= int(pre_stop[1]) + drain + PRESTOP_SLACK_SECONDS


def test_resources_match_the_worker_count(base: dict[str, list[dict[str, Any]]]) -> None:
    resources = container(base)["resources"]
    assert resources["limits"] == {"cpu": "2", "memory": "1536Mi"}
    assert resources["requests"]["cpu"] == resources["limits"]["cpu"]
    assert int(config(base)["COBRA_WORKERS"]) == int(resources["limits"]["cpu"])


def test_config_keys_are_real_settings(base: dict[str, list[dict[str, Any]]]) -> None:
    """Settings ignores unknown COBRA_ variables, so a typo here would silently do nothing."""
    data = config(base)
    for key in data:
        assert key.startswith("COBRA_")
        assert key.removeprefix("COBRA_").lower() in Settings.model_fields, key
    settings = Settings(**{k.removeprefix("COBRA_").lower(): v for k, v in data.items()})
    assert settings.workers == 2 and settings.drain_timeout_s == 30


def test_pods_run_hardened_as_the_images_user(base: dict[str, list[dict[str, Any]]]) -> None:
    (deployment,) = base["Deployment"]
    pod = deployment["spec"]["template"]["spec"]
    assert pod["securityContext"]["runAsNonRoot"] is True
    assert pod["securityContext"]["runAsUser"] == 10001  # docker/Dockerfile's user
    context = container(base)["securityContext"]
    assert context["allowPrivilegeEscalation"] is False
    assert context["readOnlyRootFilesystem"] is True
    assert {m["mountPath"] for m in container(base)["volumeMounts"]} == {"/tmp", "/dev/shm"}


def test_autoscaling_and_disruption_budget_keep_a_replica(
    base: dict[str, list[dict[str, Any]]],
) -> None:
    (hpa,) = base["HorizontalPodAutoscaler"]
    assert hpa["spec"]["scaleTargetRef"] == {
        "apiVersion": "apps/v1",
        "kind": "Deployment",
        "name": "cobra-ppm",
    }
    (metric,) = hpa["spec"]["metrics"]
    assert metric["resource"]["name"] == "cpu"
    (pdb,) = base["PodDisruptionBudget"]
    assert pdb["spec"]["minAvailable"] < hpa["spec"]["minReplicas"]
    (deployment,) = base["Deployment"]
    pod_labels = deployment["spec"]["template"]["metadata"]["labels"]
    assert pdb["spec"]["selector"]["matchLabels"].items() <= pod_labels.items()
    for service in base["Service"]:
        assert service["spec"]["selector"].items() <= pod_labels.items()


def test_dev_overlay_is_one_small_replica() -> None:
    kinds = by_kind(rendered(DEV))
    (hpa,) = kinds["HorizontalPodAutoscaler"]
    assert (hpa["spec"]["minReplicas"], hpa["spec"]["maxReplicas"]) == (1, 2)
    (deployment,) = kinds["Deployment"]
    (spec,) = deployment["spec"]["template"]["spec"]["containers"]
    assert spec["image"] == "cobra-ppm:dev"
    assert spec["resources"]["limits"]["cpu"] == "1"
    assert kinds["ConfigMap"][0]["data"]["COBRA_WORKERS"] == "1"
    (pdb,) = kinds["PodDisruptionBudget"]
    assert pdb["spec"]["minAvailable"] == 0


# ---------------------------------------------------------------------------
# TLS: probes over HTTPS, the certificate from a Secret, Prometheus verifying it


def probes(container_spec: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {k: container_spec[k] for k in ("startupProbe", "livenessProbe", "readinessProbe")}


def test_tls_component_puts_the_probes_on_https_and_mounts_the_certificate() -> None:
    docs = production()
    plain = container(by_kind(rendered(BASE)))
    spec = container(docs)
    for name, probe in probes(spec).items():
        assert probe["httpGet"]["scheme"] == "HTTPS", name
        # same path and port as without TLS; only the scheme changes
        assert {**probe["httpGet"], "scheme": "HTTP"} == {
            **plain[name]["httpGet"],
            "scheme": "HTTP",
        }
    data = config(docs)
    settings = Settings(tls_cert=data["COBRA_TLS_CERT"], tls_key=data["COBRA_TLS_KEY"])
    assert settings.tls_enabled
    (deployment,) = docs["Deployment"]
    volumes = {v["name"]: v for v in deployment["spec"]["template"]["spec"]["volumes"]}
    mounts = {m["mountPath"]: m for m in spec["volumeMounts"]}
    for path in (data["COBRA_TLS_CERT"], data["COBRA_TLS_KEY"]):
        folder, file = path.rsplit("/", 1)
        mount = mounts[folder]
        assert mount["readOnly"] is True
        secret = volumes[mount["name"]]["secret"]
        assert secret["secretName"] == "cobra-ppm-tls"
        assert file in {"tls.crt", "tls.key"}  # the keys of a kubernetes.io/tls Secret
        # group-readable: the pod's fsGroup is the server's group, the key stays private
        assert secret["defaultMode"] == 0o440
    pod = deployment["spec"]["template"]["spec"]
    assert pod["securityContext"]["fsGroup"] == pod["securityContext"]["runAsGroup"]


def test_prometheus_verifies_the_certificate_under_the_service_name() -> None:
    docs = production()
    (monitor,) = docs["ServiceMonitor"]
    (endpoint,) = monitor["spec"]["endpoints"]
    assert endpoint["scheme"] == "https"
    tls = endpoint["tlsConfig"]
    assert "insecureSkipVerify" not in tls
    assert tls["ca"]["secret"] == {"name": "cobra-ppm-tls", "key": "ca.crt"}
    (service,) = [s for s in docs["Service"] if s["metadata"]["name"] == "cobra-ppm"]
    namespace = service["metadata"]["namespace"]
    assert tls["serverName"] == f"{service['metadata']['name']}.{namespace}.svc"


def test_components_apply_without_the_prometheus_operator(tmp_path: Path) -> None:
    """TLS and API keys patch the ServiceMonitor only where there is one."""
    kinds = by_kind(render_with(tmp_path, ["tls", "api-keys"]))
    assert "ServiceMonitor" not in kinds
    spec = container(kinds)
    assert all(p["httpGet"]["scheme"] == "HTTPS" for p in probes(spec).values())
    assert [e["name"] for e in spec["env"]] == ["COBRA_API_KEYS"]
    for doc in (d for docs in kinds.values() for d in docs):
        kubernetes_validate.validate(doc, K8S_VERSIONS[-1], strict=True)


# ---------------------------------------------------------------------------
# API keys: the server's from a Secret, and one of them for Prometheus


def test_api_keys_come_from_a_secret_and_prometheus_sends_one_as_bearer() -> None:
    from cobra_ppm.server.auth import bearer_token

    docs = production()
    (env,) = container(docs)["env"]
    assert env["name"] == "COBRA_API_KEYS"
    server_keys = env["valueFrom"]["secretKeyRef"]
    (monitor,) = docs["ServiceMonitor"]
    (endpoint,) = monitor["spec"]["endpoints"]
    auth = endpoint["authorization"]
    # the same Secret holds the server's list and the one key Prometheus presents
    assert auth["credentials"]["name"] == server_keys["name"] == "cobra-ppm-api-keys"
    assert auth["credentials"]["key"] != server_keys["key"]
    # Prometheus sends "Authorization: <type> <credentials>"; the server reads Bearer
    assert auth["type"] == "Bearer"
    assert bearer_token(f"{auth['type']} the-key") == b"the-key"
    assert "COBRA_API_KEYS" not in config(docs)  # keys are not in the ConfigMap


# ---------------------------------------------------------------------------
# autoscaling on in-flight requests (KEDA)


def scaled_object() -> dict[str, Any]:
    (scaled,) = production()["ScaledObject"]
    return dict(scaled)


def inflight_trigger(scaled: dict[str, Any]) -> dict[str, Any]:
    (trigger,) = [t for t in scaled["spec"]["triggers"] if t["type"] == "prometheus"]
    return dict(trigger)


def test_production_scales_on_in_flight_requests_with_keda() -> None:
    docs = production()
    assert "HorizontalPodAutoscaler" not in docs  # KEDA makes and owns it
    scaled = scaled_object()
    (hpa,) = by_kind(rendered(BASE))["HorizontalPodAutoscaler"]
    assert scaled["spec"]["scaleTargetRef"] == hpa["spec"]["scaleTargetRef"]
    assert scaled["spec"]["minReplicaCount"] == hpa["spec"]["minReplicas"]
    assert scaled["spec"]["maxReplicaCount"] == hpa["spec"]["maxReplicas"]
    behavior = scaled["spec"]["advanced"]["horizontalPodAutoscalerConfig"]["behavior"]
    assert behavior == hpa["spec"]["behavior"]
    trigger = inflight_trigger(scaled)
    assert trigger["metricType"] == "AverageValue"  # replicas = ceil(sum / threshold)
    query = trigger["metadata"]["query"]
    assert re.search(rf"\b{INFLIGHT_METRIC}\{{", query)
    # two in flight per worker of a pod: one computing, one waiting
    workers = int(config(docs)["COBRA_WORKERS"])
    assert float(trigger["metadata"]["threshold"]) == 2 * workers
    assert trigger["metadata"]["ignoreNullValues"] == "false"
    (cpu,) = [t for t in scaled["spec"]["triggers"] if t["type"] == "cpu"]
    assert cpu["metadata"]["value"] == str(hpa["spec"]["metrics"][0]["resource"]["target"][
        "averageUtilization"])  # fmt: skip


def test_the_scaling_query_selects_this_service_as_the_operator_labels_it() -> None:
    """The Prometheus Operator labels each series with the namespace and Service it
    scraped; the query must name this Deployment's, or it sums another service's load."""
    docs = production()
    query = inflight_trigger(scaled_object())["metadata"]["query"]
    labels = dict(re.findall(r'(\w+)="([^"]*)"', query))
    (service,) = [s for s in docs["Service"] if s["metadata"]["name"] == "cobra-ppm"]
    (monitor,) = docs["ServiceMonitor"]
    assert (
        monitor["spec"]["selector"]["matchLabels"].items() <= service["metadata"]["labels"].items()
    )
    assert labels == {
        "namespace": service["metadata"]["namespace"],
        "service": service["metadata"]["name"],
    }


def test_the_scaling_metric_is_a_gauge_the_server_exports(server: Any) -> None:
    text = httpx.get(f"{server.http_url}/metrics", timeout=10).text
    types = dict(re.findall(r"^# TYPE (\S+) (\S+)$", text, flags=re.MULTILINE))
    assert types.get(INFLIGHT_METRIC) == "gauge"
    assert not INFLIGHT_METRIC.endswith("_total")  # gauges lose that suffix (issue 12)
    assert re.search(rf"^{INFLIGHT_METRIC} \d", text, flags=re.MULTILINE)

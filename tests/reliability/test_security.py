"""API keys on both transports (constant time), TLS with a self-signed cert, no secrets logged."""

from __future__ import annotations

import datetime
import ipaddress
import ssl
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import grpc
import httpx
import pytest
from grpc_health.v1 import health_pb2, health_pb2_grpc
from grpc_reflection.v1alpha import reflection_pb2, reflection_pb2_grpc

from cobra_ppm.server import auth
from cobra_ppm_client.v1 import cobra_ppm_pb2 as pb
from cobra_ppm_client.v1 import cobra_ppm_pb2_grpc as pb_grpc
from tests.conftest import LiveServer, start_server
from tests.reliability.conftest import ONE_BLOCK, TINY

KEYS = ("k1-7f3a9c0e5b-first-robot-key", "k2-0b8d4e6a1c-second-robot-key")
WRONG = "k9-wrong-token-never-valid-55"
SMALL: dict[str, Any] = {"tower": ONE_BLOCK, "samples": 2, "seed": 1}
GRPC_SMALL = pb.StabilityRequest(
    tower=pb.Tower(blocks=[pb.Block(position=[0.0, 0.0, 0.0375])]), samples=2, seed=1
)


def bearer(key: str) -> dict[str, str]:
    return {"authorization": f"Bearer {key}"}


@pytest.fixture(scope="module")
def keyed() -> Iterator[LiveServer]:
    live = start_server(
        workers=1, env={**TINY, "COBRA_API_KEYS": ",".join(KEYS), "COBRA_LOG_LEVEL": "debug"}
    )
    yield live
    live.stop()


# -- the comparison ------------------------------------------------------------------


def test_every_key_is_compared_with_compare_digest_even_after_a_match(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    calls: list[tuple[bytes, bytes]] = []

    def spy(a: bytes, b: bytes) -> bool:
        calls.append((a, b))
        return a == b

    monkeypatch.setattr(auth.hmac, "compare_digest", spy)
    keys = [k.encode() for k in KEYS]
    assert auth.key_matches(f"Bearer {KEYS[0]}", keys) is True
    assert len(calls) == 2  # the second key is compared too: no early exit
    assert auth.key_matches(f"bearer {KEYS[1]}", keys) is True
    assert auth.key_matches(f"Bearer {WRONG}", keys) is False
    assert auth.key_matches(KEYS[0], keys) is False  # no "Bearer " scheme
    assert auth.key_matches("Bearer ", keys) is False
    assert auth.key_matches(None, keys) is False
    assert len(calls) == 12  # 6 checks x 2 keys, whatever the input


# -- REST ----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("method", "path"),
    [
        ("POST", "/v1/stability"),
        ("POST", "/v1/next-best-action"),
        ("GET", "/v1/info"),
        ("GET", "/metrics"),
        ("GET", "/openapi.json"),
        ("GET", "/docs"),
    ],
)
@pytest.mark.parametrize("headers", [{}, bearer(WRONG), {"authorization": KEYS[0]}])
def test_rest_without_a_valid_key_is_401(
    keyed: LiveServer, method: str, path: str, headers: dict[str, str]
) -> None:
    response = httpx.request(
        method, f"{keyed.http_url}{path}", json=SMALL if method == "POST" else None, headers=headers
    )
    assert response.status_code == 401
    assert response.json()["error"] == {
        "code": "unauthenticated",
        "message": "missing or wrong API key (Authorization: Bearer KEY)",
    }


@pytest.mark.parametrize("key", KEYS)
def test_rest_with_either_key_is_answered(keyed: LiveServer, key: str) -> None:
    response = httpx.post(f"{keyed.http_url}/v1/stability", json=SMALL, headers=bearer(key))
    assert response.status_code == 200 and response.json()["samples"] == 2
    assert httpx.get(f"{keyed.http_url}/v1/info", headers=bearer(key)).json()["settings"]["auth"]


def test_rest_health_endpoints_stay_open(keyed: LiveServer) -> None:
    assert httpx.get(f"{keyed.http_url}/healthz").json() == {"status": "ok"}
    assert httpx.get(f"{keyed.http_url}/readyz").json()["status"] == "ready"


# -- gRPC ----------------------------------------------------------------------------


def test_grpc_without_a_valid_key_is_unauthenticated_everywhere_but_health(
    keyed: LiveServer,
) -> None:
    with grpc.insecure_channel(keyed.grpc_target) as channel:
        stub = pb_grpc.CobraPPMStub(channel)
        for metadata in ((), (("authorization", f"Bearer {WRONG}"),)):
            for call, request in (
                (stub.PredictStability, GRPC_SMALL),
                (stub.GetInfo, pb.InfoRequest()),
            ):
                with pytest.raises(grpc.RpcError) as caught:
                    call(request, timeout=10, metadata=metadata)
                assert caught.value.code() == grpc.StatusCode.UNAUTHENTICATED
                assert dict(caught.value.trailing_metadata())["cobra-code"] == "unauthenticated"
        reflect = reflection_pb2_grpc.ServerReflectionStub(channel)
        with pytest.raises(grpc.RpcError) as caught:
            list(
                reflect.ServerReflectionInfo(
                    iter([reflection_pb2.ServerReflectionRequest(list_services="")]), timeout=10
                )
            )
        assert caught.value.code() == grpc.StatusCode.UNAUTHENTICATED
        health = health_pb2_grpc.HealthStub(channel)
        answer = health.Check(health_pb2.HealthCheckRequest(service=""), timeout=10)
        assert answer.status == health_pb2.HealthCheckResponse.SERVING


def test_grpc_with_a_key_is_answered(keyed: LiveServer) -> None:
    with grpc.insecure_channel(keyed.grpc_target) as channel:
        stub = pb_grpc.CobraPPMStub(channel)
        reply = stub.PredictStability(
            GRPC_SMALL, timeout=30, metadata=(("authorization", f"Bearer {KEYS[1]}"),)
        )
    assert reply.samples == 2 and 0.0 <= reply.p_stable <= 1.0


def test_no_key_or_presented_token_appears_in_the_log(keyed: LiveServer) -> None:
    # every test above ran against this server, with right and wrong keys, at debug level
    httpx.post(f"{keyed.http_url}/v1/stability", json=SMALL, headers=bearer(WRONG))
    httpx.post(f"{keyed.http_url}/v1/stability", json=SMALL, headers=bearer(KEYS[0]))
    log = keyed.log()
    assert '"msg": "request"' in log  # the log is really being written
    for secret in (*KEYS, WRONG, "Bearer"):
        assert secret not in log


def test_a_settings_error_does_not_print_the_keys() -> None:
    server = start_server(
        workers=1,
        env={"COBRA_API_KEYS": ",".join(KEYS), "COBRA_TLS_CERT": "/nonexistent.pem"},
        wait=False,
    )
    assert server.process.wait(60) != 0
    log = server.log()
    assert "tls_cert and tls_key go together" in log
    assert all(key not in log for key in KEYS)


# -- TLS -----------------------------------------------------------------------------


def _self_signed(folder: Path) -> tuple[Path, Path]:
    from cryptography import x509
    from cryptography.hazmat.primitives import hashes, serialization
    from cryptography.hazmat.primitives.asymmetric import ec
    from cryptography.x509.oid import NameOID

    key = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name([x509.NameAttribute(NameOID.COMMON_NAME, "localhost")])
    now = datetime.datetime.now(datetime.UTC)
    cert = (
        x509.CertificateBuilder()
        .subject_name(name)
        .issuer_name(name)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - datetime.timedelta(minutes=5))
        .not_valid_after(now + datetime.timedelta(days=1))
        .add_extension(
            x509.SubjectAlternativeName(
                [x509.DNSName("localhost"), x509.IPAddress(ipaddress.ip_address("127.0.0.1"))]
            ),
            critical=False,
        )
        .add_extension(x509.BasicConstraints(ca=True, path_length=None), critical=True)
        .sign(key, hashes.SHA256())
    )
    cert_path, key_path = folder / "cert.pem", folder / "key.pem"
    cert_path.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    key_path.write_bytes(
        key.private_bytes(
            serialization.Encoding.PEM,
            serialization.PrivateFormat.PKCS8,
            serialization.NoEncryption(),
        )
    )
    return cert_path, key_path


def test_tls_on_rest_and_grpc_with_a_self_signed_certificate(tmp_path: Path) -> None:
    cert, key = _self_signed(tmp_path)
    server = start_server(
        workers=1,
        env={
            **TINY,
            "COBRA_TLS_CERT": str(cert),
            "COBRA_TLS_KEY": str(key),
            "COBRA_API_KEYS": KEYS[0],
        },
    )
    try:
        https = f"https://127.0.0.1:{server.http_port}"
        trust = ssl.create_default_context(cafile=str(cert))
        response = httpx.post(
            f"{https}/v1/stability", json=SMALL, headers=bearer(KEYS[0]), verify=trust
        )
        assert response.status_code == 200 and response.json()["samples"] == 2
        info = httpx.get(f"{https}/v1/info", headers=bearer(KEYS[0]), verify=trust).json()
        assert info["settings"]["tls"] is True
        with pytest.raises(httpx.ConnectError):  # an unknown CA is refused
            httpx.get(f"{https}/healthz", verify=True)
        with pytest.raises(httpx.TransportError):  # plain HTTP on the TLS port
            httpx.get(f"http://127.0.0.1:{server.http_port}/healthz")

        credentials = grpc.ssl_channel_credentials(root_certificates=cert.read_bytes())
        with grpc.secure_channel(server.grpc_target, credentials) as channel:
            reply = pb_grpc.CobraPPMStub(channel).PredictStability(
                GRPC_SMALL, timeout=30, metadata=(("authorization", f"Bearer {KEYS[0]}"),)
            )
            assert reply.samples == 2
        with grpc.insecure_channel(server.grpc_target) as channel:
            with pytest.raises(grpc.RpcError) as caught:
                pb_grpc.CobraPPMStub(channel).PredictStability(GRPC_SMALL, timeout=5)
            assert caught.value.code() == grpc.StatusCode.UNAVAILABLE
        assert KEYS[0] not in server.log()
    finally:
        server.stop()

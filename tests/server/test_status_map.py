"""Every domain error maps to an HTTP status and a gRPC code, each exactly once."""

from __future__ import annotations

import grpc
import pytest

from cobra_ppm.errors import CobraError, InvalidInput, Overloaded, all_error_classes
from cobra_ppm.server.status import STATUS, grpc_status, http_status


@pytest.mark.parametrize("cls", all_error_classes(), ids=lambda c: c.__name__)
def test_every_error_class_has_an_http_and_a_grpc_mapping(cls):
    assert cls in STATUS, f"{cls.__name__} has no row of its own in the status table"
    assert 400 <= http_status(cls) <= 599
    assert isinstance(grpc_status(cls), grpc.StatusCode)


def test_the_contract_codes():
    assert http_status(InvalidInput("samples", "bad")) == 422
    assert grpc_status(InvalidInput("samples", "bad")) == grpc.StatusCode.INVALID_ARGUMENT
    assert http_status(Overloaded("full")) == 429
    assert grpc_status(Overloaded("full")) == grpc.StatusCode.RESOURCE_EXHAUSTED


def test_error_body_has_the_contract_shape():
    body = InvalidInput("tower.blocks[0].mass", "must be positive").to_body()
    assert body == {
        "error": {
            "code": "invalid_argument",
            "message": "tower.blocks[0].mass: must be positive",
            "field": "tower.blocks[0].mass",
        }
    }
    assert "field" not in CobraError("boom").to_body()["error"]


def test_rest_listener_is_tcp_with_nodelay_so_keep_alive_answers_are_not_held_back():
    import socket

    from cobra_ppm.server.app import _bind

    sock = _bind("127.0.0.1", 0)
    try:
        assert sock.proto == socket.IPPROTO_TCP  # asyncio then sets TCP_NODELAY per connection
        assert sock.getsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY) == 1
    finally:
        sock.close()

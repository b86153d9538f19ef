"""The exception hierarchy and its mapping from HTTP statuses and gRPC status codes."""

from __future__ import annotations

import grpc
import pytest

from cobra_ppm_client import errors
from cobra_ppm_client.errors import (
    ApiError,
    CobraClientError,
    InvalidArgument,
    Overloaded,
    PayloadTooLarge,
    ServerError,
    TransportError,
    Unavailable,
    error_from_grpc,
    error_from_http,
    parse_retry_after,
)


def api_error_classes() -> list[type[ApiError]]:
    return [
        cls
        for cls in vars(errors).values()
        if isinstance(cls, type) and issubclass(cls, ApiError) and cls is not ApiError
    ]


def test_every_api_error_has_an_http_and_a_grpc_mapping() -> None:
    http_classes = set(errors.HTTP_STATUS_ERRORS.values()) | {ServerError, PayloadTooLarge}
    grpc_classes = set(errors.GRPC_STATUS_ERRORS.values()) | {ServerError, PayloadTooLarge}
    for cls in api_error_classes():
        assert cls in http_classes, cls
        assert cls in grpc_classes, cls


def test_grpc_mapping_names_real_status_codes() -> None:
    names = {code.name for code in grpc.StatusCode}
    assert set(errors.GRPC_STATUS_ERRORS) <= names


def test_every_client_error_is_a_cobra_client_error() -> None:
    for cls in [*api_error_classes(), TransportError]:
        assert issubclass(cls, CobraClientError)
    assert issubclass(InvalidArgument, ValueError)


def test_http_body_maps_code_message_and_field() -> None:
    body = {
        "error": {
            "code": "invalid_argument",
            "message": "tower.blocks[1].mass: must be positive",
            "field": "tower.blocks[1].mass",
        }
    }
    error = error_from_http(422, body, request_id="r1")
    assert isinstance(error, InvalidArgument)
    assert error.field == "tower.blocks[1].mass"
    assert error.message == "tower.blocks[1].mass: must be positive"
    assert error.request_id == "r1"
    assert error.status == 422


def test_429_carries_retry_after_seconds() -> None:
    body = {"error": {"code": "overloaded", "message": "queue full"}}
    error = error_from_http(429, body, retry_after="2")
    assert isinstance(error, Overloaded)
    assert error.retry_after == 2.0


def test_grpc_resource_exhausted_is_overloaded_unless_the_code_says_too_large() -> None:
    assert type(error_from_grpc("RESOURCE_EXHAUSTED", "full")) is Overloaded
    too_large = error_from_grpc("RESOURCE_EXHAUSTED", "big", {"cobra-code": "payload_too_large"})
    assert type(too_large) is PayloadTooLarge
    assert too_large.code == "payload_too_large"


def test_grpc_without_metadata_parses_nothing_from_the_message() -> None:
    error = error_from_grpc("INVALID_ARGUMENT", "samples: must be from 1 to 1000")
    assert isinstance(error, InvalidArgument)
    assert error.field is None
    assert error.message == "samples: must be from 1 to 1000"


def test_unknown_grpc_status_is_a_server_error() -> None:
    error = error_from_grpc("INTERNAL", "boom")
    assert isinstance(error, ServerError)
    assert error.status == "INTERNAL"


@pytest.mark.parametrize(
    ("value", "seconds"), [("3", 3.0), (" 0.5 ", 0.5), ("-1", 0.0), ("soon", None), (None, None)]
)
def test_parse_retry_after(value: str | None, seconds: float | None) -> None:
    assert parse_retry_after(value) == seconds


def test_unavailable_is_retryable_and_invalid_is_not() -> None:
    from cobra_ppm_client import RetryPolicy

    policy = RetryPolicy()
    assert policy.is_retryable(Unavailable("draining"))
    assert policy.is_retryable(TransportError("refused", connect=True))
    assert not policy.is_retryable(TransportError("reset mid-answer"))
    assert not policy.is_retryable(InvalidArgument("x", field="samples"))

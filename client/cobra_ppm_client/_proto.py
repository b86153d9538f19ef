"""Conversion between the REST-shaped dictionaries and the ``cobra_ppm.v1`` messages.

The client builds every request as the REST body first (one set of helpers for
both transports), then converts it here for gRPC. A field the message does not
have, or a value of the wrong type, raises :class:`InvalidArgument` naming the
field with the same path the server would use (``tower.blocks[1].mass``), before
anything is sent.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

from cobra_ppm.v1 import cobra_ppm_pb2 as pb
from cobra_ppm_client.errors import InvalidArgument
from cobra_ppm_client.models import (
    Action,
    NextBestActionResult,
    SampleDetail,
    StabilityResult,
    _positions,
)


def _fill(message: Any, data: Any, name: str, nested: Mapping[str, Callable[..., None]]) -> None:
    """Copy ``data`` into ``message`` field by field; ``nested`` fills sub-messages."""
    if not isinstance(data, Mapping):
        raise InvalidArgument(f"{name or 'body'}: must be an object", field=name or "body")
    for key, value in data.items():
        where = f"{name}.{key}" if name else str(key)
        if value is None:
            continue  # JSON null means omitted, as on REST
        if key in nested:
            nested[key](getattr(message, key), value, where)
            continue
        if key not in message.DESCRIPTOR.fields_by_name:
            raise InvalidArgument(f"{where}: unknown field", field=where)
        descriptor = message.DESCRIPTOR.fields_by_name[key]
        try:
            if descriptor.is_repeated:
                values = [value] if isinstance(value, int | float) else list(value)
                getattr(message, key).extend(values)
            else:
                setattr(message, key, value)
        except (TypeError, ValueError) as exc:
            raise InvalidArgument(f"{where}: {exc}", field=where) from exc


def _block(message: pb.Block, data: Any, name: str) -> None:
    _fill(message, data, name, {})


def _tower(message: pb.Tower, data: Any, name: str) -> None:
    if not isinstance(data, Mapping):
        raise InvalidArgument(f"{name}: must be an object", field=name)
    for key in data:
        if key != "blocks":
            raise InvalidArgument(f"{name}.{key}: unknown field", field=f"{name}.{key}")
    blocks = data.get("blocks")
    if not isinstance(blocks, list | tuple):
        raise InvalidArgument(f"{name}.blocks: must be a list of blocks", field=f"{name}.blocks")
    for i, block in enumerate(blocks):
        _block(message.blocks.add(), block, f"{name}.blocks[{i}]")


def _noise(message: pb.Noise, data: Any, name: str) -> None:
    _fill(message, data, name, {})


def _observations(field: Any, data: Any, name: str) -> None:
    if isinstance(data, str | bytes) or not isinstance(data, list | tuple):
        raise InvalidArgument(f"{name}: must be a list of towers", field=name)
    for i, tower in enumerate(data):
        _tower(field.add(), tower, f"{name}[{i}]")


def _prior(field: Any, data: Any, name: str) -> None:
    if isinstance(data, str | bytes) or not isinstance(data, list | tuple):
        raise InvalidArgument(f"{name}: must be a list of {{block, mean, sigma}}", field=name)
    for i, entry in enumerate(data):
        _fill(field.add(), entry, f"{name}[{i}]", {})


_NESTED: dict[str, Callable[..., None]] = {
    "tower": _tower,
    "observations": _observations,
    "prior": _prior,
    "block": _block,
    "noise": _noise,
}


def stability_request(body: Mapping[str, Any]) -> pb.StabilityRequest:
    message = pb.StabilityRequest()
    _fill(message, body, "", _NESTED)
    return message


def next_best_action_request(body: Mapping[str, Any]) -> pb.NextBestActionRequest:
    message = pb.NextBestActionRequest()
    _fill(message, body, "", _NESTED)
    return message


def _action(message: pb.Action) -> Action:
    return Action(message.x, message.y, message.p_stable)


def stability_result(message: pb.StabilityResponse) -> StabilityResult:
    detail = tuple(
        SampleDetail(_positions(list(d.positions)), d.weight, d.stable)
        for d in message.samples_detail
    )
    lo, hi = [*message.interval, math.nan, math.nan][:2]
    return StabilityResult(
        p_stable=message.p_stable,
        stable=message.stable,
        threshold=message.threshold,
        samples=message.samples,
        ess=message.ess,
        interval=(lo, hi),
        seed=message.seed,
        elapsed_ms=message.elapsed_ms,
        samples_detail=detail or None,
        routes=_routes(message),
    )


def next_best_action_result(message: pb.NextBestActionResponse) -> NextBestActionResult:
    return NextBestActionResult(
        action=_action(message.action),
        feasible=message.feasible,
        best=_action(message.best),
        baseline=_action(message.baseline),
        candidates=tuple(_action(c) for c in message.candidates),
        stable_set=tuple(message.stable_set),
        samples=message.samples,
        seed=message.seed,
        elapsed_ms=message.elapsed_ms,
        routes=_routes(message),
        chosen_by=message.chosen_by or None,
    )


def _routes(message: Any) -> dict[str, int] | None:
    if not message.HasField("routes"):
        return None
    r = message.routes
    return {"screen": r.screen, "early_stop": r.early_stop, "full": r.full}

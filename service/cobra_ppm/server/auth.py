"""API-key checks shared by both transports: ``Authorization: Bearer KEY``.

Every configured key is compared, always, with :func:`hmac.compare_digest`, so the
time taken does not reveal which key (or how much of one) matched.
"""

from __future__ import annotations

import hmac
from collections.abc import Sequence


def bearer_token(header: str | bytes | None) -> bytes:
    """The token of an ``Authorization: Bearer TOKEN`` value; empty when absent or malformed."""
    if header is None:
        return b""
    raw = header if isinstance(header, bytes) else header.encode("utf-8", "surrogateescape")
    if raw[:7].lower() != b"bearer ":
        return b""
    return raw[7:].strip()


def matching_key(header: str | bytes | None, keys: Sequence[bytes]) -> int | None:
    """The index of the key the header carries, or None (constant time per key)."""
    token = bearer_token(header)
    # a list, not a generator: compare against every key even after a match
    matches = [hmac.compare_digest(token, key) for key in keys]
    return matches.index(True) if token and any(matches) else None


def key_matches(header: str | bytes | None, keys: Sequence[bytes]) -> bool:
    """True when the header carries one of ``keys`` (constant time per key)."""
    return matching_key(header, keys) is not None


def client_name(key_index: int | None, peer: str | None) -> str | None:
    """Who a request comes from, for the admission's shares: the API key's index when
    keys are on (never the key itself), else the connection's peer address."""
    return f"key:{key_index}" if key_index is not None else peer

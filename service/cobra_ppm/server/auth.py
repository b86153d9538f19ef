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


def key_matches(header: str | bytes | None, keys: Sequence[bytes]) -> bool:
    """True when the header carries one of ``keys`` (constant time per key)."""
    token = bearer_token(header)
    # a list, not a generator: compare against every key even after a match
    return any([hmac.compare_digest(token, key) for key in keys]) and bool(token)

"""The answer cache: identical requests with an explicit seed get the same answer.

Only a request that names its seed is cached (without one, each call draws anew,
so two calls rightly differ). The key is the parsed query, so two bodies that say
the same thing in different words (defaults spelled out or left out) share it.
"""

from __future__ import annotations

import json
from collections import OrderedDict
from dataclasses import asdict
from typing import Any


class AnswerCache:
    """A small LRU of answers; ``size`` 0 turns it off."""

    def __init__(self, size: int) -> None:
        self.size = size
        self._items: OrderedDict[str, dict[str, Any]] = OrderedDict()

    def get(self, key: str | None) -> dict[str, Any] | None:
        if key is None or self.size == 0 or key not in self._items:
            return None
        self._items.move_to_end(key)
        return dict(self._items[key])

    def put(self, key: str | None, answer: dict[str, Any]) -> None:
        if key is None or self.size == 0:
            return
        self._items[key] = dict(answer)
        self._items.move_to_end(key)
        while len(self._items) > self.size:
            self._items.popitem(last=False)


def cache_key(method: str, query: Any, *, seeded: bool) -> str | None:
    """The key of a parsed query, or None when the request drew its own seed."""
    if not seeded:
        return None
    return method + json.dumps(asdict(query), sort_keys=True, default=str)

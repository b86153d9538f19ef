"""The deploy tests share the client tests' ``server`` fixture (a real local server)."""

from tests.client.conftest import _own_live_server, server

__all__ = ["_own_live_server", "server"]

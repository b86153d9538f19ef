"""The wire code under its old import path: ``cobra_ppm.v1`` is ``cobra_ppm_client.v1``.

The generated stubs ship in the client distribution (``client/cobra_ppm_client/v1``,
regenerated with ``python scripts/gen_proto.py``); this alias keeps imports of
``cobra_ppm.v1.cobra_ppm_pb2`` and ``cobra_ppm.v1.cobra_ppm_pb2_grpc`` working and
holds no code of its own. New code imports ``cobra_ppm_client.v1``.
"""

import sys

from cobra_ppm_client.v1 import cobra_ppm_pb2, cobra_ppm_pb2_grpc

for _module in (cobra_ppm_pb2, cobra_ppm_pb2_grpc):
    sys.modules[f"{__name__}.{_module.__name__.rsplit('.', 1)[1]}"] = _module

__all__ = ["cobra_ppm_pb2", "cobra_ppm_pb2_grpc"]

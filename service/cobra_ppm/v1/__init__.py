"""Generated gRPC/protobuf code for package ``cobra_ppm.v1`` (from ``proto/cobra_ppm/v1``).

Do not edit: regenerate with ``python scripts/gen_proto.py``; a test fails when
the committed copy is stale.
"""

"""Regenerate the Python gRPC code from proto/ into client/cobra_ppm_client/v1/.

The stubs ship in the client distribution (``cobra-ppm-client[grpc]``), so the proto
directory ``cobra_ppm/v1`` is mapped to the import path ``cobra_ppm_client/v1``:
protoc then writes imports and module names of the client package, and the wire
names (package ``cobra_ppm.v1``, service ``cobra_ppm.v1.CobraPPM``) stay as they are.

protoc stamps its own version into the code as the oldest runtime it accepts
(``ValidateProtobufRuntimeVersion(...)`` and ``GRPC_GENERATED_VERSION``). The code it
writes uses nothing newer than protobuf 5.26's builder API and grpcio 1.63's
``_registered_method``, so the stamps are lowered to the ``[grpc]`` extra's floors,
the last releases that install on Python 3.8 (protobuf 5.29, grpcio 1.70); the
client then runs on ROS Noetic's Python while the server keeps its own newer pins.
The rewrite fails loudly when protoc's output changes shape.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PROTO_DIR = ROOT / "proto" / "cobra_ppm" / "v1"
IMPORT_DIR = "cobra_ppm_client/v1"  # where the stubs are imported from
DEFAULT_OUT = ROOT / "client"

PROTOBUF_FLOOR = (5, 29, 0)
GRPC_FLOOR = "1.70.0"

_PROTOBUF_STAMP = re.compile(r"(_runtime_version\.Domain\.PUBLIC,\n)\s*\d+,\n\s*\d+,\n\s*\d+,\n")
_PROTOBUF_COMMENT = re.compile(r"^# Protobuf Python Version: .*$", re.MULTILINE)
_GRPC_STAMP = re.compile(r"^GRPC_GENERATED_VERSION = '[^']*'$", re.MULTILINE)


def _lower_stamps(path: Path) -> None:
    text = path.read_text()
    if path.name.endswith("_pb2.py"):
        major, minor, patch = PROTOBUF_FLOOR
        text, stamps = _PROTOBUF_STAMP.subn(
            lambda m: f"{m.group(1)}    {major},\n    {minor},\n    {patch},\n", text
        )
        text, comments = _PROTOBUF_COMMENT.subn(
            f"# Protobuf Python Version: {major}.{minor}.{patch} (floor; see scripts/gen_proto.py)",
            text,
        )
        if (stamps, comments) != (1, 1):
            raise SystemExit(f"{path.name}: unexpected protoc output, no runtime version stamp")
    elif path.name.endswith("_pb2_grpc.py"):
        text, stamps = _GRPC_STAMP.subn(f"GRPC_GENERATED_VERSION = '{GRPC_FLOOR}'", text)
        if stamps != 1:
            raise SystemExit(f"{path.name}: unexpected protoc output, no GRPC_GENERATED_VERSION")
    path.write_text(text)


def generate(out_dir: Path) -> None:
    """Write ``cobra_ppm_client/v1/*_pb2*`` under ``out_dir``."""
    from grpc_tools import protoc

    protos = sorted(f"{IMPORT_DIR}/{p.name}" for p in PROTO_DIR.glob("*.proto"))
    args = [
        "protoc",
        f"-I{IMPORT_DIR}={PROTO_DIR}",
        f"--python_out={out_dir}",
        f"--grpc_python_out={out_dir}",
        f"--pyi_out={out_dir}",
        *protos,
    ]
    if protoc.main(args) != 0:
        raise SystemExit("protoc failed")
    for path in sorted((out_dir / IMPORT_DIR).glob("*_pb2*.py")):
        _lower_stamps(path)


if __name__ == "__main__":
    generate(Path(sys.argv[1]) if len(sys.argv) > 1 else DEFAULT_OUT)

"""The ``cobra-ppm`` command line.

Each sub-command lives in its own module exposing ``register(subparsers)``; a
module imports its heavy dependencies inside the handler, so ``cobra-ppm --help``
and the client-side commands (``stability``, ``next-best-action``) work on a
client-only install (no torch, pyro or pybullet).
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

# module names under cobra_ppm.cli, in the order their commands are listed
COMMAND_MODULES = ("serve", "query", "evaluate", "calibrate", "bench")


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="cobra-ppm",
        description="Causal Bayesian reasoning for robot block stacking (Pyro + PyBullet).",
    )
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(f"cobra_ppm.cli.{name}").register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    code = args.func(args)
    return int(code or 0)


if __name__ == "__main__":
    sys.exit(main())

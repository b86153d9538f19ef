"""The command table names only commands that exist (a missing one is an error, not a skip)."""

from __future__ import annotations

import importlib

from cobra_ppm.cli import COMMAND_MODULES, build_parser


def test_every_command_module_in_the_table_exists_and_registers() -> None:
    for name in COMMAND_MODULES:
        assert hasattr(importlib.import_module(f"cobra_ppm.cli.{name}"), "register"), name
    choices = build_parser()._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    assert set(choices) == {
        "serve",
        "stability",
        "next-best-action",
        "counterfactual",
        "eval",
        "calibrate",
        "bench",
    }

"""`hilrig`: the rig's command line.

Each subcommand lives in its own module that exposes ``register(subparsers)``; the
module adds its parser and sets ``func`` (a callable taking the parsed namespace and
returning the exit code). Add a subcommand by adding its module to ``SUBCOMMAND_MODULES``.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from rig.errors import RigError

SUBCOMMAND_MODULES: tuple[str, ...] = (
    "rig.cli_fmu",
    "rig.cli_plant",
    "rig.cli_run",
    "emulators.cli_gateway",
    "emulators.cli_canbus",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hilrig",
        description="Hardware-in-the-loop rig for conveyor slip detection and singulation.",
    )
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in SUBCOMMAND_MODULES:
        importlib.import_module(name).register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        code: int = args.func(args)
    except RigError as exc:
        print(f"hilrig {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"hilrig {args.command}: interrupted", file=sys.stderr)
        return 130
    return code


if __name__ == "__main__":
    sys.exit(main())

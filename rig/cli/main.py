"""`hilrig`: the rig's command line.

Each subcommand family lives in its own module of this package that exposes
``register(subparsers)``; the module adds its parsers and sets ``func`` (a callable
taking the parsed namespace and returning the exit code). Add one by adding its module
to ``SUBCOMMANDS``.

Exit codes (README.md lists them too):

- 0 (``EXIT_PASSED``): done; every scenario run passed.
- 1 (``EXIT_FAILED``): a scenario ran and failed an expectation, or its run was cut
  short (its report says why).
- 2 (``EXIT_USAGE``): nothing was judged: a bad argument (argparse's own code), a file
  that does not validate, or another error the rig names (a :class:`RigError`).
- 3 (``EXIT_INTERNAL``): the rig itself broke (an unexpected exception; the traceback
  is on stderr). Python would exit 1 here, which would read as a failed scenario.
- 130 (``EXIT_INTERRUPTED``): interrupted (SIGINT, Ctrl-C, or SIGTERM); a run is judged
  as far as it got first.
"""

from __future__ import annotations

import argparse
import signal
import sys
import traceback
from collections.abc import Sequence
from importlib.metadata import PackageNotFoundError, version
from types import FrameType, ModuleType

from common.errors import RigError
from rig.cli import campaign, canbus, fmu, gateway, plant, run, schema

SUBCOMMANDS: tuple[ModuleType, ...] = (fmu, plant, run, campaign, gateway, canbus, schema)

EXIT_PASSED = 0
EXIT_FAILED = 1
EXIT_USAGE = 2
EXIT_INTERNAL = 3
EXIT_INTERRUPTED = 130
DISTRIBUTION = "conveyor-hil"


def package_version() -> str:
    """The installed distribution's version (pyproject.toml's), "unknown" when the code
    runs from a tree that was never installed."""
    try:
        return version(DISTRIBUTION)
    except PackageNotFoundError:
        return "unknown"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hilrig",
        description="Hardware-in-the-loop rig for conveyor slip detection and singulation.",
        epilog="exit codes: 0 passed, 1 a scenario failed, 2 usage or validation error, "
        "3 the rig itself broke, 130 interrupted",
    )
    parser.add_argument("--version", action="version", version=f"hilrig {package_version()}")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for module in SUBCOMMANDS:
        module.register(subparsers)
    return parser


def _terminate(signum: int, frame: FrameType | None) -> None:
    """SIGTERM ends the rig as Ctrl-C does (it is handed on as SIGINT, which asyncio
    turns into a clean cancellation of the run): the run is cut short, its files
    closed and judged as far as it got."""
    del signum, frame
    signal.raise_signal(signal.SIGINT)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)  # exits 2 on a usage error, 0 on --help/--version
    signal.signal(signal.SIGTERM, _terminate)
    try:
        code: int = args.func(args)
    except RigError as exc:
        print(f"hilrig {args.command}: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print(f"hilrig {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception:
        traceback.print_exc()
        print(f"hilrig {args.command}: internal error (the traceback above)", file=sys.stderr)
        return EXIT_INTERNAL
    return code


if __name__ == "__main__":
    sys.exit(main())

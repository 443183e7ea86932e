"""The ``lightcrew`` command line: one subcommand module per job under ``lightcrew.commands``."""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import traceback
from collections.abc import Sequence

from lightcrew import __version__
from lightcrew.errors import LightcrewError

# Each module defines ``register(subparsers)``, which adds its parser and sets ``handler``
# (a callable taking the parsed namespace and returning the exit status).
COMMAND_MODULES: tuple[str, ...] = (
    "info",
    "validate",
    "preview",
    "plan",
    "run",
    "check",
    "batch",
    "report",
)

BUG_EXIT_CODE = 3
"""Exit status of an unexpected exception (a bug, not a bad input: those exit 2)."""

DEBUG_ENV = "LIGHTCREW_DEBUG"
"""Set to 1 to print the traceback of an unexpected exception."""


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="lightcrew",
        description=(
            "Simulation testbed for a flying film crew: a camera UAV and light UAVs flown by "
            "formation MPC through church interiors in MuJoCo."
        ),
    )
    parser.add_argument("--version", action="version", version=f"lightcrew {__version__}")
    subparsers = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(f"lightcrew.commands.{name}").register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        return int(args.handler(args))
    except LightcrewError as error:
        # One line, whatever the message quotes (MuJoCo's compiler errors span lines).
        message = " ".join(line.strip() for line in str(error).splitlines() if line.strip())
        print(f"lightcrew {args.command}: error: {message}", file=sys.stderr)
        return error.exit_code
    except KeyboardInterrupt:
        print(f"lightcrew {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader of our stdout went away (`lightcrew validate --json | head`): not an error.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except Exception as error:  # last line of defence: a bug, reported briefly
        # Outputs already written stay (runs write atomically; check prints each row as it
        # goes); only this command stops. The traceback is for bug reports, on request.
        message = " ".join(str(error).split())[:300]
        print(
            f"lightcrew {args.command}: internal error: {type(error).__name__}: {message}. "
            f"This is a bug in lightcrew, not in your input: please report it with the command "
            f"line and its input files"
            + ("" if _debug() else f" (rerun with {DEBUG_ENV}=1 for the traceback)"),
            file=sys.stderr,
        )
        if _debug():
            traceback.print_exc()
        return BUG_EXIT_CODE


def _debug() -> bool:
    return os.environ.get(DEBUG_ENV, "").strip().lower() not in ("", "0", "false", "no")


if __name__ == "__main__":
    sys.exit(main())

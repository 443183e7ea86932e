"""The ``lightcrew`` command line: one subcommand module per job under ``lightcrew.commands``."""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Sequence

from lightcrew import __version__
from lightcrew.errors import LightcrewError

# Each module defines ``register(subparsers)``, which adds its parser and sets ``handler``
# (a callable taking the parsed namespace and returning the exit status).
COMMAND_MODULES: tuple[str, ...] = ("info", "validate", "preview", "run", "check", "batch")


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
        print(f"lightcrew {args.command}: error: {error}", file=sys.stderr)
        return error.exit_code
    except KeyboardInterrupt:
        print(f"lightcrew {args.command}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader of our stdout went away (`lightcrew validate --json | head`): not an error.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":
    sys.exit(main())

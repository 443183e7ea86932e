"""Subcommands of the ``lightcrew`` command line, one module each."""

from __future__ import annotations

import argparse
from pathlib import Path


def input_path(text: str) -> Path:
    """argparse ``type`` of a file argument: refuses an empty path (``Path("")`` is the current
    folder, and ``lightcrew run ""`` must not fly the default mission)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("empty path: give a .toml file")
    return Path(text)

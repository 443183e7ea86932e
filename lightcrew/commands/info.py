"""``lightcrew info``: versions, GL backend and bundled scenes and missions."""

from __future__ import annotations

import argparse
import os
import platform


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "info", help="print versions, the GL backend and bundled missions"
    )
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    import mujoco

    from lightcrew import __version__
    from lightcrew.paths import scenes_dir

    print(
        f"lightcrew {__version__}, mujoco {mujoco.__version__}, python {platform.python_version()}"
    )
    print(f"MUJOCO_GL={os.environ.get('MUJOCO_GL', '')}")
    for mission in sorted(scenes_dir().glob("*/missions/*.toml")):
        print(f"mission: {mission.relative_to(scenes_dir())}")
    return 0

"""Regenerate the bundled scenes (meshes + scene.xml) deterministically.

Usage (from the repository root): ``.venv/bin/python tools/generate_scenes.py [scene ...]``.
The outputs under scenes/<name>/ are committed; edit the generators in tools/scenegen/.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

from scenegen import mosaic_wall, saint_nicholas, sternberk

BUILDERS = {
    "saint_nicholas": saint_nicholas.build,
    "sternberk": sternberk.build,
    "mosaic_wall": mosaic_wall.build,
}


def main(names: list[str]) -> int:
    scenes = Path(__file__).resolve().parent.parent / "scenes"
    for name in names or list(BUILDERS):
        if name not in BUILDERS:
            print(f"unknown scene {name!r}: use one of {', '.join(BUILDERS)}", file=sys.stderr)
            return 2
        path = BUILDERS[name](scenes / name)
        size = sum(f.stat().st_size for f in (scenes / name / "meshes").glob("*")) / 1e6
        print(f"{name}: wrote {path} ({size:.1f} MB of meshes)")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

"""Render the README picture: the camera UAV's view of the Christ statue under the planned lights.

Run: ``python tools/make_readme_image.py`` (writes docs/images/saint_nicholas.png).
"""

from __future__ import annotations

from pathlib import Path

import imageio.v3 as iio

from lightcrew.evaluation.flyalong import FlyAlongRenderer, VideoSettings
from lightcrew.mission.loader import load_mission_and_scene
from lightcrew.paths import scenes_dir

OUTPUT = Path(__file__).resolve().parent.parent / "docs" / "images" / "saint_nicholas.png"
FRAME_TIME_S = 20.0  # mid-way through the tour's first segment (the statue of Christ)


def main() -> None:
    mission, scene, _ = load_mission_and_scene(
        scenes_dir() / "saint_nicholas" / "missions" / "tour.toml"
    )
    with FlyAlongRenderer(mission, scene, VideoSettings(width=640, height=480)) as renderer:
        frame = renderer.render(FRAME_TIME_S)
    OUTPUT.parent.mkdir(parents=True, exist_ok=True)
    iio.imwrite(OUTPUT, frame)
    print(f"wrote {OUTPUT}")


if __name__ == "__main__":
    main()

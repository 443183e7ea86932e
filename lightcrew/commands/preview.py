"""``lightcrew preview MISSION --out DIR``: top/side view PNGs and a fly-along MP4 before flight."""

from __future__ import annotations

import argparse
from pathlib import Path

from lightcrew.commands import input_path
from lightcrew.commands.run import VIDEO_OPTIONS, check_option_ranges, video_arguments_error


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "preview",
        help="draw the planned mission (top and side views) and render a fly-along video",
        description=(
            "Before any flight: write top_view.png and side_view.png (axes in metres: walls, "
            "obstacles, OoIs, the expert path with waypoint times, camera heading arrows, planned "
            "light positions, infeasible waypoints flagged) and flyalong.mp4, the expert path "
            "seen from the camera with the planned lights. Rendering with 2-3 shadowed "
            "spotlights costs ~130-300 ms per frame on a CPU, so the video is short by default: "
            "320x240 pixels, 5 fps, at most 60 frames sampled evenly over the whole mission."
        ),
    )
    parser.add_argument("mission", type=input_path, help="mission .toml file")
    parser.add_argument("--out", required=True, type=Path, help="output folder (created)")
    parser.add_argument("--no-video", action="store_true", help="write the PNG views only")
    parser.add_argument("--width", type=int, default=320, help="video width, px, even (320)")
    parser.add_argument("--height", type=int, default=240, help="video height, px, even (240)")
    parser.add_argument("--fps", type=float, default=5.0, help="video frame rate, 1/s (5)")
    parser.add_argument(
        "--max-frames",
        type=int,
        default=60,
        help="frames sampled evenly over the mission (60; each costs ~0.1-0.3 s)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(handler=run)


def run(args: argparse.Namespace) -> int:
    from lightcrew.controllers.obstacle_map import ObstacleMap
    from lightcrew.evaluation.flyalong import VideoSettings, write_flyalong
    from lightcrew.evaluation.preflight import write_views
    from lightcrew.mission.loader import load_mission_and_scene

    check_option_ranges(args, VIDEO_OPTIONS)
    try:
        settings = VideoSettings(
            width=args.width, height=args.height, fps=args.fps, max_frames=args.max_frames
        )
    except ValueError as error:
        raise video_arguments_error(error) from None
    mission, scene, model = load_mission_and_scene(args.mission)
    for warning in mission.warnings:
        print(f"warning: {warning}")
    views = write_views(mission, scene, ObstacleMap.from_model(model), args.out)
    for path in views.values():
        print(f"wrote {path}")
    if not args.no_video:
        video = write_flyalong(
            mission, scene, args.out / "flyalong.mp4", settings, progress=not args.quiet
        )
        print(f"wrote {video}")
    return 0

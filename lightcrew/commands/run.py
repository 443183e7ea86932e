"""``lightcrew run [MISSION] [--out DIR] [--seed N] [--no-video] [--no-scoring] [--rerun] ...``."""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from lightcrew.commands import input_path
from lightcrew.errors import InputError

if TYPE_CHECKING:
    from lightcrew.run.config import RunConfig
    from lightcrew.run.out_dir import RunFolder
    from lightcrew.run.results import RunResult

EXIT_CODES = {"completed": 0, "cut_short": 0, "interrupted": 130}
"""Process exit status per run exit status; any abort (collision, nan, ...) exits 1. A run cut
short by ``--duration`` flew what was asked (0) but is not ``completed`` in metrics.json."""


def check_option_ranges(args: argparse.Namespace, flags: tuple[str, ...]) -> None:
    """Refuse a numeric option outside its documented range
    (``lightcrew.mission.limits.OPTION_RANGES``; NaN and inf included) with one InputError
    naming the flag, its range and a fix; call it first, before anything loads or flies."""
    from lightcrew.mission.limits import out_of_range

    for flag in flags:
        value = getattr(args, flag.lstrip("-").replace("-", "_"), None)
        if value is None:
            continue
        refused = out_of_range(flag, value)
        if refused is not None:
            raise InputError(None, flag, *refused)


VIDEO_OPTIONS = ("--width", "--height", "--fps", "--max-frames")
"""The video options with a documented range (``lightcrew run`` and ``lightcrew preview``)."""


def add_video_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--width", type=int, default=640, help="video width, px, even (640)")
    parser.add_argument("--height", type=int, default=480, help="video height, px, even (480)")
    parser.add_argument(
        "--fps",
        type=float,
        default=10.0,
        help="video frames per simulated second (10; a 640x480 frame with shadowed spotlights "
        "costs ~0.2-0.3 s on a CPU)",
    )
    parser.add_argument(
        "--max-frames", type=int, default=None, help="stop the video after N frames"
    )
    parser.add_argument("--no-overview", action="store_true", help="skip overview.mp4")
    parser.add_argument(
        "--render-workers",
        type=int,
        default=None,
        metavar="N",
        help="render the video frames in N worker processes beside and after the flight "
        "(default: every core; 0 or 1: in the flight's process, frame by frame)",
    )
    parser.add_argument(
        "--renderer",
        choices=("classic", "filament"),
        default="classic",
        help="renderer of the videos and the light scores: MuJoCo's classic OpenGL (default) or "
        "the physically based Filament (Vulkan; apt-get install libvulkan1 mesa-vulkan-drivers)",
    )


def add_fault_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--fault",
        action="append",
        default=[],
        metavar="SPEC",
        help="inject a fault besides the mission's: KIND[:UAV]@T_S[,NAME=VALUE]..., e.g. "
        "follower_stop:fill@40 or gust:leader@30,force_n=0;4;0 (repeatable; docs/faults.md)",
    )


def add_guidance_argument(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--no-guidance",
        action="store_true",
        help="fly the paper's MPC alone: no place repair, no routes round obstacles (docs/mpc.md)",
    )
    parser.add_argument(
        "--no-safety-filter",
        action="store_true",
        help="send the plans' setpoints unfiltered (the 100 Hz safety filter, docs/flight.md)",
    )


def register(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "run",
        help="fly a mission closed loop (MPC + flight controllers in MuJoCo) and write its outputs",
        description=(
            "Fly MISSION (default: the Saint Nicholas tour): the formation MPC every n·Δt drives "
            "the flight controllers, physics at 500 Hz, until the expert path and its hold are "
            "flown or an abort (collision, nan, fly_away, timeout, interrupted). Writes "
            "metrics.json, trajectories/, plots/, preview.mp4 and overview.mp4 (unless "
            "--no-video), the light scores of every OoI with their contact sheets in lighting/ "
            "(unless --no-scoring; needs offscreen GL) and recording.rrd (--rerun) into --out; "
            "see docs/outputs.md. Exit "
            "status 0 when completed, 1 after an abort, 130 when interrupted, 2 on bad input."
        ),
    )
    parser.add_argument(
        "mission", nargs="?", default=None, type=input_path, help="mission .toml (default: tour)"
    )
    parser.add_argument(
        "--out",
        type=output_path,
        default=None,
        help="output folder; must be new or empty unless --overwrite (default: runs/latest, "
        "replaced by every run)",
    )
    parser.add_argument(
        "--overwrite",
        action="store_true",
        help="replace an earlier run in --out whole (never mixed with this run's files)",
    )
    parser.add_argument("--seed", type=int, default=None, help="seed (default: the mission's)")
    parser.add_argument("--no-video", action="store_true", help="no preview/overview videos")
    parser.add_argument(
        "--no-scoring",
        action="store_true",
        help="skip the light scores (renders at the end of the run): flight metrics only",
    )
    add_guidance_argument(parser)
    parser.add_argument("--rerun", action="store_true", help="also write recording.rrd")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.add_argument("--duration", type=float, default=None, help="fly only this many sim s")
    parser.add_argument("--timeout", type=float, default=None, help="wall-clock budget, s")
    parser.add_argument("--csv", action="store_true", help="trajectory tables as CSV")
    add_fault_argument(parser)
    add_video_arguments(parser)
    parser.set_defaults(handler=run)


def video_arguments_error(error: ValueError) -> InputError:
    """The clear error for video options a video configuration refused."""
    return InputError(
        None,
        "--width/--height/--fps/--max-frames/--render-workers",
        str(error),
        "use even sizes, fps > 0, max-frames >= 1 and render-workers >= 0",
    )


def video_config(args: argparse.Namespace):
    from lightcrew.run.config import VideoConfig

    if getattr(args, "no_video", True):
        return None
    try:
        return VideoConfig(
            width=args.width,
            height=args.height,
            fps=args.fps,
            overview=not args.no_overview,
            max_frames=args.max_frames,
            renderer=args.renderer,
            render_workers=render_workers(args),
        )
    except ValueError as error:
        raise video_arguments_error(error) from None


def render_workers(args: argparse.Namespace) -> int:
    """``--render-workers`` (None: every core this process may use)."""
    value = getattr(args, "render_workers", 1)
    if value is None:
        from lightcrew.evaluation.video_workers import default_render_workers

        return default_render_workers()
    return value


def run_config(args: argparse.Namespace, out: Path) -> RunConfig:
    """The :class:`~lightcrew.run.config.RunConfig` the options ask for (InputError if bad)."""
    from lightcrew.run.config import RunConfig

    try:
        return RunConfig(
            out_dir=out,
            seed=args.seed,
            video=video_config(args),
            rerun=args.rerun,
            progress=not args.quiet,
            duration_s=args.duration,
            timeout_s=args.timeout,
            trajectory_format="csv" if args.csv else "parquet",
            scoring=not args.no_scoring,
            guidance=not args.no_guidance,
            safety_filter=not args.no_safety_filter,
            renderer=args.renderer,
        )
    except ValueError as error:
        raise InputError(
            None,
            "--seed/--duration/--timeout",
            str(error),
            "use a seed >= 0 and positive durations",
        ) from None


def _fly(args: argparse.Namespace, mission: Path, folder: RunFolder) -> RunResult:
    """Load ``mission``, check that ``folder``'s file system has room for the outputs it will
    write (``lightcrew.run.output_size``), fly it into the staging folder; the run's result."""
    from lightcrew.mission.overrides import load_mission_with_faults
    from lightcrew.run.output_size import estimate_outputs
    from lightcrew.run.runner import MissionRun

    config = run_config(args, folder.staging)
    loaded, scene, model = load_mission_with_faults(mission, args.fault)
    expected = estimate_outputs(config, loaded)
    folder.require_space(expected.total_bytes, expected.describe())
    return MissionRun(loaded, scene, model, config).run()


def run(args: argparse.Namespace) -> int:
    from lightcrew.paths import default_mission
    from lightcrew.run.out_dir import RunFolder, check_output_folder, out_of_space_error
    from lightcrew.run.rescue import OutputsNotWrittenError, is_storage_error
    from lightcrew.run.signals import EXIT_CODES as SIGNAL_EXIT_CODES
    from lightcrew.run.signals import STOP

    check_option_ranges(args, (*VIDEO_OPTIONS, "--duration", "--timeout"))
    mission = args.mission if args.mission is not None else default_mission()
    out = args.out if args.out is not None else DEFAULT_OUT
    overwrite = args.overwrite or args.out is None
    # The folder is checked and locked before anything heavy is imported, loaded or flown: a
    # bad --out or a second run into it fails within a second or two.
    check_output_folder(out, overwrite=overwrite)
    with RunFolder(out, overwrite=overwrite) as folder, STOP.installed():
        try:
            result = _fly(args, mission, folder)
        except KeyboardInterrupt:  # a second stop signal before the flight began: nothing flown
            if STOP.signal is None:
                raise
            print(f"lightcrew run: stopped by {STOP.describe()} before flying", file=sys.stderr)
            return SIGNAL_EXIT_CODES[STOP.signal]
        except OutputsNotWrittenError as error:  # the essentials saved where they could be
            raise error.for_folder(out) from None
        except OSError as error:
            if not is_storage_error(error):
                raise
            raise out_of_space_error(
                out, error, "What was written is kept there, marked partial where it could be."
            ) from None
        folder.commit()
    result = replace(result, out_dir=out)
    m, flight = result.metrics, result.metrics.flight
    print(
        f"{m.mission}: {result.exit_status} ({result.reason}); sim {m.sim_time_s:.1f} s, "
        f"RTF {m.realtime_factor}, collisions {flight.collisions}, "
        f"min clearance {flight.min_clearance_m} m, fov intrusion {flight.fov_intrusion_s} s"
    )
    for held in m.lighting_held:
        print(held.line())
    print(f"outputs in {result.out_dir}")
    if STOP.signal is not None:
        return SIGNAL_EXIT_CODES[STOP.signal]
    return EXIT_CODES.get(result.exit_status, 1)


DEFAULT_OUT = Path("runs/latest")
"""Where ``lightcrew run`` writes without ``--out``: replaced whole by every such run."""


def output_path(text: str) -> Path:
    """argparse ``type`` of ``--out``: an empty path is a usage error (``Path("")`` is the
    current folder, and a run must never scatter its files there)."""
    if not text.strip():
        raise argparse.ArgumentTypeError("empty path: give a folder, e.g. --out runs/NAME")
    return Path(text)

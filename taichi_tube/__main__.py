"""Command line: ``taichi-tube run|validate scene.yaml``, ``taichi-tube resume|surface|preview OUTPUT_DIR``,
``taichi-tube sweep sweep.yaml``, ``taichi-tube import scene.json`` (same as ``python -m taichi_tube``)."""
import argparse
import math
import sys

from taichi_tube.config import ConfigError, load_scene, validate
from taichi_tube.io import import_cli
from taichi_tube.sweep import cli as sweep_cli


def _parser():
    ap = argparse.ArgumentParser(prog="taichi-tube", description="Batch SPH fluid simulation with Tube Maps "
                                                                 "boundary handling")
    sub = ap.add_subparsers(dest="command", required=True)
    run = sub.add_parser("run", help="run a scene and write a ParaView time series")
    run.add_argument("scene", help="YAML scene file")
    run.add_argument("--out", help="output directory (default: output.directory or outputs/<name>)")
    stop = run.add_mutually_exclusive_group()
    stop.add_argument("--end-time", type=float, help="simulated seconds (overrides simulation.end_time)")
    stop.add_argument("--steps", type=int, help="number of time steps instead of an end time")
    run.add_argument("--arch", choices=["cpu", "cuda"], help="overrides simulation.arch")
    run.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE",
                     help="override a scene value, e.g. --set boundary.order=1 (repeatable)")
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    run.add_argument("--overwrite", action="store_true",
                     help="replace files in the output folder named like this run's outputs that no previous run "
                          "of ours wrote (a previous run's own files are always replaced)")
    go_on = sub.add_parser("resume", help="continue a stopped run from the newest checkpoint in its output "
                                          "directory (output.checkpoint_every)")
    go_on.add_argument("directory", help="the run's output directory")
    go_on.add_argument("--end-time", type=float, help="simulated seconds to run to (default: the run's own end)")
    go_on.add_argument("--no-progress", action="store_true", help="no progress bar")
    check = sub.add_parser("validate", help="check a scene without running it")
    check.add_argument("scene")
    check.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE")
    _surface_parser(sub)
    _preview_parser(sub)
    sweep_cli.add_parser(sub)
    import_cli.add_parser(sub)
    return ap


def _surface_parser(sub):
    surf = sub.add_parser("surface", help="fluid surface meshes of a finished run with splashsurf (the [surface] "
                                          "extra): series fluid_surface, also in scene.pvd")
    surf.add_argument("directory", help="the run's output directory")
    surf.add_argument("--every", type=int, help="every k-th fluid frame (default: output.surface.every or 1)")
    surf.add_argument("--smoothing-length", type=float, help="m (default 2 particle radii)")
    surf.add_argument("--cube-size", type=float, help="m, marching-cubes cell (default 0.5 particle radii)")
    surf.add_argument("--iso-surface-threshold", type=float, help="colour-field level (default 0.6)")
    surf.add_argument("--smoothing-iterations", type=int, help="weighted Laplacian passes (default 25)")
    surf.add_argument("--no-clamp-to-tank", dest="clamp_to_tank", action="store_const", const=False, default=None,
                      help="let the mesh cross the tank's walls (default: output.surface.clamp_to_tank, true)")


def _preview_parser(sub):
    look = sub.add_parser("preview", help="PNG frames and a GIF/MP4 of a finished run (matplotlib, headless), "
                                          "in OUTPUT_DIR/preview/")
    look.add_argument("directory", help="the run's output directory")
    look.add_argument("--color", default="speed", help="colour particles by speed (default) or density")
    look.add_argument("--axis", default="z", help="look along x, y or z (default z)")
    look.add_argument("--slice", type=float, dest="slice_at", metavar="VALUE",
                      help="show the slice axis = VALUE (one particle radius either side) instead of a projection")
    look.add_argument("--every", type=int, default=1, help="every k-th frame (default 1)")
    look.add_argument("--movie", default="gif", help="gif (default), mp4 (needs ffmpeg) or none")
    look.add_argument("--fps", type=float, default=10.0, help="movie frames per second (default 10)")


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    if args.command == "resume":
        return _resume(args)
    if args.command in ("surface", "preview"):
        return _post(args)
    if args.command == "sweep":
        return sweep_cli.main(args)
    if args.command == "import":
        return import_cli.main(args)
    overrides = list(args.set)
    try:
        if args.command == "validate":
            print(validate(args.scene, overrides))
            return 0
        if args.arch:
            overrides.append(f"simulation.arch={args.arch}")
        if args.end_time is not None and not (math.isfinite(args.end_time) and args.end_time > 0):
            raise ConfigError(args.scene, [("--end-time", f"must be a finite number of seconds > 0 (got "
                                                          f"{args.end_time}); or give --steps")])
        if args.steps is not None and args.steps <= 0:
            raise ConfigError(args.scene, [("--steps", f"must be > 0 (got {args.steps})")])
        scene = load_scene(args.scene, overrides)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    from taichi_tube.runner import run
    from taichi_tube.sim import SimulationError
    try:
        result = run(scene, out_dir=args.out, end_time=args.end_time, steps=args.steps,
                     progress=not args.no_progress, overwrite=args.overwrite)
    except ConfigError as err:              # found while building the solver (e.g. no fluid left)
        print(f"error: {err}", file=sys.stderr)
        return 2
    except SimulationError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    return 130 if result.status == "interrupted" else 0


def _resume(args) -> int:
    from taichi_tube.checkpoint import CheckpointError
    from taichi_tube.runner import resume
    from taichi_tube.sim import SimulationError
    if args.end_time is not None and not 0 < args.end_time < math.inf:
        print(f"error: --end-time: must be a finite number > 0 (got {args.end_time})", file=sys.stderr)
        return 2
    try:
        result = resume(args.directory, end_time=args.end_time, progress=not args.no_progress)
    except (ConfigError, CheckpointError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except SimulationError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    return 130 if result.status == "interrupted" else 0


def _post(args) -> int:
    """``surface`` and ``preview``: passes over a finished run's folder."""
    from taichi_tube.post.preview import PreviewError, preview
    from taichi_tube.post.surface import SurfaceError, reconstruct_output
    try:
        if args.command == "surface":
            keys = ("every", "smoothing_length", "cube_size", "iso_surface_threshold", "smoothing_iterations",
                    "clamp_to_tank")
            reconstruct_output(args.directory, {k: getattr(args, k) for k in keys})
        else:
            preview(args.directory, args.color, args.axis, args.slice_at, args.every, args.movie, args.fps)
    except (SurfaceError, PreviewError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""``taichi-tube sweep SWEEP.yaml``: the command over sweep/engine.py."""
import sys
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser("sweep", help="run a sweep file's runs on Dask (a local cluster by default): a folder per run, "
                                     "summary.csv and summary.png; rerun to resume")
    p.add_argument("sweep", help="sweep YAML file (taichi_tube/sweep/spec.py)")
    p.add_argument("--scheduler", metavar="ADDRESS",
                   help="a running Dask scheduler, e.g. tcp://10.0.0.5:8786 (default: a local cluster)")
    p.add_argument("--workers", type=int, help="local cluster: worker processes (default: one per core)")
    p.add_argument("--out", help="the sweep's folder (default: its directory: or outputs/sweeps/<name>)")
    p.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE",
                   help="override a scene value in every run (repeatable)")
    p.add_argument("--fresh", action="store_true", help="run every run again, also those finished before")


def main(args) -> int:
    """0: every run completed; 1: some failed (all recorded); 2: a bad sweep file; 130: interrupted."""
    from taichi_tube.config import ConfigError
    from taichi_tube.sweep.engine import run_sweep
    from taichi_tube.sweep.spec import load_sweep
    if args.workers is not None and args.workers < 1:
        print(f"error: --workers: must be >= 1 (got {args.workers})", file=sys.stderr)
        return 2
    try:
        sweep = load_sweep(args.sweep)
        if args.out:
            sweep = sweep.model_copy(update={"directory": Path(args.out)})
        sweep.run_specs(args.set)
    except (ConfigError, ValueError) as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    outcome = run_sweep(sweep, args.set, scheduler=args.scheduler, workers=args.workers, fresh=args.fresh)
    if outcome.status == "interrupted":
        return 130
    return 1 if outcome.failed else 0

"""Which SPlisHSPlasH scenes convert, validate and run: `taichi-tube import` over a folder of scenes (default: the
pysplishsplash wheel's bin/data/Scenes), each valid one run for a few steps by `taichi-tube run` in its own process,
and, with --reference, SPlisHSPlasH's own run of the same JSON (tools/splishsplash.py run_scene) beside it.

    python tools/import_table.py [--scenes DIR] [--only DamBreakModel ...] [--steps 3] [--timeout 300]
                                 [--no-run] [--reference] [--out outputs/import_table]

Writes OUT/yaml/<scene>.yaml, OUT/runs/<scene>/ and OUT/import_table.csv, and prints the table (markdown): converted
(or why not), keys not carried over, valid (or the first problem), fluid particles (ours / SPlisHSPlasH's), boundary
method, our run's status and ms/step over its steps (the first step loads or compiles the kernels: read it as a
smoke test, not a benchmark), SPlisHSPlasH's ms/step.
"""
import argparse
import csv
import importlib.util
import json
import pathlib
import subprocess
import sys
import sysconfig
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parents[1]))

from taichi_tube.config import ConfigError, load_scene  # noqa: E402
from taichi_tube.io.splishsplash_scene import SceneImportError, convert  # noqa: E402

COLUMNS = ["scene", "converted", "not_carried", "valid", "particles", "sps_particles", "method", "run", "ms_per_step",
           "sps_ms_per_step", "note"]


def _splishsplash():
    spec = importlib.util.spec_from_file_location("splishsplash", pathlib.Path(__file__).with_name("splishsplash.py"))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def absolute_files(doc: dict, base: pathlib.Path) -> dict:
    """The scene with its geometryFile / particleFile paths made absolute (run_scene runs it from a temp folder)."""
    for section in ("RigidBodies", "FluidModels"):
        for item in doc.get(section, []):
            for key in ("geometryFile", "particleFile"):
                if key in item:
                    item[key] = str((base / item[key]).resolve())
    return doc


def ours(yaml_path, out, steps, timeout) -> tuple[str, float | None]:
    """(status, ms per step) of `taichi-tube run` for ``steps`` steps in a child process."""
    cmd = [sys.executable, "-m", "taichi_tube", "run", str(yaml_path), "--steps", str(steps), "--no-progress",
           "--overwrite", "--out", str(out)]
    try:
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return f"timeout {timeout:.0f} s", None
    manifest = out / "manifest.json"
    if done.returncode != 0 or not manifest.is_file():
        last = (done.stderr.strip().splitlines() or ["?"])[-1]
        return f"failed: {last[:120]}", None
    summary = json.loads(manifest.read_text())["config"]["summary"]
    return summary["status"], summary["ms_per_step"]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenes", default=str(pathlib.Path(sysconfig.get_path("scripts")) / "data" / "Scenes"))
    ap.add_argument("--only", nargs="+", help="scene stems to run (all convert and validate)")
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--timeout", type=float, default=300.0, help="seconds per run of ours")
    ap.add_argument("--no-run", action="store_true", help="convert and validate only")
    ap.add_argument("--reference", action="store_true", help="also run SPlisHSPlasH on the run scenes")
    ap.add_argument("--out", default="outputs/import_table")
    args = ap.parse_args(argv)
    out = pathlib.Path(args.out)
    (out / "yaml").mkdir(parents=True, exist_ok=True)
    sps = _splishsplash() if args.reference else None
    rows = []
    for path in sorted(pathlib.Path(args.scenes).glob("*.json")):
        row = {"scene": path.stem}
        rows.append(row)
        target = out / "yaml" / f"{path.stem}.yaml"
        try:
            imported = convert(path, target)
        except SceneImportError as err:
            row.update(converted="no", note=str(err).split(": ", 1)[-1])
            continue
        target.write_text(imported.yaml_text(path.name))
        row.update(converted="yes", not_carried=len(imported.not_carried))
        try:
            scene = load_scene(target)
        except ConfigError as err:
            row.update(valid="no", note=err.problems[0][0] + ": " + err.problems[0][1][:120])
            continue
        row.update(valid="yes", particles=scene.n_fluid_particles(), method=scene.boundary.method)
        if args.no_run or (args.only and path.stem not in args.only):
            continue
        start = time.perf_counter()
        row["run"], row["ms_per_step"] = ours(target, out / "runs" / path.stem, args.steps, args.timeout)
        print(f"{path.stem}: {row['run']} in {time.perf_counter() - start:.0f} s", flush=True)
        if sps is not None:
            try:
                ref = sps.run_scene(absolute_files(json.loads(path.read_text()), path.parent), args.steps,
                                    timeout=args.timeout)
                row.update(sps_particles=ref["n_fluid_particles"], sps_ms_per_step=ref["ms_per_step"])
            except Exception as err:            # its crash or timeout is a cell of the table, not the end of it
                row["note"] = f"SPlisHSPlasH: {str(err).splitlines()[0][:100]}"
    with open(out / "import_table.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    print("| " + " | ".join(COLUMNS) + " |\n|" + "---|" * len(COLUMNS))
    for row in rows:
        print("| " + " | ".join(f"{row[c]:.1f}" if isinstance(row.get(c), float) else str(row.get(c, ""))
                                for c in COLUMNS) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())

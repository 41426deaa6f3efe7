"""Mutation runs: do the tests see a wrong boundary model? (issue 7)

    python tools/mutations.py [--tests tests/test_boundary_physics.py tests/test_simulation.py]
                              [--only NAME ...] [--wall-offset W] [--keep]

For the unmutated tree and then for each mutation: the working tree (tracked and untracked files
that git does not ignore, uncommitted edits included) is copied to a temporary folder, the
mutation's text patches are applied to the package source there, and the tests run with pytest in
a subprocess from that folder (so it imports the copy). One run at a time. At the end, a table
test x (baseline, mutation) -> passed / FAILED / ERROR / skipped, and a line per mutation saying
which tests turned red. A patch whose text is no longer found exactly once stops the tool: update
the mutation here when the source it patches changes.

--wall-offset W patches the default of boundary.wall_offset in every copy, the baseline included
(the buoyancy study's candidate values); the tests' scenes do not set it.
Mutated kernels compile afresh (the offline cache keys on the kernel source): a few minutes each.
"""
import argparse
import os
import pathlib
import shutil
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass

ROOT = pathlib.Path(__file__).resolve().parents[1]
DEFAULT_TESTS = ["tests/test_boundary_physics.py", "tests/test_simulation.py"]
TUBE_MAPS = "taichi_tube/boundary/tube_maps.py"
BASE = "taichi_tube/boundary/base.py"
SCHEMA = "taichi_tube/config/schema.py"
WALL_OFFSET_FIELD = "wall_offset: float = Field("     # followed by the default, then ", ge=0, le=2)"


@dataclass(frozen=True)
class Patch:
    path: str
    old: str
    new: str


@dataclass(frozen=True)
class Mutation:
    name: str
    what: str
    patches: tuple


MUTATIONS = [
    Mutation("rho_B x1.3", "every piece's rho_B and gradient and every junction correction scaled by 1.3 "
                           "(the model itself: the solids' contacts scaled alike)", (
        Patch(TUBE_MAPS, "value, slope = self.evaluate(s.phi, H, K, self.h)\n",
              "value, slope = self.evaluate(s.phi, H, K, self.h)\n"
              "                value, slope = 1.3 * value, 1.3 * slope\n"),
        Patch(TUBE_MAPS, "g_k, g_l = -dc_dk * n_k, -dc_dl * n_l\n",
              "c, dc_dk, dc_dl = 1.3 * c, 1.3 * dc_dk, 1.3 * dc_dl\n"
              "                    g_k, g_l = -dc_dk * n_k, -dc_dl * n_l\n"),
        Patch(TUBE_MAPS, "f_k, f_l, f_q = w * dd_dk * n_k, w * dd_dl * n_l, w * dd_dq * n_q\n",
              "w = 1.3 * w\n"
              "                            f_k, f_l, f_q = w * dd_dk * n_k, w * dd_dl * n_l, w * dd_dq * n_q\n"),
    )),
    Mutation("rho_B x1.3 at _finish", "rho_B and grad rho_B scaled by 1.3 where _finish stores them "
                                      "(the fluid's side only: the contacts keep the unscaled shares)", (
        Patch(TUBE_MAPS, "self._finish(i, rho_b, grad, vb_dot_grad)",
              "self._finish(i, 1.3 * rho_b, 1.3 * grad, vb_dot_grad)"),
    )),
    Mutation("no junction correction", "the junction correction of summed pieces (tank faces, solids) removed", (
        Patch(TUBE_MAPS, "        if self.has_junctions:\n            self._update_junctions()",
              "        if False:\n            self._update_junctions()"),
    )),
    Mutation("one solid per particle", "all of a particle's contacts given to its first contact's solid "
                                       "(the old 'strongest solid' rule)", (
        Patch(BASE, "self.contact_solid[i, k] = solid\n",
              "self.contact_solid[i, k] = ti.select(k == 0, solid, self.contact_solid[i, 0])\n"),
    )),
]


def wall_offset_patch(value: float) -> Patch:
    """The patch setting boundary.wall_offset's default in config/schema.py to ``value``."""
    line = next((line for line in (ROOT / SCHEMA).read_text().splitlines() if WALL_OFFSET_FIELD in line), None)
    if line is None:
        sys.exit(f"mutations: --wall-offset: no line with {WALL_OFFSET_FIELD!r} in {SCHEMA}; update WALL_OFFSET_FIELD")
    head, rest = line.split(WALL_OFFSET_FIELD, 1)
    return Patch(SCHEMA, line, f"{head}{WALL_OFFSET_FIELD}{value!r}, {rest.split(',', 1)[1].lstrip()}")


def copy_tree(dest: pathlib.Path) -> None:
    """The working tree's tracked and untracked-but-not-ignored files, copied under dest."""
    listed = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=ROOT,
                            check=True, capture_output=True).stdout.decode().split("\0")
    for rel in filter(None, listed):
        src = ROOT / rel
        if src.is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)


def apply(patch: Patch, tree: pathlib.Path, label: str) -> None:
    path = tree / patch.path
    text = path.read_text()
    found = text.count(patch.old)
    if found != 1:
        sys.exit(f"mutations: {label}: the text to patch occurs {found} times in {patch.path} (expected once): "
                 f"{patch.old.strip()!r}; update this mutation in tools/mutations.py")
    path.write_text(text.replace(patch.old, patch.new))


def run_tests(tree: pathlib.Path, tests: list[str], label: str) -> dict[str, str]:
    """pytest in a subprocess from ``tree``: {test id: passed / FAILED / ERROR / skipped}; prints
    each test that did not pass with the first line of its message."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tree), os.environ.get("PYTHONPATH", "")]),
               PYTHONDONTWRITEBYTECODE="1")
    where = subprocess.run([sys.executable, "-c", "import taichi_tube; print(taichi_tube.__file__)"], cwd=tree,
                           env=env, check=True, capture_output=True, text=True).stdout.strip()
    if not pathlib.Path(where).resolve().is_relative_to(tree.resolve()):
        sys.exit(f"mutations: the copy imports taichi_tube from {where}, not from {tree}")
    report = tree / "junit.xml"
    start = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", f"--junitxml={report}",
                           *tests], cwd=tree, env=env, capture_output=True, text=True)
    print(f"  {label}: pytest exit {proc.returncode} in {time.perf_counter() - start:.0f} s", flush=True)
    if not report.exists():
        sys.exit(f"mutations: {label}: pytest wrote no report:\n{proc.stdout[-3000:]}\n{proc.stderr[-3000:]}")
    results = {}
    for case in ET.parse(report).getroot().iter("testcase"):
        name = f"{case.get('classname').rsplit('.', 1)[-1]}::{case.get('name')}"
        tags = {child.tag: child for child in case}
        results[name] = ("FAILED" if "failure" in tags else "ERROR" if "error" in tags
                         else "skipped" if "skipped" in tags else "passed")
        if results[name] in ("FAILED", "ERROR"):
            message = (tags.get("failure", tags.get("error")).get("message") or "").splitlines()
            print(f"    {results[name]} {name}: {message[0][:200] if message else ''}", flush=True)
    return results


def table(columns: dict[str, dict[str, str]]) -> str:
    tests = list(dict.fromkeys(t for results in columns.values() for t in results))
    width = max(len(t) for t in tests)
    heads = list(columns)
    cell = [max(len(h), 7) for h in heads]
    lines = [f"{'test':<{width}}  " + "  ".join(f"{h:<{c}}" for h, c in zip(heads, cell))]
    for t in tests:
        lines.append(f"{t:<{width}}  " + "  ".join(f"{columns[h].get(t, '-'):<{c}}" for h, c in zip(heads, cell)))
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tests", nargs="+", default=DEFAULT_TESTS)
    ap.add_argument("--only", nargs="*", metavar="NAME",
                    help="run only these mutations (names as in the table; none: the baseline only)")
    ap.add_argument("--wall-offset", type=float, help="default of boundary.wall_offset in every copy")
    ap.add_argument("--keep", action="store_true", help="keep the temporary copies (their paths are printed)")
    args = ap.parse_args(argv)
    chosen = [m for m in MUTATIONS if args.only is None or m.name in args.only]
    unknown = set(args.only or []) - {m.name for m in MUTATIONS}
    if unknown:
        sys.exit(f"mutations: --only: unknown {sorted(unknown)}; known: {[m.name for m in MUTATIONS]}")
    common = () if args.wall_offset is None else (wall_offset_patch(args.wall_offset),)
    print(f"tests: {' '.join(args.tests)}" + ("" if args.wall_offset is None
                                             else f"; boundary.wall_offset default {args.wall_offset} in every run"))
    for m in chosen:
        print(f"  {m.name}: {m.what}")
    columns = {}
    for label, patches in [("baseline", ())] + [(m.name, m.patches) for m in chosen]:
        tree = pathlib.Path(tempfile.mkdtemp(prefix="mutation-"))
        try:
            copy_tree(tree)
            for patch in common + patches:
                apply(patch, tree, label)
            columns[label] = run_tests(tree, args.tests, label)
        finally:
            if args.keep:
                print(f"  {label}: kept {tree}")
            else:
                shutil.rmtree(tree, ignore_errors=True)
    print()
    print(table(columns))
    print()
    base = columns["baseline"]
    for m in chosen:
        red = [t for t, status in columns[m.name].items() if status != "passed" and base.get(t) == "passed"]
        print(f"{m.name}: {len(red)} test(s) turned red" + (f": {', '.join(red)}" if red else " (NOT SEEN)"))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""``taichi-tube import scene.json [-o scene.yaml]``: a SPlisHSPlasH scene as ours (io/splishsplash_scene.py),
written, then validated."""
import sys
from pathlib import Path


def add_parser(sub) -> None:
    p = sub.add_parser("import", help="convert a SPlisHSPlasH scene (JSON) to a taichi_tube scene (YAML), listing "
                                      "what is not carried over")
    p.add_argument("scene", help="SPlisHSPlasH scene file (.json)")
    p.add_argument("-o", "--output", help="the YAML to write (default: <scene stem>.yaml in the working directory)")


def main(args) -> int:
    """0: written and valid; 1: written, but it does not validate (the error names the key); 2: not converted."""
    from taichi_tube.config import ConfigError, load_scene
    from taichi_tube.io.splishsplash_scene import SceneImportError, convert
    target = Path(args.output or Path(args.scene).with_suffix(".yaml").name)
    try:
        imported = convert(args.scene, target)
    except SceneImportError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(imported.yaml_text(Path(args.scene).name), encoding="utf-8")
    for line in imported.not_carried:
        print(f"not carried over: {line}")
    try:
        scene = load_scene(target)
    except ConfigError as err:
        print(f"wrote {target}, which does not validate:\n{err}", file=sys.stderr)
        return 1
    print(f"wrote {target}: {scene.n_fluid_particles()} fluid particles, {len(scene.solids)} solids, boundary "
          f"{scene.boundary.method}; {len(imported.not_carried)} keys not carried over")
    return 0

"""Regenerate the bundled reference grasp sets (deterministic).

    .venv/bin/python assets/grasps/generate.py            # both sets
    .venv/bin/python assets/grasps/generate.py --only mug # one object (into the cache)

Writes three sets:

- ``default.npz``: every bundled object, candidates kept only if the scripted lift in
  ``MANOLiftEnv`` holds them (``physics_check="lift"``): good reference grasps, for the demo
  and for checking that scoring tells good from broken grasps (the held-out objects' grasps
  here come from other seeds than ``heldout.npz``'s, so the two sets share no grasp);
- ``train.npz``: the training objects again (other seeds), with the geometric checks only
  (``physics_check="none"``: penetration, fingers in contact, the wrench test), as a
  generator would hand them over, not selected by any simulation: what the PPO policies
  train on;
- ``heldout.npz``: objects the policies never train on, selected like ``train.npz``, so
  the scripted controller and the policies are compared on grasps neither chose. (The
  static hold test, ``physics_check="hold"``, was tried for these two sets: it kept no
  ball grasp in 384 candidates.)

Each object's grasps come from
:func:`semgrasp_env.synthesis.synthesize` with a seed derived from the object's name, and
carry their CapGrasp-style instruction text. Per-object results are cached under
``cache_dir("grasp-generation")`` (keyed by object, seed, count, settings and a hash of the
synthesis code), so an interrupted run resumes where it stopped.

Split (written down here and in the README): held-out objects are three shapes unlike the
training ones — ``bowl`` (a wide open dish), ``hammer`` (a long tool with a heavy head) and
``pitcher`` (a large jug with a handle and a spout); the policies train on the other nine.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
import zlib
from dataclasses import asdict
from pathlib import Path

HERE = Path(__file__).resolve().parent

#: Objects the policies train on (the default set) and the held-out objects.
TRAIN_OBJECTS = ("ball", "bottle", "box", "can", "cup", "knife", "mug", "pen", "spatula")
HELDOUT_OBJECTS = ("bowl", "hammer", "pitcher")
#: Grasps per object.
GRASPS_PER_OBJECT = 6
#: Rounds of candidates before an object is given up.
MAX_ROUNDS = 12


#: Each set: its groups of (objects, seed salt), grasps per object, physics filter.
SETS = {
    "default": (((TRAIN_OBJECTS, ""), (HELDOUT_OBJECTS, "/default")), GRASPS_PER_OBJECT, "lift"),
    "train": (((TRAIN_OBJECTS, "/train"),), 8, "none"),
    "heldout": (((HELDOUT_OBJECTS, ""),), GRASPS_PER_OBJECT, "none"),
}


def seed_for(name: str) -> int:
    """The object's seed: a stable hash of its name (plus a set's salt)."""
    return zlib.crc32(name.encode("utf-8")) % 100_000


def code_version() -> str:
    """Hash of the source the grasps depend on (the synthesis package, the MANO-like hand,
    the lift environments and their controller): any change invalidates the cache."""
    import semgrasp_env

    root = Path(semgrasp_env.__file__).parent
    digest = hashlib.sha256()
    for folder in ("synthesis", "mano", "envs"):
        for path in sorted((root / folder).glob("*.py")):
            digest.update(path.read_bytes())
    digest.update((root / "controllers.py").read_bytes())
    return digest.hexdigest()[:16]


def _cache_file(name: str, n: int, config, salt: str = "") -> Path:
    from semgrasp_env.paths import cache_dir

    key = json.dumps(
        [name, seed_for(name + salt), n, asdict(config), code_version()],
        sort_keys=True,
        default=str,
    )
    digest = hashlib.sha256(key.encode()).hexdigest()[:16]
    return cache_dir("grasp-generation") / f"{name}-{digest}.json"


def object_grasps(name: str, n: int, config, salt: str = ""):
    """Synthesise (or read from the cache) ``n`` grasps of one object; ``salt`` changes
    the seed and the ids (``mug-000`` for the default set, ``mug-train-000`` for train,
    ``bowl-default-000`` for a held-out object in the default set)."""
    from semgrasp_env.grasp_io import load_grasps, save_grasps
    from semgrasp_env.synthesis import synthesize

    cache = _cache_file(name, n, config, salt)
    if cache.is_file():
        return load_grasps(cache), None
    prefix = name + salt.replace("/", "-")
    result = synthesize(name, n, seed=seed_for(name + salt), config=config, progress=True,
                        id_prefix=prefix)  # fmt: skip
    save_grasps(cache, result.grasps)
    return result.grasps, result


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="*", default=None, help="objects to (re)generate")
    parser.add_argument("--n", type=int, default=None, help="grasps per object (default: per set)")
    parser.add_argument(
        "--sets", nargs="*", default=None, help=f"sets to write ({', '.join(SETS)})"
    )
    args = parser.parse_args(argv)

    from semgrasp_env.grasp_io import save_grasps
    from semgrasp_env.synthesis import SynthesisConfig

    failed = []
    for set_name, (groups, per_object, physics_check) in SETS.items():
        if args.sets and set_name not in args.sets:
            continue
        config = SynthesisConfig(max_rounds=MAX_ROUNDS, physics_check=physics_check)
        grasps = []
        for name, salt in ((name, salt) for names, salt in groups for name in names):
            if args.only is not None and name not in args.only:
                continue
            start = time.perf_counter()
            try:
                got, result = object_grasps(name, args.n or per_object, config, salt)
            except Exception as exc:  # report every object, then fail
                failed.append(name)
                print(f"{name}: FAILED: {exc}", file=sys.stderr)
                continue
            grasps.extend(got)
            if result is None:
                print(f"{name}: {len(got)} grasps (cached)")
            else:
                print(
                    f"{name}: {len(got)} grasps, {result.accepted}/{result.candidates} "
                    f"candidates passed, {time.perf_counter() - start:.0f} s"
                )
        if args.only is None and not failed:
            path = save_grasps(HERE / f"{set_name}.npz", grasps)
            print(f"wrote {len(grasps)} grasps to {path}")
    if failed:
        print(f"failed objects: {', '.join(failed)}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())

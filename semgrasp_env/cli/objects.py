"""``semgrasp-env objects list|add|refresh|remove``: the bundled objects and the user registry."""

from __future__ import annotations

import argparse

from semgrasp_env.cli._common import add_no_progress, handler

__all__ = ["register"]


def register(subparsers) -> None:
    """Add the ``objects`` subcommand."""
    parser = subparsers.add_parser(
        "objects",
        help="list the bundled and registered objects, register a mesh or remove one",
        description=(
            "Objects grasps can name: bundled ones and meshes you registered. A registered "
            "mesh is validated, scaled to metres, decomposed into convex hulls (CoACD, cached) "
            "and stored in the user data folder ($SEMGRASP_ENV_DATA, else the XDG data dir)."
        ),
    )
    parser.set_defaults(run=lambda args: _usage(parser))
    sub = parser.add_subparsers(dest="action", metavar="ACTION")

    listing = sub.add_parser("list", help="list bundled and registered objects")
    listing.add_argument("--json", action="store_true", help="print JSON instead of a table")
    listing.set_defaults(run=_list)

    add = sub.add_parser(
        "add",
        help="register a mesh file under a name",
        description="Register MESH (OBJ/STL/PLY/GLB/GLTF/OFF) so grasp files can name it.",
    )
    add.add_argument("mesh", metavar="MESH", help="mesh file")
    add.add_argument("--name", required=True, help="name to register (e.g. my_mug)")
    add.add_argument(
        "--scale",
        type=float,
        default=1.0,
        help="file units -> metres (0.001 for millimetres; default 1)",
    )
    add.add_argument("--mass", type=float, default=None, help="mass in kg (default 0.3)")
    add.add_argument("--category", default="object", help="category label (default: object)")
    add.add_argument(
        "--threshold",
        type=float,
        default=None,
        help="CoACD concavity threshold (default: the package default)",
    )
    add.add_argument("--force", action="store_true", help="replace an object of that name")
    add_no_progress(add)
    add.set_defaults(run=handler(_add, add))

    refresh = sub.add_parser(
        "refresh",
        help="re-decompose registered objects whose hulls are stale",
        description=(
            "Rewrite the convex hulls of registered objects made under other CoACD "
            "parameters than this version's (e.g. the earlier 64-hull cap): until then "
            "every fresh hull cache decomposes them again when they load. Objects whose "
            "hulls are current are left as they are."
        ),
    )
    refresh.add_argument(
        "names", nargs="*", metavar="NAME", help="registered object names (default: all)"
    )
    add_no_progress(refresh)
    refresh.set_defaults(run=handler(_refresh, refresh))

    remove = sub.add_parser(
        "remove",
        help="remove registered objects",
        description=(
            "Remove registered objects from the user data folder (their stored mesh, hulls "
            "and metadata; the mesh file they were made from is not touched). Bundled "
            "objects cannot be removed. Grasp files that name a removed object are rejected "
            "until it is registered again."
        ),
    )
    remove.add_argument("names", nargs="+", metavar="NAME", help="registered object name")
    remove.set_defaults(run=handler(_remove, remove))


def _usage(parser: argparse.ArgumentParser) -> int:
    parser.print_help()
    return 2


def _list(args: argparse.Namespace) -> int:
    import json

    from semgrasp_env.objects import object_info, object_names

    rows = []
    for name in object_names():
        info = object_info(name)
        rows.append({
            "name": name,
            "origin": info["origin"],
            "category": info.get("category", "object"),
            "mass": info.get("mass", 0.3),
            "parts": sorted(info.get("parts") or {}),
            "hulls": (info.get("hulls") or {}).get("count"),
            "description": info.get("description") or info.get("source", ""),
        })  # fmt: skip
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"{'name':<14} {'origin':<10} {'category':<9} {'mass kg':>7} {'hulls':>5}  parts")
    for r in rows:
        hulls = "-" if r["hulls"] is None else str(r["hulls"])
        print(f"{r['name']:<14} {r['origin']:<10} {r['category']:<9} {r['mass']:>7.3f} "
              f"{hulls:>5}  {','.join(r['parts']) or '-'}")  # fmt: skip
    return 0


def _add(args: argparse.Namespace) -> int:
    from semgrasp_env.objects import DecompositionConfig, register_object

    config = DecompositionConfig() if args.threshold is None else DecompositionConfig(
        threshold=args.threshold
    )  # fmt: skip
    asset = register_object(
        args.mesh, args.name, scale=args.scale, mass=args.mass, category=args.category,
        overwrite=args.force, decomposition=config, progress=not args.no_progress,
    )  # fmt: skip
    ext = asset.mesh.extents * 1000
    print(f"registered {asset.name!r}: {len(asset.mesh.faces)} faces, "
          f"{ext[0]:.0f} x {ext[1]:.0f} x {ext[2]:.0f} mm, {asset.mass:g} kg, "
          f"{len(asset.hulls)} convex hulls")  # fmt: skip
    for repair in asset.metadata.get("source_repairs", []):
        print(f"  repaired: {repair}")
    return 0


def _refresh(args: argparse.Namespace) -> int:
    from semgrasp_env.errors import AssetError
    from semgrasp_env.objects import refresh_object
    from semgrasp_env.objects.registry import bundled_names, object_info, registered_names

    names = list(dict.fromkeys(args.names)) or registered_names()
    for name in names:  # all checked first: a bad name refreshes nothing
        if name in bundled_names():
            raise AssetError(f"{name!r} is a bundled object; only registered objects can be "
                             "refreshed (bundled hulls ship with the package)")  # fmt: skip
        object_info(name)
    if not names:
        print("no registered objects")
    for name in names:
        if refresh_object(name, progress=not args.no_progress):
            count = object_info(name)["hulls"]["count"]
            print(f"refreshed {name!r}: {count} convex hulls")
        else:
            print(f"{name!r}: hulls current")
    return 0


def _remove(args: argparse.Namespace) -> int:
    import difflib
    import shutil
    from pathlib import Path

    from semgrasp_env.errors import AssetError
    from semgrasp_env.objects import object_info
    from semgrasp_env.objects.registry import bundled_names, registered_names
    from semgrasp_env.paths import data_dir

    root = data_dir("objects").resolve()
    registered = registered_names()
    folders = []
    for name in dict.fromkeys(args.names):  # all checked first: nothing removed on an error
        if name in bundled_names():
            raise AssetError(f"{name!r} is a bundled object; only registered objects can be "
                             "removed")  # fmt: skip
        if name not in registered:
            close = difflib.get_close_matches(name, registered, n=3)
            hint = f" (did you mean {', '.join(close)}?)" if close else ""
            raise AssetError(f"no registered object {name!r}{hint}; registered: "
                             f"{', '.join(registered) or 'none'}")  # fmt: skip
        info = object_info(name)
        folder = Path(info["folder"]).resolve()
        if folder.parent != root or folder.name != name:
            raise AssetError(f"{name!r}: its folder {folder} is not in the registry {root}; "
                             "nothing removed")  # fmt: skip
        folders.append((name, folder, info.get("source")))
    for name, folder, source in folders:
        shutil.rmtree(folder)
        made = f" (made from {source})" if source else ""
        print(f"removed {name!r}{made}")
    return 0

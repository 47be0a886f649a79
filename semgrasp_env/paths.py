"""Where semgrasp-env finds its bundled assets and keeps caches and user data.

- Assets: ``assets/`` at the repository root (editable install) or
  ``semgrasp_env/assets`` inside an installed wheel.
- Bundled grasp sets: by name (``default``, ``train``, ``heldout``) through
  :func:`grasp_file`, which every command and loader that takes a grasp file should use.
- Cache (convex hulls, retargeted grasps): ``$SEMGRASP_ENV_CACHE``, else
  ``$XDG_CACHE_HOME/semgrasp-env``, else ``~/.cache/semgrasp-env``.
- User data (registered objects): ``$SEMGRASP_ENV_DATA``, else
  ``$XDG_DATA_HOME/semgrasp-env``, else ``~/.local/share/semgrasp-env``.
"""

from __future__ import annotations

import difflib
import os
from pathlib import Path

from semgrasp_env.errors import AssetError, GraspFileError

__all__ = [
    "BUNDLED_GRASP_SETS",
    "asset_path",
    "assets_dir",
    "cache_dir",
    "data_dir",
    "grasp_file",
]

#: Names of the bundled grasp sets (``assets/grasps/<name>.npz``), what each holds.
BUNDLED_GRASP_SETS = {
    "default": "72 grasps of the 12 bundled objects that the scripted lift holds (the demo's)",
    "train": "72 grasps of 9 training objects, geometric checks only (what policies train on)",
    "heldout": "18 grasps of bowl, hammer and pitcher, never trained on, geometric checks only",
}

_MARKER = "ASSETS.md"


def assets_dir() -> Path:
    """Return the folder of bundled assets.

    Raises:
        AssetError: If neither the wheel layout nor the source layout has them.
    """
    here = Path(__file__).resolve().parent
    for candidate in (here / "assets", here.parent / "assets"):
        if (candidate / _MARKER).is_file():
            return candidate
    raise AssetError(
        f"bundled assets not found next to {here}; reinstall semgrasp-env "
        "(pip install semgrasp-env, or pip install -e . from a full clone)"
    )


def asset_path(*parts: str) -> Path:
    """Return the path of a bundled asset, e.g. ``asset_path("grasps", "default.npz")``.

    Raises:
        AssetError: If the asset does not exist.
    """
    path = assets_dir().joinpath(*parts)
    if not path.exists():
        raise AssetError(f"bundled asset {'/'.join(parts)!r} is missing from {assets_dir()}")
    return path


def grasp_file(name_or_path: str | os.PathLike) -> Path:
    """Resolve a grasp-file argument: a bundled set's name or the path of a grasp file.

    Use it wherever a user names a grasp file (every CLI command does), so that
    ``semgrasp-env score heldout`` works after any install, editable or not.

    Args:
        name_or_path: ``"default"``, ``"train"`` or ``"heldout"`` (also with ``.npz``), or
            the path of a ``.npz``/``.json``/``.jsonl`` file. An existing file of that name
            wins over a bundled set.

    Returns:
        The path of the file (bundled sets: inside the installed package's assets).

    Raises:
        GraspFileError: Neither an existing file nor a bundled set; the message lists the
            bundled names.

    Example:
        >>> grasp_file("heldout").name
        'heldout.npz'
    """
    path = Path(os.fspath(name_or_path)).expanduser()
    if path.is_file():
        return path
    text = os.fspath(name_or_path)
    name = text[: -len(".npz")] if text.endswith(".npz") else text
    if name in BUNDLED_GRASP_SETS:
        return asset_path("grasps", f"{name}.npz")
    names = ", ".join(BUNDLED_GRASP_SETS)
    if path.exists():
        raise GraspFileError(f"{text}: not a file; give a grasp file or a bundled set ({names})")
    stem = path.name.removesuffix(".npz")
    close = difflib.get_close_matches(stem, BUNDLED_GRASP_SETS, n=1)
    if stem in BUNDLED_GRASP_SETS:
        hint = f" For the bundled set write just {stem!r}."
    elif close and path.parent == Path("."):
        hint = f" Did you mean the bundled set {close[0]!r}?"
    else:
        hint = ""
    raise GraspFileError(
        f"{text}: no such grasp file, and not the name of a bundled grasp set.{hint} "
        f"Bundled sets: {names}; otherwise give the path of a .npz, .json or .jsonl file."
    )


def _user_dir(override: str, xdg: str, fallback: str) -> Path:
    if os.environ.get(override):
        path = Path(os.environ[override]).expanduser()
    elif os.environ.get(xdg):
        path = Path(os.environ[xdg]).expanduser() / "semgrasp-env"
    else:
        path = Path.home() / fallback / "semgrasp-env"
    path.mkdir(parents=True, exist_ok=True)
    return path


def cache_dir(*parts: str) -> Path:
    """Return (and create) a folder under the semgrasp-env cache directory."""
    path = _user_dir("SEMGRASP_ENV_CACHE", "XDG_CACHE_HOME", ".cache").joinpath(*parts)
    path.mkdir(parents=True, exist_ok=True)
    return path


def data_dir(*parts: str) -> Path:
    """Return (and create) a folder under the semgrasp-env user-data directory."""
    path = _user_dir("SEMGRASP_ENV_DATA", "XDG_DATA_HOME", ".local/share").joinpath(*parts)
    path.mkdir(parents=True, exist_ok=True)
    return path

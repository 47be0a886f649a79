"""Where semgrasp-env finds its bundled assets and keeps caches and user data.

- Assets: ``assets/`` at the repository root (editable install) or
  ``semgrasp_env/assets`` inside an installed wheel.
- Cache (convex hulls, retargeted grasps): ``$SEMGRASP_ENV_CACHE``, else
  ``$XDG_CACHE_HOME/semgrasp-env``, else ``~/.cache/semgrasp-env``.
- User data (registered objects): ``$SEMGRASP_ENV_DATA``, else
  ``$XDG_DATA_HOME/semgrasp-env``, else ``~/.local/share/semgrasp-env``.
"""

from __future__ import annotations

import os
from pathlib import Path

from semgrasp_env.errors import AssetError

__all__ = ["asset_path", "assets_dir", "cache_dir", "data_dir"]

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

"""MkDocs hooks: give mkdocstrings the package as it installs; add figures kept elsewhere.

``retarget/`` and ``policies/`` sit at the repository root but install as
``semgrasp_env.retarget`` and ``semgrasp_env.policies`` (setup.py's ``package_dir``), which
griffe cannot see in the source tree. Before the build, this lays out
``build/api-src/semgrasp_env``: a copy of the Python files of ``semgrasp_env/``, with
``retarget/`` and ``policies/`` inside it (griffe resolves symbolic links, so they would
not do); mkdocs.yml points the python handler there. It runs before every plugin's
``on_config`` (mkdocstrings drops search paths that do not exist yet, so on a fresh clone
it would otherwise read ``semgrasp_env/`` without the two packages).
"""

from __future__ import annotations

import shutil
from pathlib import Path

from mkdocs.plugins import event_priority

MOVED = {"retarget": "retarget", "policies": "policies"}


@event_priority(100)
def on_config(config, **kwargs):
    root = Path(config["config_file_path"]).resolve().parent
    tree = root / "build" / "api-src" / "semgrasp_env"
    if tree.parent.exists():
        shutil.rmtree(tree.parent)
    python_only = shutil.ignore_patterns("__pycache__", "*.pyc", "*.zip", "*.pkl", "*.npz")
    shutil.copytree(root / "semgrasp_env", tree, ignore=python_only)
    for name, folder in MOVED.items():
        shutil.copytree(root / folder, tree / name, ignore=python_only)
    return config


#: Figures that live beside the code that makes them: site path -> repository path.
FIGURES = {"figures/learning_curve.png": "policies/learning_curve.png"}


def on_files(files, config, **kwargs):
    """Add the figures of :data:`FIGURES` to the site (one copy in the repository)."""
    from mkdocs.structure.files import File

    root = Path(config["config_file_path"]).resolve().parent
    for dest, src in FIGURES.items():
        files.append(File.generated(config, dest, abs_src_path=str(root / src)))
    return files

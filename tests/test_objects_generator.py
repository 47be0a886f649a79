"""The bundled objects are what assets/objects/generate.py makes (deterministic, in sync)."""

from __future__ import annotations

import importlib.util
import json
import sys

import numpy as np
import pytest
from conftest import REPO

from semgrasp_env.objects import read_mesh


@pytest.fixture(scope="module")
def generator():
    name = "semgrasp_objects_generate"
    spec = importlib.util.spec_from_file_location(name, REPO / "assets/objects/generate.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module  # dataclasses look their module up there
    try:
        spec.loader.exec_module(module)
        yield module
    finally:
        sys.modules.pop(name, None)


def test_committed_meshes_match_the_generator(generator):
    from importlib.metadata import version

    # The committed meshes were made with the locked manifold3d; another release
    # triangulates differently (4.0.0: the mug has 912 faces instead of 1212).
    made_with = (REPO / "requirements/lock.txt").read_text().split("manifold3d==")[1].split()[0]
    installed = version("manifold3d")
    hint = (
        f"manifold3d {installed} is installed, the meshes were made with {made_with}: "
        "install the lock (make install) or regenerate with assets/objects/generate.py"
    )
    for obj in generator.OBJECTS:
        mesh, ranges = generator.build(obj)
        folder = REPO / "assets/objects" / obj.name
        committed = read_mesh(folder / "mesh.obj")
        meta = json.loads((folder / "meta.json").read_text())
        assert len(committed.faces) == len(mesh.faces), f"{obj.name}: {hint}"
        np.testing.assert_allclose(committed.bounds, mesh.bounds, atol=2e-6)
        np.testing.assert_allclose(committed.volume, mesh.volume, rtol=1e-4)
        assert meta["parts"] == (ranges if len(ranges) > 1 else {})
        assert meta["mass"] == obj.mass and meta["category"] == obj.category

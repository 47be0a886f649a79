"""Procedurally varied objects (semgrasp_env.objects.procedural)."""

from __future__ import annotations

import numpy as np
import pytest

from semgrasp_env.errors import AssetError
from semgrasp_env.objects import load_object, object_info
from semgrasp_env.objects.procedural import (
    FAMILIES,
    MASS_RANGE_KG,
    build_mesh,
    procedural_objects,
    register_procedural,
)


def test_families_cycle_and_a_seed_fixes_the_objects():
    objs = procedural_objects(14, seed=3)
    assert [o.family for o in objs] == [FAMILIES[i % 6] for i in range(14)]
    assert [o.name for o in objs[:2]] == ["proc_000_box", "proc_001_cylinder"]
    assert procedural_objects(14, seed=3) == objs
    assert procedural_objects(5, seed=3) == objs[:5]  # more objects leave the first alone
    assert procedural_objects(14, seed=4) != objs
    assert all(MASS_RANGE_KG[0] <= o.mass <= MASS_RANGE_KG[1] for o in objs)
    assert len({o.mass for o in objs}) == len(objs)


@pytest.mark.parametrize("family", FAMILIES)
def test_every_family_builds_a_closed_graspable_solid(family):
    objs = [o for o in procedural_objects(24, seed=0) if o.family == family]
    for obj in objs:
        mesh = build_mesh(obj)
        assert mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0
        np.testing.assert_allclose(mesh.bounds.sum(axis=0), 0.0, atol=1e-9)  # bbox centred
        extents = np.sort(mesh.extents)
        assert 0.02 <= extents[0] and extents[-1] <= 0.25, (obj.name, extents)
        if family == "box":
            np.testing.assert_allclose(mesh.extents, [obj.params[k] for k in "xyz"], atol=1e-6)
        if family == "bowl":  # hollow: much less than its hull
            assert mesh.volume < 0.6 * mesh.convex_hull.volume
        if family == "tool":  # lying flat, its length along x
            assert np.argmax(mesh.extents) == 0 and np.argmin(mesh.extents) == 2


def test_bad_counts_and_seeds_are_named():
    with pytest.raises(AssetError, match="integer >= 1"):
        procedural_objects(0)
    with pytest.raises(AssetError, match="seed"):
        procedural_objects(3, seed=-1)


def test_registering_twice_changes_nothing_the_second_time():
    objs = procedural_objects(2, seed=7, prefix="ptest")
    assert register_procedural(objs, progress=False) == [o.name for o in objs]
    assert register_procedural(objs, progress=False) == []
    for obj in objs:
        info = object_info(obj.name)
        assert info["category"] == f"procedural/{obj.family}"
        asset = load_object(obj.name)
        assert asset.mass == pytest.approx(obj.mass)
        assert len(asset.hulls) >= 1

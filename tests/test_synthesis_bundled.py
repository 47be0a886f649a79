"""The bundled reference grasp sets: contents, split, quality of a sample, lift check."""

from __future__ import annotations

import importlib.util
from collections import Counter

import pytest
from conftest import REPO

from semgrasp_env.envs.physics import PhysicsConfig
from semgrasp_env.grasp_io import load_grasps
from semgrasp_env.mano.pose import qpos
from semgrasp_env.paths import asset_path
from semgrasp_env.synthesis import analyze_contacts, load_target, perturb
from semgrasp_env.synthesis.lift_check import LiftCheck


def _generator():
    spec = importlib.util.spec_from_file_location("generate", REPO / "assets/grasps/generate.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def sets():
    return {
        name: load_grasps(asset_path("grasps", f"{name}.npz"))
        for name in ("default", "train", "heldout")
    }


def test_sets_hold_the_split_the_generator_writes_down(sets):
    gen = _generator()
    default = Counter(g.object for g in sets["default"])
    train = Counter(g.object for g in sets["train"])
    heldout = Counter(g.object for g in sets["heldout"])
    assert set(train) == set(gen.TRAIN_OBJECTS)
    assert set(heldout) == set(gen.HELDOUT_OBJECTS)
    assert not set(train) & set(heldout)  # the policies never train on a held-out object
    # The default set covers every bundled object, with grasps of its own (other seeds).
    assert set(default) == set(gen.TRAIN_OBJECTS) | set(gen.HELDOUT_OBJECTS)
    bundled = {p.parent.name for p in asset_path("objects").glob("*/meta.json")}
    assert set(default) == bundled
    assert len(sets["default"]) >= 50 and min(default.values()) >= 5
    assert min(heldout.values()) >= 5 and min(train.values()) >= 5
    everything = sets["default"] + sets["train"] + sets["heldout"]
    assert len({g.id for g in everything}) == len(everything)
    for g in everything:
        assert g.form == "mano" and g.text and g.text.split()[0] in ("pinch", "hold", "grasp",
                                                                      "hook")  # fmt: skip
        assert not qpos(g.global_orient, g.transl, g.hand_pose, return_residual=True).clipped


@pytest.mark.parametrize("name", ["can", "mug"])
def test_sampled_grasps_touch_and_lift_and_offsets_fail(sets, name):
    grasps = [g for g in sets["default"] if g.object == name][:2]
    target = load_target(name)
    for g in grasps:
        a = analyze_contacts(target, g.global_orient, g.transl, g.hand_pose)
        assert a.penetration_m <= 0.005
        assert len(a.fingers_in_contact) >= 3 and "thumb" in a.fingers_in_contact
        assert f" {target.label}" in g.text
    physics = PhysicsConfig()  # the lift environments' default, as the set was filtered
    assert all(o.success for o in LiftCheck(physics=physics)(grasps))
    backed_off = perturb(grasps, translation_m=0.05, direction="back")
    assert not any(o.success for o in LiftCheck(physics=physics)(backed_off))

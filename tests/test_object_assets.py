"""The shipped object assets: reproducible from the generator, real sizes, loadable meshes."""

import json
import os

os.environ.setdefault("MUJOCO_GL", "egl")

import cv2
import mujoco
import numpy as np
import pytest
import trimesh

import assets
from sim import object_assets
from sim.errors import SimError

SHIPPED = assets.path("objects")


def test_generator_reproduces_the_shipped_files_exactly(tmp_path):
    written = object_assets.generate(tmp_path)
    assert {p.name for p in written} == {p.name for p in SHIPPED.iterdir() if p.suffix in (".obj", ".png", ".json")}
    for p in written:
        assert p.read_bytes() == (SHIPPED / p.name).read_bytes(), p.name


def test_catalogue_lists_paper_objects_at_real_sizes():
    objects = {e["name"]: e for e in object_assets.load_catalogue()}
    for name in ("rice", "book", "cup", "zip_disks", "soda_can"):
        assert objects[name]["role"] == "target"
    assert sum(e["role"] == "distractor" for e in objects.values()) >= 2
    for name in ("cup", "zip_disks"):
        assert 0.08 <= objects[name]["size_m"][2] <= 0.10 and objects[name]["rfch_class"] == "small"
    for name in ("rice", "book"):
        assert objects[name]["size_m"][2] > 0.2 and objects[name]["rfch_class"] == "large"
    targets = {n: e for n, e in objects.items() if e["role"] == "target"}
    for e in objects.values():  # each distractor shares its base colour with a target
        if e["role"] == "distractor":
            assert any(t["colours_rgb"][0] == e["colours_rgb"][0] for t in targets.values())


@pytest.mark.parametrize("entry", object_assets.load_catalogue(), ids=lambda e: e["name"])
def test_meshes_have_the_listed_extents_and_textures(entry):
    mesh = trimesh.load(SHIPPED / entry["mesh"], process=False, force="mesh")
    np.testing.assert_allclose(mesh.bounds[1] - mesh.bounds[0], entry["size_m"], atol=2e-3)
    assert mesh.bounds[0][2] == pytest.approx(0.0)  # standing on its base
    assert mesh.volume == pytest.approx(entry["volume_m3"], rel=1e-3) and mesh.volume > 0  # outward faces
    tex = cv2.imread(str(SHIPPED / entry["texture"]))
    assert tex is not None and tex.shape[0] > 100 and tex.std() > 20


def test_labels_are_distinct():
    """Each target's label is its own: its front panel differs from every other's."""
    small = {}
    for e in object_assets.load_catalogue():
        tex = cv2.imread(str(SHIPPED / e["texture"]), cv2.IMREAD_GRAYSCALE)
        small[e["name"]] = cv2.resize(tex, (64, 64), interpolation=cv2.INTER_AREA).astype(float)
    names = list(small)
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            assert np.abs(small[a] - small[b]).mean() > 10, (a, b)


def test_mujoco_loads_a_textured_mesh():
    entry = object_assets.load_catalogue()[0]
    xml = f"""<mujoco><asset>
      <mesh name="m" file="{SHIPPED / entry['mesh']}"/>
      <texture name="t" type="2d" file="{SHIPPED / entry['texture']}"/>
      <material name="mat" texture="t"/></asset>
      <worldbody><geom type="mesh" mesh="m" material="mat"/></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    assert model.nmesh == 1 and model.mesh_texcoordnum[0] > 0


def test_bad_catalogue_raises(tmp_path):
    bad = tmp_path / "objects.json"
    bad.write_text(json.dumps({"objects": [{"name": "x", "mesh": "x.obj", "texture": "x.png", "size_m": [1, 2], "rfch_class": "small"}]}))
    with pytest.raises(SimError, match="size_m"):
        object_assets.load_catalogue(bad)
    bad.write_text("{")
    with pytest.raises(SimError):
        object_assets.load_catalogue(bad)

"""Shading from Python: the Scene's `shading` block, `render(shading=...)` and
`render_scene(shade=True)` give the pixels of `pbvr render --shade` and of the scene file."""

import json

import numpy as np
import pytest

import pbvr
from conftest import png_array


def test_render_scene_shade_equals_cli(cli, shared, tmp_path):
    out = tmp_path / "cli.png"
    flags = ["--size", "160x120", "--shade", "--seed", "3"]
    cli("render", shared / "scenes/rfa_small.json", "-o", out, *flags)
    img = pbvr.render_scene(shared / "scenes/rfa_small.json", size=(160, 120), shade=True, seed=3)
    np.testing.assert_array_equal(img.array, png_array(out))
    plain = pbvr.render_scene(shared / "scenes/rfa_small.json", size=(160, 120), seed=3)
    assert (plain.array != img.array).any(), "shading changed nothing"


def test_scene_shading_block_round_trips_and_is_checked(cli, shared, tmp_path):
    s = pbvr.Scene.load(shared / "scenes/rfa_small.json")
    assert s.shading["enabled"] is False and s.shading["ambient"] == 0.1
    s.shading = {"specular": 0.5, "light": [0, 1, -1], "normals": "flat"}
    sh = s.shading
    assert sh["enabled"] is True and sh["specular"] == 0.5 and sh["normals"] == "flat"
    assert sh["light"] == pytest.approx([0, 2**-0.5, -(2**-0.5)])
    with pytest.raises(pbvr.SceneError, match="shading.normals"):
        s.shading = {"normals": "round"}
    s.image = {"width": 96, "height": 64}
    s.save(tmp_path / "s.json")
    assert json.loads((tmp_path / "s.json").read_text())["shading"]["specular"] == 0.5
    out = tmp_path / "cli.png"
    cli("render", tmp_path / "s.json", "-o", out)
    np.testing.assert_array_equal(pbvr.render_scene(s).array, png_array(out))
    s.shading = None
    assert s.shading["enabled"] is False


def test_render_shading_argument(shared):
    mesh = pbvr.read(shared / "datasets/rfa.vtu")
    args = dict(size=(64, 48), particles=200000)
    plain = pbvr.render(mesh, **args)
    lit = pbvr.render(mesh, shading=True, **args)
    dim = pbvr.render(mesh, shading={"ambient": 0.0, "diffuse": 0.0, "specular": 0.0}, **args)
    assert (lit.array != plain.array).any()
    # No light at all: every particle black, the picture the background.
    assert not dim.array.any()

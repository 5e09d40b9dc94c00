"""Derived fields, series and movies from Python: Scene.derived_fields round trip and the
CLI's pixels; render_series equals `pbvr render SERIES --time all --range all`; movie
writes the frames `pbvr movie` writes."""

import json

import numpy as np
import pytest

import pbvr
from conftest import png_array

SIZE = (96, 72)


def test_derived_fields_on_a_scene(shared, tmp_path, cli):
    s = pbvr.Scene.load(shared / "scenes/rfa_small.json")
    assert s.derived_fields == {}
    s.derived_fields = {"cool": "100 - temperature"}
    s.field = "cool"
    assert s.derived_fields == {"cool": "100 - temperature"}
    with pytest.raises(pbvr.SceneError, match=r"derived_fields\.bad'?: at character 5"):
        s.derived_fields = {"bad": "1 + * 2"}
    img = pbvr.render_scene(s, size=SIZE, seed=3)
    assert img.array.any()
    # The same scene from a file, rendered by the CLI: the same pixels.
    s.save(tmp_path / "s.json")
    cli("render", tmp_path / "s.json", "-o", tmp_path / "cli.png", "--size", "96x72", "--seed", "3")
    np.testing.assert_array_equal(img.array, png_array(tmp_path / "cli.png"))
    # A misspelt field in an expression names the key and the character.
    s2 = pbvr.Scene.load(shared / "scenes/rfa_small.json")
    s2.derived_fields = {"q": "temprature + 1"}
    with pytest.raises(pbvr.SceneError, match=r"derived_fields\.q'?: at character 1: no field named 'temprature'"):
        pbvr.render_scene(s2, size=SIZE)
    # The derived field is computed on a copy: the caller's mesh keeps its fields.
    m = pbvr.read(shared / "datasets/rfa.vtu")
    before = [f["name"] for f in m.fields]
    pbvr.render_scene(s, mesh=m, size=SIZE)
    assert [f["name"] for f in m.fields] == before and "cool" not in before


def test_render_series_equals_the_cli(shared, tmp_path, cli):
    pvd = shared / "datasets/fixtures/cube_series.pvd"
    paths = pbvr.render_series(pvd, tmp_path / "py_%02d.png", time="all", range="all", size=SIZE, particles=200000)
    assert [p.rsplit("/", 1)[-1] for p in paths] == ["py_00.png", "py_01.png", "py_02.png"]
    cli("render", pvd, "-o", tmp_path / "cli_%02d.png", "--time", "all", "--range", "all",
        "--size", "96x72", "--particles", "200000")
    for i in range(3):
        np.testing.assert_array_equal(png_array(tmp_path / f"py_{i:02d}.png"), png_array(tmp_path / f"cli_{i:02d}.png"))
    one = pbvr.render_series(pvd, tmp_path / "one.png", time="t=0.5", size=SIZE)
    assert one == [str(tmp_path / "one.png")]
    with pytest.raises(pbvr.RefusedError, match="name pattern"):
        pbvr.render_series(pvd, tmp_path / "x.png", time="all")


def test_movie_equals_the_cli(shared, tmp_path, cli):
    rfa = shared / "datasets/rfa.vtu"
    r = pbvr.movie(rfa, tmp_path / "py/", frames=4, orbit=90, size=SIZE, particles=200000)
    assert (r["frames"], r["written"], r["cancelled"]) == (4, 4, False)
    cli("movie", rfa, "-o", str(tmp_path / "cli") + "/", "--frames", "4", "--orbit", "90",
        "--size", "96x72", "--particles", "200000")
    for k in range(4):
        name = f"frame_{k:04d}.png"
        np.testing.assert_array_equal(png_array(tmp_path / "py" / name), png_array(tmp_path / "cli" / name))
    r = pbvr.movie(rfa, tmp_path / "m.gif", frames=3, size=SIZE, particles=100000)
    assert r["written"] == 3 and (tmp_path / "m.gif").stat().st_size > 0
    with pytest.raises(pbvr.RefusedError, match=".gif, .mp4"):
        pbvr.movie(rfa, tmp_path / "m.avi")


def test_colour_by_one_field_opacity_by_another(shared, tmp_path, cli):
    m = pbvr.read(shared / "datasets/rfa.vtu")
    img = pbvr.render(m, field="temperature", color_field="damage", size=SIZE, particles=200000, seed=2)
    assert img.array.any()
    s = pbvr.Scene.load(shared / "scenes/rfa_small.json")
    assert s.color_field is None and s.opacity_field is None
    s.color_field = "damage"
    s.opacity_field = "temperature"
    assert (s.color_field, s.opacity_field) == ("damage", "temperature")
    s.save(tmp_path / "s.json")
    a = pbvr.render_scene(s, size=SIZE)
    cli("render", tmp_path / "s.json", "-o", tmp_path / "cli.png", "--size", "96x72")
    np.testing.assert_array_equal(a.array, png_array(tmp_path / "cli.png"))
    # Another colour field changes the picture; naming the drawn field itself does not.
    b = pbvr.render_scene(shared / "scenes/rfa_small.json", size=SIZE)
    assert not np.array_equal(a.array, b.array)
    s.color_field = "temperature"
    np.testing.assert_array_equal(pbvr.render_scene(s, size=SIZE).array, b.array)
    s.color_field = None
    assert s.color_field is None
    # A derived field through render's keywords.
    c = pbvr.render(m, field="temperature", color_field="cool", derived_fields={"cool": "100 - temperature"},
                    size=SIZE, particles=200000, seed=2)
    assert c.array.any() and "cool" not in [f["name"] for f in m.fields]

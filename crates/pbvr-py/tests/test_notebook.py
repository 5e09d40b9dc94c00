"""The notebook widget's Python side (``pbvr.show``; docs/python.md), without a browser: the
handshake and what it sends, the buffers against the mesh's own arrays, the synced state's
size, pictures and scenes coming back, and refusals. The browser side is
test_notebook_e2e.py."""

import json

import numpy as np
import pytest

import pbvr
from pbvr import _widget


@pytest.fixture(scope="module")
def rfa(shared):
    return shared / "datasets" / "rfa.vtu"


class Sent(list):
    """What the widget sent, in place of the comm."""


def _capture(w):
    sent = Sent()
    w.send = lambda content, buffers=None: sent.append((content, [bytes(b) for b in (buffers or [])]))
    return sent


def _ready(w, have=()):
    w._on_message(w, {"type": "ready", "have": list(have)}, [])


def test_ready_sends_the_module_then_the_mesh_as_its_arrays(rfa):
    w = pbvr.show(str(rfa), size=(320, 240), particles=200_000)
    sent = _capture(w)
    _ready(w)
    kinds = [c["type"] for c, _ in sent]
    assert kinds == ["module", "mesh"], kinds
    (module, [wasm]), (mesh_msg, buffers) = sent
    glue, wasm_built, digest = pbvr._pbvr._web_module()
    assert module["digest"] == digest and module["glue"] == glue and wasm == bytes(wasm_built)
    assert wasm[:4] == b"\0asm"
    # The buffers are the mesh's arrays, read independently through the public API.
    m = pbvr.read(str(rfa))
    [header] = [json.loads(h) for h in json.loads(mesh_msg["headers"])]
    assert header["points"] == m.n_points and header["tetrahedra"] == m.n_tetrahedra
    assert header["cells_in"] == m.n_cells_in
    np.testing.assert_array_equal(np.frombuffer(buffers[0], "<f4").reshape(-1, 3), m.points)
    np.testing.assert_array_equal(np.frombuffer(buffers[1], "<u4").reshape(-1, 4), m.tetrahedra)
    for f, b in zip(m.fields, buffers[2:]):
        np.testing.assert_array_equal(np.frombuffer(b, "<f4").reshape(m.field(f["name"]).shape), m.field(f["name"]))
    assert len(buffers) == 2 + len(m.fields)
    assert sum(map(len, buffers)) == w.bytes_sent - len(wasm)
    # The options: the file's absolute path (the saved scene's mesh), the whole scene.
    o = mesh_msg["options"]
    assert o["volumes"] == [{"name": str(rfa.resolve()), "time": 0.0}] and o["backend"] == "auto"
    scene = pbvr.Scene.parse(o["scene"], ".")
    assert (scene.image["width"], scene.image["height"]) == (320, 240)
    assert scene.pbvr["particles"] == 200_000
    # A page that holds this module already gets the mesh alone.
    sent.clear()
    _ready(w, have=[digest])
    assert [c["type"] for c, _ in sent] == ["mesh"]


def test_a_series_sends_every_step(shared):
    pvd = shared / "datasets" / "fixtures" / "cube_series.pvd"
    w = pbvr.show(str(pvd))
    sent = _capture(w)
    _ready(w, have=[pbvr._pbvr._web_module()[2]])
    [(msg, buffers)] = sent
    headers = [json.loads(h) for h in json.loads(msg["headers"])]
    steps = pbvr.read(str(pvd)).report["series"]
    assert msg["options"]["volumes"] == [{"name": p, "time": t} for t, p in steps]
    assert len(headers) == 3
    # Each step's buffers follow the last's: points, tetrahedra, then its fields.
    at = 0
    for (t, path), h in zip(steps, headers):
        m = pbvr.read(path)
        assert (h["points"], h["tetrahedra"]) == (m.n_points, m.n_tetrahedra)
        np.testing.assert_array_equal(np.frombuffer(buffers[at], "<f4").reshape(-1, 3), m.points)
        np.testing.assert_array_equal(np.frombuffer(buffers[at + 1], "<u4").reshape(-1, 4), m.tetrahedra)
        for k, f in enumerate(m.fields):
            np.testing.assert_array_equal(np.frombuffer(buffers[at + 2 + k], "<f4"), m.field(f["name"]).ravel())
        at += 2 + len(m.fields)
    assert at == len(buffers)
    assert w.scene.mesh == steps[0][1] and len(w.volumes) == 3


def test_synced_state_is_small_and_carries_no_mesh(rfa):
    w = pbvr.show(str(rfa))
    state = w.get_state()
    size = len(json.dumps(state, default=str))
    assert size < 256 * 1024, size
    assert set(state) >= {"_esm", "_scene", "status", "height"}
    assert not any(isinstance(v, (bytes, bytearray, memoryview)) for v in state.values())


def test_pictures_and_scenes_come_back(rfa):
    w = pbvr.show(str(rfa), size=(64, 48))
    with pytest.raises(pbvr.Error, match="no picture yet"):
        w.picture()
    # The front end's picture: a PNG of a known array, with its scene.
    rng = np.random.default_rng(3)
    arr = rng.integers(0, 256, size=(48, 64, 3), dtype=np.uint8)
    png = pbvr.Image(arr)._repr_png_()
    w._on_message(w, {"type": "picture", "scene": w._scene, "ensembles": 4}, [memoryview(png)])
    np.testing.assert_array_equal(w.picture().array, arr)
    # Scene from Python: checked, completed, its mesh kept; the trait carries it to the page.
    s = w.scene
    s.camera = dict(s.camera, position=[1.0, 2.0, 3.0])
    w.scene = s
    assert json.loads(w._scene)["camera"]["position"] == [1.0, 2.0, 3.0]
    assert w.scene.mesh == str(rfa.resolve())
    with pytest.raises(pbvr.Error):
        w.scene = pbvr.Scene.parse('{"field": "no_such_field"}', ".")


def test_image_from_an_array_round_trips():
    arr = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3) * 7
    img = pbvr.Image(arr)
    assert (img.width, img.height) == (3, 2)
    np.testing.assert_array_equal(img.array, arr)
    with pytest.raises(pbvr.ArrayError):
        pbvr.Image(arr.astype(np.float32))
    with pytest.raises(pbvr.ArrayError):
        pbvr.Image([[1, 2, 3]])


def test_in_memory_meshes_and_refusals():
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=np.float64)
    m = pbvr.Mesh(pts, np.array([[0, 1, 2, 3]]), point_data={"s": np.arange(4.0)})
    w = pbvr.show(m)
    assert w.scene.mesh.endswith(_widget.IN_MEMORY)
    with pytest.raises(pbvr.RefusedError, match="backend"):
        pbvr.show(m, backend="metal")
    with pytest.raises(pbvr.RefusedError, match="unknown override"):
        pbvr.show(m, colour="red")
    with pytest.raises(pbvr.RefusedError, match="budget_ms"):
        pbvr.show(m, budget_ms=0)
    # Too large for a browser tab: the message says how to shrink it.
    need = _widget.page_bytes(200_000_000, 1_000_000_000, 200_000_000)
    assert need > _widget.PAGE_MEMORY_BYTES

    class Big:
        n_points, n_tetrahedra = 200_000_000, 1_000_000_000
        fields = [{"location": "point", "components": 1}]

    with pytest.raises(pbvr.RefusedError, match="clip_box"):
        _widget.check_fits(Big())
    _widget.check_fits(m)


def test_without_the_web_module_show_says_how_to_get_it(monkeypatch):
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], dtype=np.float64)
    m = pbvr.Mesh(pts, np.array([[0, 1, 2, 3]]), point_data={"s": np.arange(4.0)})
    monkeypatch.setattr(pbvr._pbvr, "_web_module", lambda: None)
    with pytest.raises(pbvr.BackendError, match="scripts/web.sh"):
        pbvr.show(m)

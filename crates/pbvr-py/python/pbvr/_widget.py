"""``pbvr.show``: the interactive viewer in a notebook's output cell, drawn by the notebook
browser's own GPU (WebGPU) or, without one, its CPU (docs/python.md, "Notebooks").

The widget is an anywidget (JupyterLab, VS Code notebooks, marimo, ...). Its front end
(``_widget.js``) runs the web page's wasm module (crate ``pbvr-web``, built into the
extension: ``_pbvr._web_module()``). When the front end is ready, Python sends it the module
(unless that page holds it already) and the mesh as binary buffers of custom messages
(``pbvr_core::io::wire``: the bytes the mesh holds). Neither is ever a synced trait, so a
saved notebook does not carry them; the synced state is the ES module, the scene's text, the
status and the height.
"""

from __future__ import annotations

import json as _json
import os
import pathlib

import anywidget
import traitlets

from . import _pbvr
from ._pbvr import BackendError, Error, Image, Mesh, RefusedError, Scene

#: Memory a browser tab gives a wasm module, in practice (wasm32 addresses 4 GiB at most).
PAGE_MEMORY_BYTES = 2 << 30

#: The scene's ``mesh`` for a mesh that came from memory, not a file.
IN_MEMORY = "in-memory.vtu"


def page_bytes(n_points, n_tetrahedra, field_values):
    """Bytes a mesh takes in the page at its peak: the message's buffers (held by the browser
    while the module copies them in), the mesh built from them, and the renderer's per-cell
    state (plan, gradients, the GPU's staging copy; about 64 B a tetrahedron)."""
    wire = n_points * 12 + n_tetrahedra * 16 + field_values * 4
    return 2 * wire + 64 * n_tetrahedra


def _field_values(mesh):
    n = 0
    for f in mesh.fields:
        tuples = mesh.n_points if f["location"] == "point" else mesh.n_tetrahedra
        n += tuples * f["components"]
    return n


def check_fits(*meshes):
    """Raises :class:`pbvr.RefusedError` when ``meshes`` (shown together) are too large for a
    browser tab."""
    need = sum(page_bytes(m.n_points, m.n_tetrahedra, _field_values(m)) for m in meshes)
    mesh = max(meshes, key=lambda m: m.n_tetrahedra)
    if need > PAGE_MEMORY_BYTES:
        raise RefusedError(
            f"this mesh ({mesh.n_tetrahedra} tetrahedra, {mesh.n_points} points"
            + (f", the largest of {len(meshes)} steps" if len(meshes) > 1 else "")
            + f") needs about "
            f"{need / 2**30:.1f} GiB in the browser, more than the {PAGE_MEMORY_BYTES / 2**30:.0f} GiB a tab "
            "gives its wasm module: shrink it first (in PyVista: grid.clip_box(...), "
            "grid.extract_cells(ids), grid.threshold(...), or resample a region with grid.sample(...)), "
            "drop fields it does not need, or draw it with pbvr.render / `pbvr view`"
        )


class Viewer(anywidget.AnyWidget):
    """The widget :func:`show` returns. ``scene`` (a :class:`pbvr.Scene`) is the scene shown;
    set it (or give a scene file's path) to change the view. ``picture()`` is the latest
    picture the view showed at rest, ``status`` the front end's status (frames, backend,
    adapter, last_frame_ms, ensembles_at_rest, error, ...; as the web page's
    ``pbvr.status()``), ``bytes_sent`` the bytes of the messages sent so far."""

    _esm = (pathlib.Path(__file__).with_name("_widget.js")).read_text(encoding="utf-8")
    _scene = traitlets.Unicode("").tag(sync=True)
    status = traitlets.Dict().tag(sync=True)
    height = traitlets.Int(600).tag(sync=True)

    def __init__(self, volumes, scene, backend="auto", budget_ms=None, height=600):
        super().__init__(height=int(height))
        # (mesh, file name, time) per volume: one, or a series' steps.
        self._volumes = volumes
        self._mesh, self._name, _ = volumes[0]
        self._backend = backend
        self._budget_ms = budget_ms
        self._picture = None
        self.bytes_sent = 0
        self._scene = scene.to_json()
        self.on_msg(self._on_message)

    def _on_message(self, _widget, content, buffers):
        kind = content.get("type") if isinstance(content, dict) else None
        if kind == "ready":
            self._send_everything(content.get("have") or [])
        elif kind == "picture" and buffers:
            self._picture = Image._from_png(bytes(buffers[0]))

    def _send_counted(self, content, buffers):
        self.bytes_sent += sum(len(b) for b in buffers)
        self.send(content, buffers)

    def _send_everything(self, have):
        glue, wasm, digest = _pbvr._web_module()  # present: show() checked
        if digest not in have:
            self._send_counted({"type": "module", "glue": glue, "digest": digest}, [wasm])
        headers, buffers = [], []
        for mesh, _name, _time in self._volumes:
            h, b = mesh._wire()
            headers.append(h)
            buffers.extend(b)
        options = {
            "volumes": [{"name": n, "time": t} for _m, n, t in self._volumes],
            "scene": self._scene,
            "backend": self._backend,
            "budget_ms": self._budget_ms,
        }
        content = {"type": "mesh", "digest": digest, "headers": _json.dumps(headers), "options": options}
        self._send_counted(content, buffers)

    @property
    def mesh(self):
        """The :class:`pbvr.Mesh` shown first (a series' first step)."""
        return self._mesh

    @property
    def volumes(self):
        """The meshes sent, as (mesh, file, time) per volume (several for a ``.pvd`` series,
        whose steps the viewer's slider switches between)."""
        return list(self._volumes)

    @property
    def scene(self):
        """The scene shown, as a :class:`pbvr.Scene` (camera and transfer function as the user
        left them): ``widget.scene.save("x.json")`` then ``pbvr render x.json`` draws the
        picture (for a mesh from memory, ``pbvr.render_scene(widget.scene, mesh=widget.mesh)``).
        Set it to a :class:`pbvr.Scene` or a scene file's path to change the view (blocks it
        leaves out take the mesh's defaults)."""
        return Scene.parse(self._scene, ".")

    @scene.setter
    def scene(self, value):
        if not isinstance(value, Scene):
            value = os.fspath(value)
        full = _pbvr._complete_scene(self._mesh, value)
        full._set("mesh", _json_string(self._name))
        self._scene = full.to_json()

    def picture(self):
        """The latest picture the view showed at rest, as a :class:`pbvr.Image` (the front end
        sends one each time the resting view refines). Raises :class:`pbvr.Error` before the
        first (the widget not displayed yet, or the browser still drawing)."""
        if self._picture is None:
            err = self.status.get("error") if self.status else None
            raise Error(
                "no picture yet: the widget has not shown one at rest"
                + (f" (the front end reports: {err})" if err else " (is it displayed? let it draw, then call again)")
            )
        return self._picture


def _json_string(s):
    return _json.dumps(s)


_NO_MODULE = (
    "this pbvr was built without the notebook widget's web module: in the pbvr checkout run "
    "`bash scripts/web.sh`, then reinstall (pip install ./crates/pbvr-py)"
)


def show(obj, scene=None, backend="auto", *, height=600, budget_ms=None, **overrides):
    """Show ``obj`` in the notebook's output cell with pbvr's interactive viewer, drawn by the
    notebook browser (WebGPU, or its CPU with a banner saying why; ``backend="cpu"`` forces
    it, ``"gpu"`` refuses to fall back). ParaView's defaults, mouse and presets, the frame
    budget (``budget_ms``; default 200 ms on a software adapter or the CPU, else 60 Hz),
    refinement at rest, the transfer-function editor and field choice, as ``pbvr view``.

    ``obj`` is a :class:`pbvr.Mesh`, a PyVista or meshio mesh, a mesh file's path (a ``.pvd``
    series sends every step: the viewer's slider switches between them), a scene file's path
    or a :class:`pbvr.Scene` (its mesh is read). ``scene`` (a :class:`pbvr.Scene`
    or a scene file) and ``overrides`` (``pbvr.render_scene``'s: mode, particles,
    subpixel_level, ensembles, seed, layers, size, depth_enhancement, shade) set what is shown
    first. Returns the :class:`Viewer` widget (display it: the last expression of a cell).
    """
    from . import _as_mesh, _overrides, read

    if backend not in ("auto", "gpu", "cpu"):
        raise RefusedError(f"backend must be 'auto', 'gpu' or 'cpu', got {backend!r}")
    if _pbvr._web_module() is None:
        raise BackendError(_NO_MODULE)
    if budget_ms is not None and not (float(budget_ms) > 0):
        raise RefusedError(f"budget_ms must be a positive number of ms, got {budget_ms!r}")
    overrides = _overrides(overrides)
    if isinstance(obj, Scene) or (isinstance(obj, (str, os.PathLike)) and os.fspath(obj).lower().endswith(".json")):
        if scene is None:
            scene = obj
        spec = obj if isinstance(obj, Scene) else Scene.load(os.fspath(obj))
        if not spec.mesh:
            raise RefusedError("the scene names no mesh: give the mesh, e.g. pbvr.show(mesh, scene=...)")
        obj = spec.mesh
    if isinstance(obj, (str, os.PathLike)):
        name = os.path.abspath(os.fspath(obj))
        mesh = read(name)
        series = (mesh.report or {}).get("series")
        if series:
            # A .pvd: every step goes to the page (the viewer's slider switches between them).
            steps = [(float(t), os.path.abspath(p)) for t, p in series]
            volumes = [(mesh, steps[0][1], steps[0][0])] + [(read(p), p, t) for t, p in steps[1:]]
        else:
            volumes = [(mesh, name, 0.0)]
    else:
        mesh = _as_mesh(obj)
        volumes = [(mesh, IN_MEMORY, 0.0)]
    check_fits(*(m for m, _n, _t in volumes))
    name = volumes[0][1]
    if scene is not None and not isinstance(scene, Scene):
        scene = os.fspath(scene)
    full = _pbvr._complete_scene(mesh, scene, **overrides)
    full._set("mesh", _json_string(name))
    return Viewer(volumes, full, backend=backend, budget_ms=budget_ms, height=height)

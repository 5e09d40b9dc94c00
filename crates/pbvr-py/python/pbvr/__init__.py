"""pbvr: particle-based volume rendering of tetrahedral meshes, from Python.

numpy, PyVista or meshio meshes in, images out, through the same renderer as the
``pbvr`` command (the Rust library ``pbvr_core``; this package is a thin layer over
it). See docs/python.md.

>>> import pbvr
>>> img = pbvr.render(pbvr.read("rfa.vtu"))      # defaults for everything not given
>>> img.save("x.png"); img.array.shape            # (600, 800, 3) uint8

Every exception pbvr raises is a subclass of :class:`pbvr.Error`; Ctrl-C during a
render raises ``KeyboardInterrupt``.
"""

from __future__ import annotations

import json as _json
import os as _os

from . import _pbvr
from ._pbvr import (
    ArrayError,
    BackendError,
    Error,
    FieldError,
    Image,
    InternalError,
    InvalidMeshError,
    IoError,
    Mesh,
    ParseError,
    RefusedError,
    Scene,
    SceneError,
    __version__,
    default_threads,
    read,
)

__all__ = [
    "ArrayError",
    "BackendError",
    "Error",
    "FieldError",
    "Image",
    "InternalError",
    "InvalidMeshError",
    "IoError",
    "Mesh",
    "ParseError",
    "RefusedError",
    "Scene",
    "SceneError",
    "compare",
    "default_threads",
    "movie",
    "from_meshio",
    "from_pyvista",
    "read",
    "render",
    "render_scene",
    "render_series",
    "show",
    "to_pyvista",
    "__version__",
]


def _size(size):
    if size is None:
        return None
    try:
        w, h = size
        return int(w), int(h)
    except (TypeError, ValueError):
        raise RefusedError(f"size must be (width, height), got {size!r}") from None


def render(
    mesh,
    field=None,
    camera=None,
    transfer_function=None,
    size=None,
    mode=None,
    subpixel_level=None,
    ensembles=None,
    seed=None,
    method="particles",
    backend="auto",
    *,
    particles=None,
    layers=None,
    depth_enhancement=None,
    threads=None,
    color_field=None,
    opacity_field=None,
    derived_fields=None,
    shading=None,
):
    """Render ``mesh`` and return an :class:`Image`.

    Everything not given takes the defaults of ``pbvr_core::scene::defaults``:
    ``field`` the first point field (a vector's magnitude), ``size`` (800, 600),
    ``camera`` ParaView's reset camera framing the mesh (looking down -z, +y up,
    30 degree view angle), ``transfer_function`` ParaView's default colours ("Fast") and
    the opacity ramp 0 -> 1 over the field's range with ParaView's unit distance
    (bounding-box diagonal / cube root of the cell count).

    Args:
        mesh: a :class:`Mesh` (or anything :func:`from_pyvista` / :func:`from_meshio` takes).
        field: name of the field to draw (``NAME_magnitude``, ``NAME_k`` derive from vectors).
        camera: dict as the scene file's ``camera`` block (position, focal_point,
            view_up, view_angle or parallel_scale).
        transfer_function: dict as the scene file's ``transfer_function`` block; missing
            keys (range, rgb_points/colormap, opacity_points, unit_distance) take defaults.
        size: (width, height) in pixels.
        mode: "paper" or "physical" (the default unless ``particles`` is given).
        subpixel_level, ensembles, seed, particles, layers, depth_enhancement: the
            renderer's knobs, as ``pbvr render``'s flags.
        method: "particles" (PBVR) or "raycast" (the exact reference).
        backend: "auto" or "cpu" ("gpu" is not in these bindings yet).
        threads: worker threads (default: all cores); the image does not depend on it.
        color_field, opacity_field: colour by one field and take the opacity from another
            (the scene's keys; each defaults to ``field``).
        derived_fields: dict name -> expression of new fields (docs/scene.md), usable as
            ``field``, ``color_field`` or ``opacity_field``; ``mesh`` itself is not changed.
        shading: light the particles by the field's gradient: ``True`` for VTK's defaults, or
            a dict as the scene's ``shading`` block (ambient, diffuse, specular,
            specular_power, two_sided, light, normals; docs/rendering.md).
    """
    mesh = _as_mesh(mesh)
    partial = {}
    if field is not None:
        partial["field"] = field
    if color_field is not None:
        partial["color_field"] = color_field
    if opacity_field is not None:
        partial["opacity_field"] = opacity_field
    if derived_fields:
        partial["derived_fields"] = dict(derived_fields)
    if shading is True:
        partial["shading"] = {}
    elif shading:
        partial["shading"] = dict(shading)
    if camera is not None:
        partial["camera"] = camera
    if transfer_function is not None:
        partial["transfer_function"] = transfer_function
    return _pbvr._render(
        mesh,
        _dumps(partial, "scene"),
        size=_size(size),
        mode=mode,
        particles=particles,
        subpixel_level=subpixel_level,
        ensembles=ensembles,
        seed=seed,
        layers=layers,
        depth_enhancement=depth_enhancement,
        method=method,
        backend=backend,
        threads=threads,
    )


def render_scene(scene, *, mesh=None, method="particles", backend="auto", threads=None, **overrides):
    """Render a scene file (path) or :class:`Scene` with ``pbvr render``'s overrides.

    ``overrides`` are the CLI's flags as keyword arguments: ``mode``, ``particles``,
    ``subpixel_level``, ``ensembles``, ``seed``, ``layers``, ``size=(w, h)``,
    ``depth_enhancement``, ``shade`` (``--shade``: shading on). A scene file may leave blocks out (they take the mesh's
    defaults, as ``pbvr render`` does). The same scene and overrides give the same pixels as
    ``pbvr render SCENE -o OUT.png`` with the same flags. ``mesh`` draws a
    :class:`Mesh` already in memory instead of loading the scene's mesh file.
    """
    if not isinstance(scene, Scene):
        scene = _os.fspath(scene)
    overrides = _overrides(overrides)
    if mesh is not None:
        mesh = _as_mesh(mesh)
    return _pbvr._render_scene(scene, mesh, method=method, backend=backend, threads=threads, **overrides)


_OVERRIDES = {
    "mode", "particles", "subpixel_level", "ensembles", "seed", "layers", "size", "depth_enhancement", "shade",
}


def _overrides(overrides):
    unknown = sorted(set(overrides) - _OVERRIDES)
    if unknown:
        raise RefusedError(f"unknown override(s) {', '.join(unknown)} (allowed: {', '.join(sorted(_OVERRIDES))})")
    if "size" in overrides:
        overrides["size"] = _size(overrides["size"])
    return overrides


def _scene_arg(scene):
    return scene if isinstance(scene, Scene) else _os.fspath(scene)


def render_series(scene, output, *, time="all", range="first", threads=None, **overrides):
    """Render the steps of a ``.pvd`` series, as ``pbvr render SERIES --time TIME --range RANGE -o OUTPUT``.

    ``scene`` is a :class:`Scene` or a path (a scene file whose mesh is a ``.pvd``, or the
    ``.pvd`` itself). ``time`` is ``"all"``, ``"first"``, a step index or ``"t=VALUE"``;
    ``range`` is ``"first"`` (the first drawn step's field range, unless the scene gives
    one) or ``"all"`` (the union over every step). ``output`` is a PNG name with the step
    number as ``%d`` / ``%04d`` (needed for several steps). One camera and transfer
    function serve every step. Returns the paths written, in order.
    """
    if range not in ("first", "all"):
        raise RefusedError(f"range must be 'first' or 'all', got {range!r}")
    paths = _pbvr._render_series(
        _scene_arg(scene), _os.fspath(output), time=str(time), range_all=range == "all", threads=threads, **_overrides(overrides)
    )
    return [str(p) for p in paths]


def movie(scene, output, *, orbit=None, frames=None, fps=12.0, range="first", threads=None, **overrides):
    """Write a movie, as ``pbvr movie``: an orbit of the camera and/or a series across the frames.

    ``scene`` is a :class:`Scene` or a path (scene file, mesh, or ``.pvd`` series).
    ``output`` ends in ``.gif``, ``.mp4`` (made by ``ffmpeg``, which must be on PATH) or
    names a folder for ``frame_0000.png``, .... ``orbit`` is the whole sweep in degrees
    about the view-up axis (default 360 for a mesh, 0 for a series), ``frames`` the frame
    count (default 36, or the series' step count). Returns the report as a dict: frames,
    written, cancelled, frame_ms, write_ms, load_wait_ms, output. Ctrl-C stops it and keeps
    the frames done (then ``KeyboardInterrupt``).
    """
    if range not in ("first", "all"):
        raise RefusedError(f"range must be 'first' or 'all', got {range!r}")
    text = _pbvr._movie(
        _scene_arg(scene),
        _os.fspath(output),
        orbit=orbit,
        frames=frames,
        fps=float(fps),
        range_all=range == "all",
        threads=threads,
        **_overrides(overrides),
    )
    return _json.loads(text)


def compare(a, b):
    """Image metrics of ``pbvr compare --json`` as a dict.

    ``a`` and ``b`` are PNG paths, :class:`Image` objects or (h, w, 3) uint8 arrays of
    the same size. Keys: psnr (``float('inf')`` for identical images), ssim, rmse,
    mae, max_abs, within_1, within_2, width, height.
    """
    if isinstance(a, (str, _os.PathLike)):
        a = _os.fspath(a)
    if isinstance(b, (str, _os.PathLike)):
        b = _os.fspath(b)
    m = _json.loads(_pbvr._compare(a, b))
    if m["psnr"] == "inf":
        m["psnr"] = float("inf")
    return m


def show(obj, scene=None, backend="auto", **kwargs):
    """Show ``obj`` in a notebook's output cell with the interactive viewer, drawn by the
    notebook browser's GPU (WebGPU) or its CPU; returns the widget (``pbvr.Viewer``:
    ``scene``, ``picture()``, ``status``). See ``pbvr._widget.show`` and docs/python.md."""
    from ._widget import show as _show

    return _show(obj, scene, backend, **kwargs)


def __getattr__(name):
    if name == "Viewer":
        from ._widget import Viewer

        return Viewer
    raise AttributeError(f"module 'pbvr' has no attribute {name!r}")


def _as_mesh(mesh):
    if isinstance(mesh, Mesh):
        return mesh
    kind = type(mesh).__module__.split(".")[0]
    if kind == "pyvista" or hasattr(mesh, "celltypes"):
        return from_pyvista(mesh)
    if kind == "meshio":
        return from_meshio(mesh)
    raise ArrayError(f"expected a pbvr.Mesh, a PyVista grid or a meshio.Mesh, got {type(mesh).__name__}")


from ._convert import _dumps, from_meshio, from_pyvista, to_pyvista  # noqa: E402


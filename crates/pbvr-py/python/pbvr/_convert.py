"""PyVista and meshio meshes to and from :class:`pbvr.Mesh`.

Only array plumbing lives here: the arrays are handed (borrowed, no copy when
they are already C-contiguous) to ``Mesh.from_cells``, which validates and
splits mixed cells into tetrahedra exactly as the file readers do.
"""

from __future__ import annotations

import json

import numpy as np

from ._pbvr import ArrayError, Mesh, SceneError

# meshio cell type names -> VTK cell type codes (meshio keeps VTK's node order for these).
_MESHIO_TO_VTK = {
    "vertex": 1,
    "line": 3,
    "triangle": 5,
    "polygon": 7,
    "quad": 9,
    "tetra": 10,
    "hexahedron": 12,
    "wedge": 13,
    "pyramid": 14,
    "line3": 21,
    "triangle6": 22,
    "quad8": 23,
    "tetra10": 24,
    "hexahedron20": 25,
    "wedge15": 26,
    "pyramid13": 27,
    "quad9": 28,
    "hexahedron27": 29,
    "wedge18": 32,
}


def _plain(value):
    """numpy scalars and arrays as plain Python numbers and lists (for JSON)."""
    if hasattr(value, "tolist"):
        return value.tolist()
    raise TypeError(f"not JSON-serialisable: {type(value).__name__}")


def _dumps(value, what):
    """JSON text of a scene value (numpy arrays allowed); SceneError when it has none."""
    try:
        return json.dumps(value, default=_plain)
    except (TypeError, ValueError) as e:
        raise SceneError(f"scene: key '{what}': {e}") from None


def _field_array(a):
    """A data array as one pbvr takes (float32/64 or int32/64, C order), or None to skip it."""
    a = np.asarray(a)
    if a.dtype.kind not in "fiub" or a.ndim not in (1, 2):
        return None  # strings, objects, tensors: not scalar fields
    if a.dtype not in (np.float32, np.float64, np.int32, np.int64):
        a = a.astype(np.float64)
    return np.ascontiguousarray(a)


def _fields(data):
    out = {}
    for name in data.keys():
        a = _field_array(data[name])
        if a is not None:
            out[str(name)] = a
    return out


def from_pyvista(grid):
    """A :class:`pbvr.Mesh` from a PyVista dataset (any; image data, rectilinear and structured
    grids too: cast to an UnstructuredGrid, their cells those of the same grid read from file).

    Points, cells (VTK connectivity/offsets/types), point and cell data are passed as
    they are; mixed cells are split into tetrahedra as the file readers do, non-volume
    cells skipped (counted in ``mesh.report``). Non-numeric arrays are left out.
    """
    try:
        import pyvista as pv
    except ImportError as e:  # pragma: no cover - exercised only without PyVista
        raise ArrayError("from_pyvista needs PyVista: pip install pyvista") from e
    if not isinstance(grid, pv.DataSet):
        raise ArrayError(f"from_pyvista needs a PyVista dataset, got {type(grid).__name__}")
    if not isinstance(grid, pv.UnstructuredGrid):
        grid = grid.cast_to_unstructured_grid()
    pts = np.ascontiguousarray(grid.points)
    if pts.dtype not in (np.float32, np.float64):
        pts = pts.astype(np.float64)
    types = np.array(grid.celltypes, dtype=np.uint8)
    cell_data = _fields(grid.cell_data)
    # Cells VTK hides or duplicates (vtkGhostType HIDDENCELL, DUPLICATECELL) draw nothing, as
    # the file readers treat them; the ghost array is not a field.
    ghost = cell_data.pop("vtkGhostType", None)
    if ghost is not None:
        types[(np.asarray(ghost).astype(np.uint8) & (1 | 32)) != 0] = 0
    point_data = _fields(grid.point_data)
    point_data.pop("vtkGhostType", None)
    return Mesh.from_cells(
        pts,
        np.ascontiguousarray(grid.cell_connectivity),
        np.ascontiguousarray(grid.cell_offsets if hasattr(grid, "cell_offsets") else grid.offset),
        types,
        point_data=point_data,
        cell_data=cell_data,
    )


def to_pyvista(mesh):
    """``mesh`` as a ``pyvista.UnstructuredGrid`` of its tetrahedra, with its fields
    (point data per point, cell data per tetrahedron)."""
    try:
        import pyvista as pv
    except ImportError as e:  # pragma: no cover
        raise ArrayError("to_pyvista needs PyVista: pip install pyvista") from e
    grid = pv.UnstructuredGrid({pv.CellType.TETRA: mesh.tetrahedra}, mesh.points)
    for f in mesh.fields:
        target = grid.point_data if f["location"] == "point" else grid.cell_data
        target[f["name"]] = mesh.field(f["name"])
    return grid


def from_meshio(m):
    """A :class:`pbvr.Mesh` from a ``meshio.Mesh``: every cell block (VTK node order, as
    meshio keeps it), point data, and cell data concatenated over the blocks."""
    blocks = list(m.cells)
    conn, offsets, types = [], [], []
    end = 0
    for b in blocks:
        if b.type not in _MESHIO_TO_VTK:
            raise ArrayError(f"meshio cell type '{b.type}' has no VTK code pbvr knows")
        data = np.asarray(b.data)
        if data.ndim != 2:
            raise ArrayError(f"meshio cell block '{b.type}' must be a 2-D array")
        n, k = data.shape
        conn.append(data.reshape(-1).astype(np.int64, copy=False))
        offsets.append(end + k * np.arange(1, n + 1, dtype=np.int64))
        types.append(np.full(n, _MESHIO_TO_VTK[b.type], dtype=np.uint8))
        end += n * k
    cat = lambda xs, dt: np.concatenate(xs) if xs else np.zeros(0, dtype=dt)  # noqa: E731
    cell_data = {}
    for name, per_block in m.cell_data.items():
        arrays = [_field_array(a) for a in per_block]
        if len(arrays) == len(blocks) and all(a is not None for a in arrays):
            cell_data[str(name)] = np.ascontiguousarray(np.concatenate(arrays))
    pts = np.ascontiguousarray(m.points)
    if pts.dtype not in (np.float32, np.float64):
        pts = pts.astype(np.float64)
    if pts.ndim == 2 and pts.shape[1] == 2:
        pts = np.ascontiguousarray(np.c_[pts, np.zeros(len(pts))])
    return Mesh.from_cells(
        pts,
        cat(conn, np.int64),
        cat(offsets, np.int64),
        cat(types, np.uint8),
        point_data=_fields(m.point_data),
        cell_data=cell_data,
    )

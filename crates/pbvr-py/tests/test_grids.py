"""Structured grids (issue 26, readers): image data, rectilinear and structured grids written by
PyVista/VTK load with the points, cells and field ranges VTK reports, and draw the very pictures
of the same grid cast to a `.vtu` of hexahedra (PyVista's `cast_to_unstructured_grid`) in paper
and physical mode and with the ray caster; blanked cells draw nothing; parallel image data
(`.pvti`) loads its pieces; PolyData is refused with a sentence saying what pbvr renders."""

import numpy as np
import pytest
import pyvista as pv  # scripts/test.sh installs it: a missing PyVista fails, never skips
from vtkmodules import vtkImagingCore, vtkIOParallelXML

import pbvr


def field(points):
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    return np.exp(-((x - 1.6) ** 2 + (y - 1.0) ** 2 + (z - 0.8) ** 2)) + 0.3 * np.sin(3 * x)


def image():
    g = pv.ImageData(dimensions=(9, 8, 7), spacing=(0.4, 0.3, 0.25), origin=(0.1, -0.2, 0.3))
    g.point_data["f"] = field(g.points)
    g.cell_data["c"] = np.linspace(0.0, 1.0, g.n_cells)
    return g


def rectilinear():
    x = np.array([0.0, 0.1, 0.35, 0.8, 1.4, 2.2, 3.0])
    y = np.array([0.0, 0.5, 0.7, 1.6, 2.0])
    z = np.array([0.0, 0.2, 0.3, 0.9, 1.5, 1.6])
    g = pv.RectilinearGrid(x, y, z)
    g.point_data["f"] = field(g.points)
    g.cell_data["c"] = np.cos(np.arange(g.n_cells, dtype=float))
    return g


def bent():
    """A curvilinear block bent about the z axis."""
    r, t, z = np.meshgrid(np.linspace(1.0, 2.0, 6), np.linspace(0.0, 1.4, 9), np.linspace(0.0, 1.0, 5), indexing="ij")
    g = pv.StructuredGrid(r * np.cos(t), r * np.sin(t) + 0.3 * z, z)
    g.point_data["f"] = field(g.points)
    g.cell_data["c"] = np.linspace(-1.0, 1.0, g.n_cells)
    return g


CASES = [("vti", image), ("vtr", rectilinear), ("vts", bent)]


@pytest.mark.parametrize("ext,make", CASES)
def test_grid_loads_as_vtk_reports_and_draws_its_vtu(tmp_path, ext, make):
    g = make()
    g.save(tmp_path / f"g.{ext}")
    g.cast_to_unstructured_grid().save(tmp_path / "g.vtu")
    a = pbvr.read(tmp_path / f"g.{ext}")
    b = pbvr.read(tmp_path / "g.vtu")
    assert a.n_points == g.n_points
    assert a.n_tetrahedra == 6 * g.n_cells
    np.testing.assert_allclose(a.points, g.points, rtol=0, atol=1e-6)
    for name, data in [("f", g.point_data["f"]), ("c", g.cell_data["c"])]:
        lo, hi = a.field(name).min(), a.field(name).max()
        assert (lo, hi) == pytest.approx((data.min(), data.max()), rel=1e-6, abs=1e-6), name
    np.testing.assert_array_equal(a.tetrahedra, b.tetrahedra)
    args = dict(size=(64, 48))
    for kw in [dict(particles=200000), dict(mode="physical", ensembles=2), dict(method="raycast")]:
        for f in ["f", "c"]:
            x, y = pbvr.render(a, field=f, **args, **kw), pbvr.render(b, field=f, **args, **kw)
            assert x.array.any(), f"{ext} {f} {kw}: blank"
            np.testing.assert_array_equal(x.array, y.array, err_msg=f"{ext} {f} {kw}")


@pytest.mark.parametrize("ext,make", CASES)
def test_physical_mode_converges_on_grids(ext, make, tmp_path):
    g = make()
    g.save(tmp_path / f"g.{ext}")
    m = pbvr.read(tmp_path / f"g.{ext}")
    for f in ["f", "c"]:
        tf = {"opacity_points": [float(m.field(f).min()), 0.0, float(m.field(f).max()), 0.6]}
        ref = pbvr.render(m, field=f, size=(96, 72), method="raycast", transfer_function=tf)
        pic = pbvr.render(m, field=f, size=(96, 72), mode="physical", ensembles=16, transfer_function=tf)
        psnr = pbvr.compare(pic, ref)["psnr"]
        assert psnr >= 30.0, f"{ext} {f}: {psnr:.1f} dB at 16 ensembles"


def test_blanked_cells_draw_nothing(tmp_path):
    g = image()
    hidden = list(range(0, g.n_cells, 3))
    ghost = np.zeros(g.n_cells, dtype=np.uint8)
    ghost[hidden] = 32  # vtkDataSetAttributes::HIDDENCELL, as vtkImageData::BlankCell sets it
    g.cell_data["vtkGhostType"] = ghost
    g.save(tmp_path / "h.vti")
    m = pbvr.read(tmp_path / "h.vti")
    assert m.n_tetrahedra == 6 * (g.n_cells - len(hidden))
    assert "vtkGhostType" not in m.fields
    assert any("hidden" in n for n in m.report["notes"]), m.report


def test_parallel_image_data_loads_its_pieces(tmp_path):
    """VTK's wavelet source streamed into 4 pieces of sub-extents: assembled by their extents, the
    grid VTK's own reader gives, and the single-file picture."""
    io = vtkIOParallelXML
    src = vtkImagingCore.vtkRTAnalyticSource()
    src.SetWholeExtent(0, 12, 0, 10, 0, 8)
    w = io.vtkXMLPImageDataWriter()
    w.SetInputConnection(src.GetOutputPort())
    w.SetFileName(str(tmp_path / "p.pvti"))
    w.SetNumberOfPieces(4)
    w.SetStartPiece(0)
    w.SetEndPiece(3)
    assert w.Write() == 1
    sources = (tmp_path / "p.pvti").read_text().count("Source=")
    assert sources == 4
    vtk_grid = pv.read(tmp_path / "p.pvti")
    m = pbvr.read(tmp_path / "p.pvti")
    assert (m.n_points, m.n_tetrahedra) == (vtk_grid.n_points, 6 * vtk_grid.n_cells)
    r = vtk_grid.point_data["RTData"]
    assert (m.field("RTData").min(), m.field("RTData").max()) == pytest.approx((r.min(), r.max()), rel=1e-6)
    vtk_grid.save(tmp_path / "whole.vti")
    one = pbvr.read(tmp_path / "whole.vti")
    np.testing.assert_array_equal(m.tetrahedra, one.tetrahedra)
    args = dict(field="RTData", size=(64, 48), particles=200000)
    np.testing.assert_array_equal(pbvr.render(m, **args).array, pbvr.render(one, **args).array)


def test_polydata_is_refused_with_what_pbvr_renders(tmp_path):
    pv.Sphere().save(tmp_path / "s.vtp")
    with pytest.raises(pbvr.Error, match="is a surface.*pbvr renders volumes"):
        pbvr.read(tmp_path / "s.vtp")


def test_numpy_images_and_pyvista_grids_are_the_files(tmp_path):
    g = image()
    g.save(tmp_path / "g.vti")
    from_file = pbvr.read(tmp_path / "g.vti")
    values = g.point_data["f"].reshape(g.dimensions, order="F")
    m = pbvr.Mesh.from_image(values, spacing=g.spacing, origin=g.origin, name="f")
    np.testing.assert_allclose(m.points, from_file.points, rtol=0, atol=1e-6)
    np.testing.assert_array_equal(m.tetrahedra, from_file.tetrahedra)
    args = dict(field="f", size=(64, 48), particles=200000)
    want = pbvr.render(from_file, **args).array
    np.testing.assert_array_equal(pbvr.render(m, **args).array, want)
    np.testing.assert_array_equal(pbvr.render(pbvr.from_pyvista(g), **args).array, want)
    with pytest.raises(pbvr.ArrayError, match="3-D array"):
        pbvr.Mesh.from_image(np.zeros((4, 4)))
    # A uint8 label volume.
    labels = (values > values.mean()).astype(np.uint8) * 200
    lab = pbvr.Mesh.from_image(labels, name="labels")
    assert (lab.field("labels").min(), lab.field("labels").max()) == (0, 200)
    # PyVista's ghost array hides cells there too.
    ghost = np.zeros(g.n_cells, dtype=np.uint8)
    ghost[::2] = 32
    g.cell_data["vtkGhostType"] = ghost
    h = pbvr.from_pyvista(g)
    assert h.n_tetrahedra == 6 * (g.n_cells - len(ghost[::2]))
    assert "vtkGhostType" not in h.fields


@pytest.mark.parametrize("ext,make", CASES)
@pytest.mark.parametrize("binary", [True, False])
def test_legacy_structured_datasets_are_their_xml_files(tmp_path, ext, make, binary):
    """STRUCTURED_POINTS, RECTILINEAR_GRID and STRUCTURED_GRID (ASCII and BINARY, written by
    PyVista's legacy writer) load as the XML file of the same grid does."""
    g = make()
    g.save(tmp_path / f"g.{ext}")
    g.save(tmp_path / "g.vtk", binary=binary)
    a, b = pbvr.read(tmp_path / "g.vtk"), pbvr.read(tmp_path / f"g.{ext}")
    assert "legacy VTK" in a.report["format"], a.report
    np.testing.assert_allclose(a.points, b.points, rtol=1e-6, atol=1e-6)
    np.testing.assert_array_equal(a.tetrahedra, b.tetrahedra)
    for f in ["f", "c"]:
        np.testing.assert_allclose(a.field(f), b.field(f), rtol=1e-6, atol=1e-6, err_msg=f)

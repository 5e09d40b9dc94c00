//! `pbvr._pbvr`: the Rust half of the Python package `pbvr` (PyO3). It is a thin
//! layer over `pbvr_core`'s library API: numpy arrays are borrowed (never copied
//! on the Python side) and converted once into [`MeshArrays`], which
//! `pbvr_core::from_arrays` validates and splits exactly as a file's arrays;
//! defaults come from `pbvr_core::scene::defaults`, overrides from
//! [`pbvr_core::Overrides`]; errors become subclasses of `pbvr.Error` carrying
//! the core's (the CLI's) message. The GIL is released while loading, converting
//! and rendering, and a render waits on a worker thread so that Ctrl-C (Python's
//! signal check) cancels it through [`Control::cancel`].
//!
//! The public Python API (docstrings, defaults of keyword arguments, PyVista and
//! meshio conversion) is in `python/pbvr/__init__.py`; stubs in `__init__.pyi`.

use numpy::prelude::*;
use numpy::{PyArray1, PyArray2, PyArrayDyn, PyUntypedArray};
use pbvr_core::backend::CpuBackend;
use pbvr_core::compare::{self, Rgb8};
use pbvr_core::scene::{defaults, SceneSpec};
use pbvr_core::{Control, FieldArray, Frame, MeshArrays, Overrides, Picture, Scene};
use pyo3::exceptions::{PyException, PyKeyboardInterrupt};
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use std::sync::Arc;

/// The web module built in by `build.rs` (`MODULE`: glue, wasm, digest — or None).
mod web_module {
    include!(concat!(env!("OUT_DIR"), "/web_module.rs"));
}

pyo3::create_exception!(pbvr, Error, PyException, "Base of every exception pbvr raises.");
pyo3::create_exception!(pbvr, IoError, Error, "A file could not be read or written.");
pyo3::create_exception!(
    pbvr,
    ParseError,
    Error,
    "A mesh file (or arrays) is malformed: names the file, section and fault."
);
pyo3::create_exception!(
    pbvr,
    InvalidMeshError,
    Error,
    "Mesh content is invalid (index out of range, NaN, wrong length)."
);
pyo3::create_exception!(pbvr, ArrayError, Error, "A numpy array has the wrong type, shape or layout.");
pyo3::create_exception!(pbvr, FieldError, Error, "No field of that name in the mesh.");
pyo3::create_exception!(pbvr, SceneError, Error, "A scene key is missing or has a bad value.");
pyo3::create_exception!(pbvr, RefusedError, Error, "A request the renderer refuses (bad knob, absurd budget).");
pyo3::create_exception!(pbvr, BackendError, Error, "A backend failed or is not available.");
pyo3::create_exception!(pbvr, InternalError, Error, "A bug in pbvr: please report it.");

/// The core's error as the matching Python exception, with the core's message.
fn err(e: pbvr_core::Error) -> PyErr {
    use pbvr_core::Error as E;
    let msg = e.to_string();
    match e {
        E::Io { .. } => IoError::new_err(msg),
        E::Parse { .. } => ParseError::new_err(msg),
        E::Invalid(_) => InvalidMeshError::new_err(msg),
        E::MissingField { .. } => FieldError::new_err(msg),
        E::Scene { .. } | E::Derived { .. } => SceneError::new_err(msg),
        E::Refused(_) => RefusedError::new_err(msg),
        E::Cancelled => PyKeyboardInterrupt::new_err("render cancelled"),
        E::Backend { .. } => BackendError::new_err(msg),
        _ => InternalError::new_err(msg),
    }
}

fn array_err(msg: impl Into<String>) -> PyErr {
    ArrayError::new_err(msg.into())
}

/// A numpy array checked for a dtype among `dtypes` (names), a shape (`None` = any length)
/// and C order; `what` names it in messages.
fn checked<'py>(
    obj: &Bound<'py, PyAny>,
    what: &str,
    dtypes: &[&str],
    shape: &[Option<usize>],
) -> PyResult<(Bound<'py, PyUntypedArray>, String)> {
    let a = obj.cast::<PyUntypedArray>().map_err(|_| {
        array_err(format!(
            "{what} must be a numpy array, got {}",
            obj.get_type().name().map(|n| n.to_string()).unwrap_or_default()
        ))
    })?;
    let order = a.dtype().getattr("byteorder")?.extract::<String>()?;
    let name = a.dtype().getattr("name")?.extract::<String>()?;
    if !dtypes.contains(&name.as_str()) {
        return Err(array_err(format!("{what} must have dtype {}, got {name}", dtypes.join(" or "))));
    }
    let foreign = if cfg!(target_endian = "little") { ">" } else { "<" };
    if order == foreign {
        return Err(array_err(format!("{what} must be in native byte order, got {name} with byte order '{order}'")));
    }
    let sh = a.shape();
    let ok = sh.len() == shape.len() && sh.iter().zip(shape).all(|(&n, want)| want.is_none_or(|w| w == n));
    if !ok {
        let want: Vec<String> = shape.iter().map(|s| s.map_or("n".to_string(), |n| n.to_string())).collect();
        return Err(array_err(format!("{what} must have shape ({}), got {sh:?}", want.join(", "))));
    }
    if !a.is_c_contiguous() {
        return Err(array_err(format!(
            "{what} must be C-contiguous (a strided view was given: pass numpy.ascontiguousarray({what}))"
        )));
    }
    Ok((a.clone(), name))
}

/// The values of a C-contiguous numeric array as f64 (the one conversion), GIL released.
fn to_f64(py: Python<'_>, a: &Bound<'_, PyUntypedArray>, dtype: &str) -> PyResult<Vec<f64>> {
    macro_rules! conv {
        ($t:ty) => {{
            let r = a.cast::<PyArrayDyn<$t>>()?.try_readonly().map_err(|e| array_err(e.to_string()))?;
            let s = r.as_slice().map_err(|e| array_err(e.to_string()))?;
            Ok(py.detach(|| s.iter().map(|&v| v as f64).collect()))
        }};
    }
    match dtype {
        "float64" => conv!(f64),
        "float32" => conv!(f32),
        "int64" => conv!(i64),
        "int32" => conv!(i32),
        other => Err(array_err(format!("unsupported dtype {other}"))),
    }
}

/// Integer indices as i64, GIL released.
fn to_i64(py: Python<'_>, a: &Bound<'_, PyUntypedArray>, dtype: &str) -> PyResult<Vec<i64>> {
    macro_rules! conv {
        ($t:ty) => {{
            let r = a.cast::<PyArrayDyn<$t>>()?.try_readonly().map_err(|e| array_err(e.to_string()))?;
            let s = r.as_slice().map_err(|e| array_err(e.to_string()))?;
            Ok(py.detach(|| s.iter().map(|&v| v as i64).collect()))
        }};
    }
    match dtype {
        "int64" => conv!(i64),
        "int32" => conv!(i32),
        "uint32" => conv!(u32),
        "uint8" => conv!(u8),
        other => Err(array_err(format!("unsupported dtype {other}"))),
    }
}

const FLOATS: [&str; 2] = ["float32", "float64"];
const FIELD_TYPES: [&str; 4] = ["float32", "float64", "int32", "int64"];
const INDEX_TYPES: [&str; 2] = ["int32", "int64"];

/// Fields from a `{name: array}` dict; each array has `tuples` rows (1-D, or 2-D with components).
fn fields(py: Python<'_>, data: Option<&Bound<'_, PyAny>>, tuples: usize, what: &str) -> PyResult<Vec<FieldArray>> {
    let mut out = Vec::new();
    let Some(d) = data else { return Ok(out) };
    if d.is_none() {
        return Ok(out);
    }
    let d = d
        .cast::<pyo3::types::PyDict>()
        .map_err(|_| array_err(format!("{what} must be a dict of name: numpy array")))?;
    for (k, v) in d.iter() {
        let name: String = k.extract().map_err(|_| array_err(format!("{what} keys must be strings")))?;
        let label = format!("{what}['{name}']");
        let nd = v.cast::<PyUntypedArray>().map(|a| a.ndim()).unwrap_or(0);
        let shape: Vec<Option<usize>> = if nd == 2 { vec![Some(tuples), None] } else { vec![Some(tuples)] };
        let (a, dt) = checked(&v, &label, &FIELD_TYPES, &shape)?;
        let components = if nd == 2 { a.shape()[1] } else { 1 };
        if components == 0 {
            return Err(array_err(format!("{label} has 0 components")));
        }
        out.push(FieldArray { name, components, values: to_f64(py, &a, &dt)? });
    }
    Ok(out)
}

/// Points as `[f64; 3]` from an `(n, 3)` float array.
fn points(py: Python<'_>, obj: &Bound<'_, PyAny>) -> PyResult<Vec<[f64; 3]>> {
    let (a, dt) = checked(obj, "points", &FLOATS, &[None, Some(3)])?;
    let flat = to_f64(py, &a, &dt)?;
    Ok(py.detach(|| flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()))
}

/// A validated tetrahedral mesh (from a file, numpy arrays, PyVista or meshio).
#[pyclass(module = "pbvr", frozen)]
pub struct Mesh {
    mesh: Arc<pbvr_core::Mesh>,
    report: serde_json::Value,
    cells_in: usize,
}

fn report_json(r: &pbvr_core::LoadReport) -> serde_json::Value {
    serde_json::json!({
        "format": r.format,
        "cells_in": r.cells_in,
        "skipped_cells": r.skipped_cells,
        "inverted_fixed": r.inverted_fixed,
        "degenerate_dropped": r.degenerate_dropped,
        "notes": r.notes,
        "load_seconds": r.load_seconds,
        "series": r.series.as_ref().map(|s| s.iter().map(|(t, p)| (t, p.display().to_string())).collect::<Vec<_>>()),
    })
}

impl Mesh {
    fn from_loaded(l: pbvr_core::Loaded) -> Mesh {
        let cells_in = l.report.cells_in.values().sum();
        Mesh { report: report_json(&l.report), mesh: Arc::new(l.mesh), cells_in }
    }

    fn build(py: Python<'_>, raw: MeshArrays) -> PyResult<Mesh> {
        let t = std::time::Instant::now();
        let mut l = py.detach(|| pbvr_core::from_arrays(raw)).map_err(err)?;
        l.report.load_seconds = t.elapsed().as_secs_f64();
        Ok(Mesh::from_loaded(l))
    }
}

#[pymethods]
impl Mesh {
    /// Mesh(points, tetrahedra, point_data=None, cell_data=None)
    ///
    /// A mesh from numpy arrays: `points` (n, 3) float32/float64, `tetrahedra` (m, 4)
    /// int32/int64, `point_data` / `cell_data` dicts of (n,) or (n, k) arrays. Validated
    /// exactly like a file (indices, NaN coordinates, field lengths; inverted tetrahedra
    /// re-oriented, zero-volume ones dropped). Raises `pbvr.ArrayError` for a wrong dtype,
    /// shape or layout, `pbvr.ParseError` for bad content.
    #[new]
    #[pyo3(signature = (points, tetrahedra, point_data=None, cell_data=None))]
    fn new(
        py: Python<'_>,
        points: &Bound<'_, PyAny>,
        tetrahedra: &Bound<'_, PyAny>,
        point_data: Option<&Bound<'_, PyAny>>,
        cell_data: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Mesh> {
        let pts = self::points(py, points)?;
        let (t, dt) = checked(tetrahedra, "tetrahedra", &INDEX_TYPES, &[None, Some(4)])?;
        let ncells = t.shape()[0];
        let connectivity = to_i64(py, &t, &dt)?;
        let point_fields = fields(py, point_data, pts.len(), "point_data")?;
        let cell_fields = fields(py, cell_data, ncells, "cell_data")?;
        let raw = MeshArrays {
            points: pts,
            connectivity,
            offsets: (1..=ncells).map(|i| 4 * i).collect(),
            types: vec![10; ncells],
            point_fields,
            cell_fields,
            ..Default::default()
        };
        Mesh::build(py, raw)
    }

    /// Mesh.from_cells(points, connectivity, offsets, types, point_data=None, cell_data=None)
    ///
    /// A mesh from VTK-style cells of any type: `connectivity` (flat int32/int64),
    /// `offsets` (one end per cell, VTK XML convention; a leading 0 as in VTK 9 /
    /// PyVista's `grid.offset` is accepted when it has one entry more than `types`),
    /// `types` VTK cell type codes (uint8). Volume cells are split into tetrahedra
    /// exactly as the file readers do; cell data has one tuple per given cell.
    #[staticmethod]
    #[pyo3(signature = (points, connectivity, offsets, types, point_data=None, cell_data=None))]
    fn from_cells(
        py: Python<'_>,
        points: &Bound<'_, PyAny>,
        connectivity: &Bound<'_, PyAny>,
        offsets: &Bound<'_, PyAny>,
        types: &Bound<'_, PyAny>,
        point_data: Option<&Bound<'_, PyAny>>,
        cell_data: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<Mesh> {
        let pts = self::points(py, points)?;
        let (c, dt) = checked(connectivity, "connectivity", &INDEX_TYPES, &[None])?;
        let connectivity = to_i64(py, &c, &dt)?;
        let (ty, dt) = checked(types, "types", &["uint8"], &[None])?;
        let types: Vec<u8> = to_i64(py, &ty, &dt)?.into_iter().map(|t| t as u8).collect();
        let (o, dt) = checked(offsets, "offsets", &INDEX_TYPES, &[None])?;
        let mut offs = to_i64(py, &o, &dt)?;
        if offs.len() == types.len() + 1 && offs.first() == Some(&0) {
            offs.remove(0);
        }
        if offs.len() != types.len() {
            return Err(array_err(format!("offsets has {} entries for {} cell types", offs.len(), types.len())));
        }
        if let Some(bad) = offs.iter().find(|&&v| v < 0) {
            return Err(array_err(format!("offsets must not be negative, got {bad}")));
        }
        let ncells = types.len();
        let raw = MeshArrays {
            point_fields: fields(py, point_data, pts.len(), "point_data")?,
            cell_fields: fields(py, cell_data, ncells, "cell_data")?,
            points: pts,
            connectivity,
            offsets: offs.into_iter().map(|v| v as usize).collect(),
            types,
            ..Default::default()
        };
        Mesh::build(py, raw)
    }

    /// Mesh.from_image(array, spacing=(1, 1, 1), origin=(0, 0, 0), name="values")
    ///
    /// A mesh of the regular grid whose point values are the 3-D numpy `array`, indexed
    /// `array[i, j, k]` as PyVista's `grid.point_data[...].reshape(grid.dimensions, order="F")`
    /// (point (i, j, k) at `origin + (i, j, k) * spacing`): the cells those of the same grid
    /// read from a `.vti` (pbvr_core::io::grid), so the pictures are that file's.
    #[staticmethod]
    #[pyo3(signature = (array, spacing=(1.0, 1.0, 1.0), origin=(0.0, 0.0, 0.0), name="values"))]
    fn from_image(
        py: Python<'_>,
        array: &Bound<'_, PyAny>,
        spacing: (f64, f64, f64),
        origin: (f64, f64, f64),
        name: &str,
    ) -> PyResult<Mesh> {
        let np = py.import("numpy")?;
        let a = np.call_method1("asarray", (array,))?;
        let shape: Vec<usize> = a.getattr("shape")?.extract()?;
        let [nx, ny, nz] = <[usize; 3]>::try_from(shape.as_slice())
            .map_err(|_| array_err(format!("from_image needs a 3-D array, got shape {shape:?}")))?;
        let flat = a.call_method1("ravel", ("F",))?.call_method1("astype", ("float64",))?;
        let flat = np.call_method1("ascontiguousarray", (flat,))?;
        let (f, dt) = checked(&flat, "array", &["float64"], &[None])?;
        let values = to_f64(py, &f, &dt)?;
        let ext = |n: usize| (n as i64 - 1).max(0);
        let grid = pbvr_core::io::grid::Grid {
            extent: [0, ext(nx), 0, ext(ny), 0, ext(nz)],
            positions: pbvr_core::io::grid::Positions::Image {
                origin: [origin.0, origin.1, origin.2],
                spacing: [spacing.0, spacing.1, spacing.2],
                direction: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            },
        };
        let field = FieldArray { name: name.to_string(), components: 1, values };
        let raw = grid.into_raw("(image)", vec![field], Vec::new()).map_err(err)?;
        Mesh::build(py, raw)
    }

    /// What the load did, as a dict (format, cells_in by VTK type name, skipped_cells,
    /// inverted_fixed, degenerate_dropped, notes, load_seconds, series).
    #[getter]
    fn report(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        json_to_py(py, &self.report)
    }

    /// Number of points.
    #[getter]
    fn n_points(&self) -> usize {
        self.mesh.points.len()
    }

    /// Number of tetrahedra (after splitting).
    #[getter]
    fn n_tetrahedra(&self) -> usize {
        self.mesh.tets.len()
    }

    /// Cells given (before splitting), summed over `report["cells_in"]`.
    #[getter]
    fn n_cells_in(&self) -> usize {
        self.cells_in
    }

    /// Sum of the tetrahedra's volumes.
    #[getter]
    fn volume(&self) -> f64 {
        self.mesh.total_volume
    }

    /// Bounds as (xmin, xmax, ymin, ymax, zmin, zmax), as VTK.
    #[getter]
    fn bounds(&self) -> [f64; 6] {
        self.mesh.bounds.vtk_bounds()
    }

    /// Fields as a list of dicts (name, location "point"/"cell", components, min, max).
    #[getter]
    fn fields(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        let v: Vec<serde_json::Value> = self
            .mesh
            .fields
            .iter()
            .map(|f| {
                serde_json::json!({"name": f.name, "location": match f.location {
                    pbvr_core::Location::Point => "point", pbvr_core::Location::Cell => "cell" },
                    "components": f.components, "min": f.min, "max": f.max})
            })
            .collect();
        json_to_py(py, &serde_json::Value::Array(v))
    }

    /// Point coordinates as a new (n, 3) float32 array (the mesh stores f32).
    #[getter]
    fn points<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let flat: Vec<f32> = self.mesh.points.iter().flatten().copied().collect();
        PyArray1::from_vec(py, flat).reshape([self.mesh.points.len(), 3])
    }

    /// Tetrahedra as a new (m, 4) int64 array, each positively oriented.
    #[getter]
    fn tetrahedra<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<i64>>> {
        let flat: Vec<i64> = self.mesh.tets.iter().flatten().map(|i| i as i64).collect();
        PyArray1::from_vec(py, flat).reshape([self.mesh.tets.len(), 4])
    }

    /// The values of field `name` (per point, or per tetrahedron for cell data) as a new
    /// float32 array of shape (n,) or (n, components); derived names `NAME_magnitude` and
    /// `NAME_k` work as in scenes.
    fn field<'py>(&self, py: Python<'py>, name: &str) -> PyResult<Bound<'py, PyAny>> {
        let f = self.mesh.field(name).map_err(err)?;
        let n = f.values.len() / f.components.max(1);
        let a = PyArray1::from_vec(py, f.values.clone());
        if f.components == 1 {
            Ok(a.into_any())
        } else {
            Ok(a.reshape([n, f.components])?.into_any())
        }
    }

    /// The mesh as the notebook widget sends it (`pbvr_core::io::wire`): the header's JSON
    /// text and one `bytes` per array (points, tetrahedra, cell ids if any, fields).
    fn _wire<'py>(&self, py: Python<'py>) -> (String, Vec<Bound<'py, PyBytes>>) {
        let (header, buffers) = py.detach(|| pbvr_core::io::wire::encode(&self.mesh, self.cells_in));
        (header, buffers.iter().map(|b| PyBytes::new(py, b)).collect())
    }

    /// This mesh as a `pyvista.UnstructuredGrid` of its tetrahedra with its fields (needs PyVista).
    fn to_pyvista<'py>(slf: &Bound<'py, Self>) -> PyResult<Bound<'py, PyAny>> {
        slf.py().import("pbvr._convert")?.getattr("to_pyvista")?.call1((slf,))
    }

    fn __repr__(&self) -> String {
        let names: Vec<&str> = self.mesh.fields.iter().map(|f| f.name.as_str()).collect();
        format!(
            "pbvr.Mesh({} points, {} tetrahedra, fields [{}])",
            self.mesh.points.len(),
            self.mesh.tets.len(),
            names.join(", ")
        )
    }
}

/// A rendered picture: `array` (h, w, 3) uint8, `stats`, `save`, `_repr_png_`.
#[pyclass(module = "pbvr", frozen)]
pub struct Image {
    picture: Picture,
    stats: serde_json::Value,
}

#[pymethods]
impl Image {
    /// Image(array): a picture from a (height, width, 3) uint8 array, row 0 at the top (its
    /// `array` gives it back); `stats` is empty.
    #[new]
    fn new(py: Python<'_>, array: &Bound<'_, PyAny>) -> PyResult<Image> {
        if array.cast::<PyUntypedArray>().is_err() {
            return Err(array_err("Image(array) takes a (height, width, 3) uint8 numpy array"));
        }
        let rgb = rgb8(py, array, "array")?;
        let picture = Picture::from_rgb8(rgb.width, rgb.height, &rgb.data)
            .ok_or_else(|| InternalError::new_err("Image: the array's bytes do not fill its shape"))?;
        Ok(Image { picture, stats: serde_json::json!({}) })
    }

    /// Image._from_png(data): the picture of PNG bytes (the notebook widget's pictures).
    #[staticmethod]
    fn _from_png(data: &[u8]) -> PyResult<Image> {
        let img = image::load_from_memory_with_format(data, image::ImageFormat::Png)
            .map_err(|e| ParseError::new_err(format!("not a PNG picture: {e}")))?
            .to_rgb8();
        let picture = Picture::from_rgb8(img.width(), img.height(), img.as_raw())
            .ok_or_else(|| InternalError::new_err("PNG decoding gave a short image"))?;
        Ok(Image { picture, stats: serde_json::json!({}) })
    }

    /// The pixels as a new numpy (height, width, 3) uint8 array, row 0 at the top
    /// (the bytes `save` writes).
    #[getter]
    fn array<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let (w, h) = (self.picture.width as usize, self.picture.height as usize);
        Ok(PyArray1::from_vec(py, self.picture.to_rgb8()).reshape([h, w, 3])?.into_any())
    }

    /// The linear RGB pixels before 8-bit rounding, (height, width, 3) float32.
    #[getter]
    fn pixels<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        let (w, h) = (self.picture.width as usize, self.picture.height as usize);
        let flat: Vec<f32> = self.picture.pixels.iter().flatten().copied().collect();
        Ok(PyArray1::from_vec(py, flat).reshape([h, w, 3])?.into_any())
    }

    /// Width in pixels.
    #[getter]
    fn width(&self) -> u32 {
        self.picture.width
    }

    /// Height in pixels.
    #[getter]
    fn height(&self) -> u32 {
        self.picture.height
    }

    /// The render statistics as a dict (the keys of `pbvr render --json`).
    #[getter]
    fn stats(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        json_to_py(py, &self.stats)
    }

    /// Writes an 8-bit RGB PNG (the same bytes as `pbvr render -o`).
    fn save(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        py.detach(|| self.picture.save_png(&path)).map_err(err)
    }

    /// PNG bytes, for Jupyter's rich display.
    fn _repr_png_<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyBytes>> {
        let mut buf = Vec::new();
        let rgb = self.picture.to_rgb8();
        image::codecs::png::PngEncoder::new(&mut buf)
            .write_image_bytes(&rgb, self.picture.width, self.picture.height)
            .map_err(|e| InternalError::new_err(format!("PNG encoding failed: {e}")))?;
        Ok(PyBytes::new(py, &buf))
    }

    fn __repr__(&self) -> String {
        format!("pbvr.Image({}x{})", self.picture.width, self.picture.height)
    }
}

/// Encodes RGB bytes through the `image` crate's PNG encoder.
trait PngBytes {
    fn write_image_bytes(self, rgb: &[u8], w: u32, h: u32) -> image::ImageResult<()>;
}

impl<W: std::io::Write> PngBytes for image::codecs::png::PngEncoder<W> {
    fn write_image_bytes(self, rgb: &[u8], w: u32, h: u32) -> image::ImageResult<()> {
        use image::ImageEncoder;
        self.write_image(rgb, w, h, image::ExtendedColorType::Rgb8)
    }
}

/// A scene file (docs/scene.md) in memory; keys as attributes (dicts), each set
/// checked by the scene parser.
#[pyclass(module = "pbvr", name = "Scene")]
pub struct PyScene {
    scene: Scene,
}

impl PyScene {
    fn json(&self) -> serde_json::Value {
        let mesh = self.scene.mesh.as_ref().map(|m| m.display().to_string());
        let mut v = defaults::to_json(&self.scene, mesh.as_deref().unwrap_or(""));
        if mesh.is_none() {
            v.as_object_mut().map(|m| m.remove("mesh"));
        }
        v
    }

    fn set_key(&mut self, key: &str, value: &str) -> PyResult<()> {
        let v: serde_json::Value =
            serde_json::from_str(value).map_err(|e| SceneError::new_err(format!("scene: key '{key}': {e}")))?;
        let mut j = self.json();
        match v {
            serde_json::Value::Null => {
                j.as_object_mut().map(|m| m.remove(key));
            }
            v => j[key] = v,
        }
        self.scene = Scene::parse(&j.to_string(), Path::new(".")).map_err(err)?;
        Ok(())
    }

    /// Block `key` of the scene as Python objects (None when absent).
    fn block(&self, py: Python<'_>, key: &str) -> PyResult<Py<PyAny>> {
        json_to_py(py, self.json().get(key).unwrap_or(&serde_json::Value::Null))
    }

    /// Replaces block `key` with `value` (converted to JSON), checked by the scene parser.
    fn set_block(&mut self, key: &str, value: &Bound<'_, PyAny>) -> PyResult<()> {
        let text: String = value.py().import("pbvr._convert")?.getattr("_dumps")?.call1((value, key))?.extract()?;
        self.set_key(key, &text)
    }
}

#[pymethods]
impl PyScene {
    /// Scene.load(path): reads a scene file (the mesh path is resolved against its folder).
    #[staticmethod]
    fn load(py: Python<'_>, path: PathBuf) -> PyResult<PyScene> {
        Ok(PyScene { scene: py.detach(|| Scene::load(&path)).map_err(err)? })
    }

    /// Scene.parse(text, base="."): a scene from JSON text; a relative mesh path is joined to `base`.
    #[staticmethod]
    #[pyo3(signature = (text, base=PathBuf::from(".")))]
    fn parse(text: &str, base: PathBuf) -> PyResult<PyScene> {
        Ok(PyScene { scene: Scene::parse(text, &base).map_err(err)? })
    }

    /// Scene.for_mesh(mesh, partial="{}"): completes a partial scene (JSON text, any block or
    /// key left out) with the defaults of `mesh`, as `pbvr render` does (SceneSpec::complete).
    #[staticmethod]
    #[pyo3(signature = (mesh, partial="{}"))]
    fn for_mesh(mesh: &Mesh, partial: &str) -> PyResult<PyScene> {
        let spec = SceneSpec::parse(partial, Path::new(".")).map_err(err)?;
        let m = with_derived(mesh.mesh.clone(), &spec)?;
        Ok(PyScene { scene: spec.complete(&m, mesh.cells_in, None).map_err(err)?.0 })
    }

    /// The whole scene as JSON text (every key written, colours as rgb_points).
    fn to_json(&self) -> String {
        serde_json::to_string_pretty(&self.json()).unwrap_or_default()
    }

    /// Writes the scene file (every key; the mesh path absolute as resolved).
    fn save(&self, path: PathBuf) -> PyResult<()> {
        std::fs::write(&path, self.to_json() + "\n")
            .map_err(|e| err(pbvr_core::Error::Io { path: path.clone(), source: e }))
    }

    /// Replaces top-level key `key` with JSON `value` (`null` removes it), checked by the parser.
    fn _set(&mut self, key: &str, value: &str) -> PyResult<()> {
        self.set_key(key, value)
    }

    /// Name of the field drawn. Setting it is checked by the scene parser.
    #[getter]
    fn field(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        self.block(py, "field")
    }

    #[setter(field)]
    fn set_field(&mut self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        self.set_block("field", value)
    }

    /// Mesh path (None for a mesh in memory). Setting it is checked by the scene parser.
    #[getter]
    fn mesh(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        self.block(py, "mesh")
    }

    #[setter(mesh)]
    fn set_mesh(&mut self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        self.set_block("mesh", value)
    }

    /// The `camera` block as a dict. Setting it is checked by the scene parser.
    #[getter]
    fn camera(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        self.block(py, "camera")
    }

    #[setter(camera)]
    fn set_camera(&mut self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        self.set_block("camera", value)
    }

    /// The `image` block as a dict (width, height, background). Setting it is checked by the scene parser.
    #[getter]
    fn image(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        self.block(py, "image")
    }

    #[setter(image)]
    fn set_image(&mut self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        self.set_block("image", value)
    }

    /// The `transfer_function` block as a dict (colours as rgb_points). Setting it is checked by the scene parser.
    #[getter]
    fn transfer_function(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        self.block(py, "transfer_function")
    }

    #[setter(transfer_function)]
    fn set_transfer_function(&mut self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        self.set_block("transfer_function", value)
    }

    /// The renderer's knobs (`pbvr` block) as a dict. Setting it is checked by the scene parser.
    #[getter]
    fn pbvr(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        self.block(py, "pbvr")
    }

    #[setter(pbvr)]
    fn set_pbvr(&mut self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        self.set_block("pbvr", value)
    }

    /// `color_field`: the field that colours the particles (None: `field`). Checked by the
    /// scene parser.
    #[getter]
    fn color_field(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        self.block(py, "color_field")
    }

    #[setter(color_field)]
    fn set_color_field(&mut self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        self.set_block("color_field", value)
    }

    /// `opacity_field`: the field the opacity (where particles are) comes from (None: `field`).
    #[getter]
    fn opacity_field(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        self.block(py, "opacity_field")
    }

    #[setter(opacity_field)]
    fn set_opacity_field(&mut self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        self.set_block("opacity_field", value)
    }

    /// The `shading` block as a dict, every key written (`enabled` false when the scene has
    /// none). Setting it is checked by the scene parser (a given block is on unless it says
    /// `"enabled": False`; None removes it).
    #[getter]
    fn shading(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        json_to_py(py, &self.scene.shading.to_json())
    }

    #[setter(shading)]
    fn set_shading(&mut self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        if value.is_none() {
            return self.set_key("shading", "null");
        }
        self.set_block("shading", value)
    }

    /// The `derived_fields` block as a dict (name -> expression; empty when none). Setting
    /// it is checked by the scene parser (syntax; the names when a mesh is drawn).
    #[getter]
    fn derived_fields(&self, py: Python<'_>) -> PyResult<Py<PyAny>> {
        match self.json().get("derived_fields") {
            Some(v) => json_to_py(py, v),
            None => Ok(pyo3::types::PyDict::new(py).into_any().unbind()),
        }
    }

    #[setter(derived_fields)]
    fn set_derived_fields(&mut self, value: &Bound<'_, PyAny>) -> PyResult<()> {
        if value.is_none() || value.cast::<pyo3::types::PyDict>().is_ok_and(|d| d.is_empty()) {
            return self.set_key("derived_fields", "null");
        }
        self.set_block("derived_fields", value)
    }

    fn __eq__(&self, other: &PyScene) -> bool {
        self.scene == other.scene
    }
}

/// A serde_json value as Python objects (dict, list, str, int, float, bool, None).
fn json_to_py(py: Python<'_>, v: &serde_json::Value) -> PyResult<Py<PyAny>> {
    use pyo3::types::{PyDict, PyList};
    use serde_json::Value as V;
    Ok(match v {
        V::Null => py.None(),
        V::Bool(b) => pyo3::types::PyBool::new(py, *b).to_owned().into_any().unbind(),
        V::Number(n) => match (n.as_i64(), n.as_u64()) {
            (Some(i), _) => i.into_pyobject(py)?.into_any().unbind(),
            (None, Some(u)) => u.into_pyobject(py)?.into_any().unbind(),
            _ => n.as_f64().unwrap_or(f64::NAN).into_pyobject(py)?.into_any().unbind(),
        },
        V::String(s) => s.into_pyobject(py)?.into_any().unbind(),
        V::Array(a) => {
            let l = PyList::empty(py);
            for x in a {
                l.append(json_to_py(py, x)?)?;
            }
            l.into_any().unbind()
        }
        V::Object(m) => {
            let d = PyDict::new(py);
            for (k, x) in m {
                d.set_item(k, json_to_py(py, x)?)?;
            }
            d.into_any().unbind()
        }
    })
}

/// Runs `job` on a worker thread with the GIL released, checking Python's signals from this
/// thread meanwhile: on Ctrl-C `cancel` is set, the worker stops at its next check and the
/// KeyboardInterrupt is raised (also when the job ran to its end: the ray caster does not
/// watch the flag, so there the interrupt comes when it is done).
fn interruptible<T: Send>(py: Python<'_>, job: impl FnOnce(&AtomicBool) -> pbvr_core::Result<T> + Send) -> PyResult<T> {
    let cancel = AtomicBool::new(false);
    let (result, interrupt) = py.detach(|| {
        std::thread::scope(|s| {
            let waiter = std::thread::current();
            let cancel = &cancel;
            let h = s.spawn(move || {
                let r = job(cancel);
                waiter.unpark();
                r
            });
            let mut interrupt: Option<PyErr> = None;
            while !h.is_finished() {
                std::thread::park_timeout(std::time::Duration::from_millis(50));
                if interrupt.is_none() && !h.is_finished() {
                    if let Err(e) = Python::attach(|py| py.check_signals()) {
                        cancel.store(true, std::sync::atomic::Ordering::Relaxed);
                        interrupt = Some(e);
                    }
                }
            }
            let r = h.join().unwrap_or_else(|_| Err(pbvr_core::Error::Internal("render thread panicked".into())));
            (r, interrupt)
        })
    });
    match (result, interrupt) {
        (_, Some(e)) => Err(e),
        (r, None) => r.map_err(err),
    }
}

/// Renders `scene` of `mesh` with `method` and `backend` on `threads` workers.
fn render_scene_of(
    py: Python<'_>,
    mesh: Arc<pbvr_core::Mesh>,
    scene: Scene,
    method: &str,
    backend: &str,
    threads: Option<usize>,
) -> PyResult<Image> {
    match backend {
        "cpu" | "auto" => {}
        "gpu" => {
            return Err(BackendError::new_err(
                "gpu backend: the GPU backend is not built into these Python bindings yet; use backend=\"cpu\" (or \"auto\")",
            ))
        }
        other => return Err(RefusedError::new_err(format!("backend must be one of cpu, gpu, auto, got '{other}'"))),
    }
    match method {
        "particles" => {
            let (pic, stats) = interruptible(py, |cancel| {
                pbvr_core::with_threads(threads, || {
                    let mut pic = Picture::filled(scene.camera.width, scene.camera.height, [0.0; 3]);
                    let control = Control { cancel: Some(cancel), ..Default::default() };
                    let stats = Frame::new(CpuBackend::default()).render_into(&mesh, &scene, control, &mut pic)?;
                    Ok((pic, stats))
                })
            })?;
            let mut v = serde_json::to_value(&stats).map_err(|e| InternalError::new_err(e.to_string()))?;
            v["method"] = serde_json::json!("particles");
            Ok(Image { picture: pic, stats: v })
        }
        "raycast" => {
            let (pic, stats, ms, n) = interruptible(py, |_| {
                pbvr_core::with_threads(threads, || {
                    let t = std::time::Instant::now();
                    let (pic, stats) = pbvr_core::raycast::render_with_progress(&mesh, &scene, &|_| {})?;
                    Ok((pic, stats, t.elapsed().as_secs_f64() * 1e3, rayon::current_num_threads()))
                })
            })?;
            let mut v = serde_json::to_value(&stats).map_err(|e| InternalError::new_err(e.to_string()))?;
            v["method"] = serde_json::json!("raycast");
            v["frame_ms"] = serde_json::json!(ms);
            v["threads"] = serde_json::json!(n);
            Ok(Image { picture: pic, stats: v })
        }
        other => Err(RefusedError::new_err(format!("method must be \"particles\" or \"raycast\", got \"{other}\""))),
    }
}

/// read(path) -> Mesh: loads any mesh file the CLI reads.
#[pyfunction]
fn read(py: Python<'_>, path: PathBuf) -> PyResult<Mesh> {
    Ok(Mesh::from_loaded(py.detach(|| pbvr_core::load(&path)).map_err(err)?))
}

/// The renderer's overrides from keyword values (pbvr_core::Overrides checks them).
#[allow(clippy::too_many_arguments)]
fn overrides(
    mode: Option<&str>,
    particles: Option<u64>,
    subpixel_level: Option<u32>,
    ensembles: Option<u32>,
    seed: Option<u32>,
    layers: Option<u32>,
    size: Option<(u32, u32)>,
    depth_enhancement: Option<bool>,
    shade: Option<bool>,
) -> PyResult<Overrides> {
    Ok(Overrides {
        mode: mode.map(pbvr_core::scene::overrides::parse_mode).transpose().map_err(err)?,
        particles,
        subpixel_level,
        ensembles,
        seed,
        layers,
        size,
        depth_enhancement: depth_enhancement.unwrap_or(false),
        shade: shade.unwrap_or(false),
    })
}

/// _render(mesh, partial, ...): completes the partial scene JSON from the mesh, applies the
/// overrides and renders (the public `pbvr.render` builds `partial`).
#[pyfunction]
#[pyo3(signature = (mesh, partial, mode=None, particles=None, subpixel_level=None, ensembles=None, seed=None,
    layers=None, size=None, depth_enhancement=None, shade=None, method="particles", backend="auto", threads=None))]
#[allow(clippy::too_many_arguments)]
fn _render(
    py: Python<'_>,
    mesh: &Mesh,
    partial: &str,
    mode: Option<&str>,
    particles: Option<u64>,
    subpixel_level: Option<u32>,
    ensembles: Option<u32>,
    seed: Option<u32>,
    layers: Option<u32>,
    size: Option<(u32, u32)>,
    depth_enhancement: Option<bool>,
    shade: Option<bool>,
    method: &str,
    backend: &str,
    threads: Option<usize>,
) -> PyResult<Image> {
    let o = overrides(mode, particles, subpixel_level, ensembles, seed, layers, size, depth_enhancement, shade)?;
    let spec = SceneSpec::parse(partial, Path::new(".")).map_err(err)?;
    let (m, scene) = complete_with(py, spec, &o, |_| Ok((mesh.mesh.clone(), mesh.cells_in)))?;
    render_scene_of(py, m, scene, method, backend, threads)
}

/// `spec` with the overrides `o` applied, completed (blocks left out take the defaults, the
/// size the override's) for the mesh `mesh` gives for it, with the scene's derived fields:
/// what `pbvr render` draws, and of which mesh.
fn complete_with(
    py: Python<'_>,
    mut spec: SceneSpec,
    o: &Overrides,
    mesh: impl FnOnce(&SceneSpec) -> PyResult<(Arc<pbvr_core::Mesh>, usize)>,
) -> PyResult<(Arc<pbvr_core::Mesh>, Scene)> {
    o.apply_spec(&mut spec).map_err(err)?;
    let size = o.checked_size().map_err(err)?;
    let (m, cells_in) = mesh(&spec)?;
    let m = py.detach(|| with_derived(m, &spec))?;
    let (scene, _) = spec.complete(&m, cells_in, size).map_err(err)?;
    Ok((m, scene))
}

/// _render_scene(scene, mesh=None, ...): renders a scene (a `Scene`, or a scene file: blocks
/// left out take the mesh's defaults) with the CLI's overrides, as `pbvr render` does: the
/// settings applied, the mesh loaded (unless `mesh` is given), the scene completed with the size.
#[pyfunction]
#[pyo3(signature = (scene, mesh=None, mode=None, particles=None, subpixel_level=None, ensembles=None, seed=None,
    layers=None, size=None, depth_enhancement=None, shade=None, method="particles", backend="auto", threads=None))]
#[allow(clippy::too_many_arguments)]
fn _render_scene(
    py: Python<'_>,
    scene: &Bound<'_, PyAny>,
    mesh: Option<&Mesh>,
    mode: Option<&str>,
    particles: Option<u64>,
    subpixel_level: Option<u32>,
    ensembles: Option<u32>,
    seed: Option<u32>,
    layers: Option<u32>,
    size: Option<(u32, u32)>,
    depth_enhancement: Option<bool>,
    shade: Option<bool>,
    method: &str,
    backend: &str,
    threads: Option<usize>,
) -> PyResult<Image> {
    let o = overrides(mode, particles, subpixel_level, ensembles, seed, layers, size, depth_enhancement, shade)?;
    let (m, s) = complete_with(py, spec_of(py, scene)?, &o, |spec| match mesh {
        Some(m) => Ok((m.mesh.clone(), m.cells_in)),
        None => {
            let path = spec.mesh.clone().ok_or_else(|| err(pbvr_core::Error::scene("mesh", "missing")))?;
            let l = py.detach(|| pbvr_core::load(&path)).map_err(err)?;
            let n = l.report.cells_in.values().sum();
            Ok((Arc::new(l.mesh), n))
        }
    })?;
    render_scene_of(py, m, s, method, backend, threads)
}

/// The overrides of a keyword dict (`pbvr.render_scene`'s names, checked by the Python side's
/// `_overrides`; a value of the wrong type raises TypeError).
fn overrides_of(kw: Option<&Bound<'_, pyo3::types::PyDict>>) -> PyResult<Overrides> {
    fn get<'py, T: FromPyObjectOwned<'py>>(
        kw: Option<&Bound<'py, pyo3::types::PyDict>>,
        k: &str,
    ) -> PyResult<Option<T>> {
        match kw.map(|d| d.get_item(k)).transpose()?.flatten() {
            Some(v) if !v.is_none() => Ok(Some(v.extract().map_err(Into::into)?)),
            _ => Ok(None),
        }
    }
    let mode: Option<String> = get(kw, "mode")?;
    overrides(
        mode.as_deref(),
        get(kw, "particles")?,
        get(kw, "subpixel_level")?,
        get(kw, "ensembles")?,
        get(kw, "seed")?,
        get(kw, "layers")?,
        get(kw, "size")?,
        get(kw, "depth_enhancement")?,
        get(kw, "shade")?,
    )
}

/// _complete_scene(mesh, scene=None, **overrides): the whole scene `pbvr render` would draw of
/// `mesh` for `scene` (a `Scene`, a scene file, or None: the mesh's defaults) with the CLI's
/// overrides — what `pbvr.show` hands the widget.
#[pyfunction]
#[pyo3(signature = (mesh, scene=None, **kw))]
fn _complete_scene(
    py: Python<'_>,
    mesh: &Mesh,
    scene: Option<&Bound<'_, PyAny>>,
    kw: Option<&Bound<'_, pyo3::types::PyDict>>,
) -> PyResult<PyScene> {
    let spec = match scene {
        Some(s) => spec_of(py, s)?,
        None => SceneSpec::parse("{}", Path::new(".")).map_err(err)?,
    };
    let (_, s) = complete_with(py, spec, &overrides_of(kw)?, |_| Ok((mesh.mesh.clone(), mesh.cells_in)))?;
    Ok(PyScene { scene: s })
}

/// The web module the notebook widget runs (`scripts/web.sh`'s `pbvr_web.js` and
/// `pbvr_web_bg.wasm`, built into this extension by its build script), as (glue text, wasm
/// bytes, a digest naming this build), or None when the extension was built without it.
#[pyfunction]
fn _web_module(py: Python<'_>) -> Option<(&'static str, Bound<'_, PyBytes>, &'static str)> {
    web_module::MODULE.map(|(glue, wasm, digest)| (glue, PyBytes::new(py, wasm), digest))
}

/// The spec of a `Scene` object, a scene file (blocks left out take the mesh's defaults),
/// or a bare mesh or series file.
fn spec_of(py: Python<'_>, scene: &Bound<'_, PyAny>) -> PyResult<SceneSpec> {
    if let Ok(s) = scene.cast::<PyScene>() {
        return SceneSpec::parse(&s.borrow().json().to_string(), Path::new(".")).map_err(err);
    }
    let path: PathBuf = scene.extract()?;
    let is_scene = path.extension().is_some_and(|e| e.eq_ignore_ascii_case("json"));
    if is_scene {
        py.detach(|| SceneSpec::load(&path)).map_err(err)
    } else {
        Ok(SceneSpec::bare(&path))
    }
}

/// _render_series(scene, output, time, range_all, ...): `pbvr render SERIES --time T
/// [--range all] -o PATTERN` (pbvr_core::series): the paths written, in order.
#[pyfunction]
#[pyo3(signature = (scene, output, time="all", range_all=false, mode=None, particles=None, subpixel_level=None,
    ensembles=None, seed=None, layers=None, size=None, depth_enhancement=None, shade=None, threads=None))]
#[allow(clippy::too_many_arguments)]
fn _render_series(
    py: Python<'_>,
    scene: &Bound<'_, PyAny>,
    output: PathBuf,
    time: &str,
    range_all: bool,
    mode: Option<&str>,
    particles: Option<u64>,
    subpixel_level: Option<u32>,
    ensembles: Option<u32>,
    seed: Option<u32>,
    layers: Option<u32>,
    size: Option<(u32, u32)>,
    depth_enhancement: Option<bool>,
    shade: Option<bool>,
    threads: Option<usize>,
) -> PyResult<Vec<PathBuf>> {
    use pbvr_core::series::{self, Series, Steps};
    let o = overrides(mode, particles, subpixel_level, ensembles, seed, layers, size, depth_enhancement, shade)?;
    let mut spec = spec_of(py, scene)?;
    o.apply_spec(&mut spec).map_err(err)?;
    let size = o.checked_size().map_err(err)?;
    let which = Steps::parse(time).map_err(err)?;
    interruptible(py, move |cancel| {
        let path = spec.mesh.clone().ok_or_else(|| pbvr_core::Error::scene("mesh", "missing"))?;
        let mut first = pbvr_core::load(&path)?;
        pbvr_core::derive::apply(&mut first.mesh, &spec.derived_fields)?;
        let steps = first.report.series.clone().ok_or_else(|| {
            pbvr_core::Error::Refused(format!("{}: not a series (a .pvd); use render_scene", path.display()))
        })?;
        let chosen = which.select(&steps.iter().map(|s| s.0).collect::<Vec<_>>())?;
        series::prepare_outputs(&output, &chosen)?;
        let s = Series::new(spec, first, steps, which, range_all, size, &|_| {})?;
        let scene = s.scene.clone();
        let mut written = Vec::new();
        pbvr_core::with_threads(threads, || {
            let mut frame = Frame::new(CpuBackend::default());
            let mut pic = Picture::filled(scene.camera.width, scene.camera.height, [0.0; 3]);
            s.for_each(|i, step| {
                let control = Control { cancel: Some(cancel), ..Default::default() };
                frame.render_into(&step.mesh, &scene, control, &mut pic)?;
                let out = series::output_name(&output, i);
                pic.save_png(&out)?;
                written.push(out);
                Ok(())
            })
        })?;
        Ok(written)
    })
}

/// _movie(scene, output, orbit, frames, fps, ...): `pbvr movie` (pbvr_core::movie): its
/// report as JSON text.
#[pyfunction]
#[pyo3(signature = (scene, output, orbit=None, frames=None, fps=12.0, range_all=false, mode=None, particles=None,
    subpixel_level=None, ensembles=None, seed=None, layers=None, size=None, depth_enhancement=None, shade=None,
    threads=None))]
#[allow(clippy::too_many_arguments)]
fn _movie(
    py: Python<'_>,
    scene: &Bound<'_, PyAny>,
    output: PathBuf,
    orbit: Option<f64>,
    frames: Option<u32>,
    fps: f64,
    range_all: bool,
    mode: Option<&str>,
    particles: Option<u64>,
    subpixel_level: Option<u32>,
    ensembles: Option<u32>,
    seed: Option<u32>,
    layers: Option<u32>,
    size: Option<(u32, u32)>,
    depth_enhancement: Option<bool>,
    shade: Option<bool>,
    threads: Option<usize>,
) -> PyResult<String> {
    use pbvr_core::movie::{self, Plan, Source};
    let o = overrides(mode, particles, subpixel_level, ensembles, seed, layers, size, depth_enhancement, shade)?;
    let mut spec = spec_of(py, scene)?;
    o.apply_spec(&mut spec).map_err(err)?;
    let size = o.checked_size().map_err(err)?;
    movie::Format::of(&output).map_err(err)?;
    let report = interruptible(py, move |cancel| {
        let path = spec.mesh.clone().ok_or_else(|| pbvr_core::Error::scene("mesh", "missing"))?;
        let mut first = pbvr_core::load(&path)?;
        pbvr_core::derive::apply(&mut first.mesh, &spec.derived_fields)?;
        let steps = first.report.series.clone();
        let files: Option<Vec<PathBuf>> = steps.as_ref().map(|s| s.iter().map(|x| x.1.clone()).collect());
        let plan = Plan {
            frames: frames.unwrap_or(files.as_ref().map(|f| f.len() as u32).unwrap_or(36)),
            orbit: orbit.unwrap_or(if files.is_some() { 0.0 } else { 360.0 }),
            fps,
        };
        plan.check()?;
        let (scene, first) = match &steps {
            Some(st) => {
                let s = pbvr_core::series::Series::new(
                    spec,
                    first,
                    st.clone(),
                    pbvr_core::series::Steps::First,
                    range_all,
                    size,
                    &|_| {},
                )?;
                (s.scene.clone(), s.into_first())
            }
            None => {
                let n = first.report.cells_in.values().sum();
                (spec.complete(&first.mesh, n, size)?.0, first)
            }
        };
        pbvr_core::with_threads(threads, || {
            let mut frame = Frame::new(CpuBackend::default());
            frame.reuse_paper_plan = true;
            let control = Control { cancel: Some(cancel), ..Default::default() };
            let source = match files {
                Some(files) => Source::Series { first: Box::new(first), files, derived: scene.derived_fields.clone() },
                None => Source::Mesh(&first.mesh),
            };
            movie::make(&mut frame, source, &scene, &plan, &output, control)
        })
    })?;
    serde_json::to_string(&report).map_err(|e| InternalError::new_err(e.to_string()))
}

/// `mesh` with the derived fields of `spec` (a copy when it lacks them: the caller's mesh is
/// left as it was).
fn with_derived(mut mesh: Arc<pbvr_core::Mesh>, spec: &SceneSpec) -> PyResult<Arc<pbvr_core::Mesh>> {
    pbvr_core::derive::apply_shared(&mut mesh, &spec.derived_fields).map_err(err)?;
    Ok(mesh)
}

/// An 8-bit RGB image from a path (PNG), an `Image`, or a (h, w, 3) uint8 array.
fn rgb8(py: Python<'_>, obj: &Bound<'_, PyAny>, what: &str) -> PyResult<Rgb8> {
    if let Ok(img) = obj.cast::<Image>() {
        let p = &img.get().picture;
        return Ok(Rgb8 { width: p.width, height: p.height, data: p.to_rgb8() });
    }
    if obj.cast::<PyUntypedArray>().is_ok() {
        let (a, _) = checked(obj, what, &["uint8"], &[None, None, Some(3)])?;
        let (h, w) = (a.shape()[0], a.shape()[1]);
        let data: Vec<u8> = to_i64(py, &a, "uint8")?.into_iter().map(|v| v as u8).collect();
        return Ok(Rgb8 { width: w as u32, height: h as u32, data });
    }
    let path: PathBuf = obj
        .extract()
        .map_err(|_| array_err(format!("{what} must be a PNG path, a pbvr.Image or a (h, w, 3) uint8 array")))?;
    py.detach(|| Rgb8::load(&path)).map_err(err)
}

/// _compare(a, b) -> JSON text of the metrics (`pbvr compare --json`).
#[pyfunction]
fn _compare(py: Python<'_>, a: &Bound<'_, PyAny>, b: &Bound<'_, PyAny>) -> PyResult<String> {
    let (ia, ib) = (rgb8(py, a, "a")?, rgb8(py, b, "b")?);
    let m = compare::compare(&ia, &ib).map_err(err)?;
    Ok(m.to_json().to_string())
}

/// The worker threads of rayon's global pool (all cores unless `RAYON_NUM_THREADS` says).
#[pyfunction]
fn default_threads() -> usize {
    rayon::current_num_threads()
}

/// The extension module `pbvr._pbvr`.
#[pymodule]
fn _pbvr(m: &Bound<'_, PyModule>) -> PyResult<()> {
    let py = m.py();
    m.add_class::<Mesh>()?;
    m.add_class::<Image>()?;
    m.add_class::<PyScene>()?;
    m.add_function(wrap_pyfunction!(read, m)?)?;
    m.add_function(wrap_pyfunction!(_render, m)?)?;
    m.add_function(wrap_pyfunction!(_render_scene, m)?)?;
    m.add_function(wrap_pyfunction!(_render_series, m)?)?;
    m.add_function(wrap_pyfunction!(_movie, m)?)?;
    m.add_function(wrap_pyfunction!(_compare, m)?)?;
    m.add_function(wrap_pyfunction!(default_threads, m)?)?;
    m.add_function(wrap_pyfunction!(_complete_scene, m)?)?;
    m.add_function(wrap_pyfunction!(_web_module, m)?)?;
    m.add("Error", py.get_type::<Error>())?;
    m.add("IoError", py.get_type::<IoError>())?;
    m.add("ParseError", py.get_type::<ParseError>())?;
    m.add("InvalidMeshError", py.get_type::<InvalidMeshError>())?;
    m.add("ArrayError", py.get_type::<ArrayError>())?;
    m.add("FieldError", py.get_type::<FieldError>())?;
    m.add("SceneError", py.get_type::<SceneError>())?;
    m.add("RefusedError", py.get_type::<RefusedError>())?;
    m.add("BackendError", py.get_type::<BackendError>())?;
    m.add("InternalError", py.get_type::<InternalError>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}

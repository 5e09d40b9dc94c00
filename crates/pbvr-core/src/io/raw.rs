//! The reader-neutral mesh (`RawMesh`: f64 points, VTK cell codes, f64 fields)
//! and `assemble`, which turns it into a validated tetrahedral [`Mesh`]: index
//! and coordinate checks, consistent splitting of every volume cell into
//! tetrahedra, orientation fix, zero-volume drop, cell data copied per piece.
//! `assemble` is two steps: `check` (indices, coordinates → f32 points, bounds,
//! `u32` connectivity, point data → fields) and `build` (cell structure, split,
//! orient, measure). A reader that checks while it decodes (the legacy one)
//! hands `build` its [`Checked`] arrays directly. A mesh of tetrahedra only keeps
//! its connectivity as the mesh's tetrahedra (no copy) and is measured in place,
//! or not at all when the reader already measured it while decoding.
//!
//! Splitting is conforming across neighbours: a quad face is cut by the
//! diagonal through its smallest *global* point index, and each cell is coned
//! from its smallest-index vertex over the faces that do not contain it
//! (hexahedron → 6, wedge → 3, pyramid → 2 tetrahedra). Two cells sharing a
//! face therefore cut it the same way, so no cracks appear.

use super::{LoadReport, Loaded};
use crate::error::{Error, Result};
use crate::mesh::{signed_volume, Aabb, Field, GridTets, Location, Mesh, Tets, CELL_ID_FIELD};
use rayon::prelude::*;
use std::collections::BTreeMap;

/// An array of values read from a file, before it becomes a [`Field`].
#[derive(Clone, Debug)]
pub struct RawField {
    /// Name as in the file.
    pub name: String,
    /// Values per tuple.
    pub components: usize,
    /// Interleaved values, `components` per tuple.
    pub values: Vec<f64>,
}

/// What a reader produces: points, cells with VTK type codes, fields.
#[derive(Clone, Debug, Default)]
pub struct RawMesh {
    /// Point coordinates.
    pub points: Vec<[f64; 3]>,
    /// Point indices of all cells, concatenated.
    pub connectivity: Vec<i64>,
    /// End of each cell in `connectivity` (VTK XML convention: `offsets[i]` is
    /// one past the last index of cell `i`).
    pub offsets: Vec<usize>,
    /// VTK cell type code of each cell.
    pub types: Vec<u8>,
    /// Point data.
    pub point_fields: Vec<RawField>,
    /// Cell data (one tuple per original cell).
    pub cell_fields: Vec<RawField>,
    /// Notes from the reader, passed on to the report.
    pub notes: Vec<String>,
    /// File name for error messages.
    pub file: String,
    /// A structured grid kept as one (its cells not listed: `connectivity`, `offsets` and
    /// `types` are empty): each voxel becomes the six tetrahedra of a hexahedron, derived when
    /// needed ([`crate::mesh::GridTets`]). `points` holds the positions of a curvilinear grid
    /// (its `Positions::Points` left empty) and nothing otherwise: they are computed from the
    /// grid's origin and spacing or coordinates.
    pub grid: Option<super::grid::Grid>,
}

impl RawMesh {
    /// Tetrahedra given as four point indices each (VTK cell type 10).
    pub fn tetrahedra(points: Vec<[f64; 3]>, tets: Vec<[i64; 4]>) -> RawMesh {
        let n = tets.len();
        RawMesh {
            points,
            connectivity: tets.into_iter().flatten().collect(),
            offsets: (1..=n).map(|i| 4 * i).collect(),
            types: vec![10; n],
            ..Default::default()
        }
    }

    /// Adds point data `name` with `components` values per point, interleaved.
    pub fn with_point_field(mut self, name: &str, components: usize, values: Vec<f64>) -> RawMesh {
        self.point_fields.push(RawField { name: name.into(), components, values });
        self
    }

    /// Adds cell data `name` with `components` values per cell (per original cell), interleaved.
    pub fn with_cell_field(mut self, name: &str, components: usize, values: Vec<f64>) -> RawMesh {
        self.cell_fields.push(RawField { name: name.into(), components, values });
        self
    }
}

/// VTK's lower-snake-case name of a cell type code.
pub fn cell_type_name(code: u8) -> String {
    match code {
        0 => "empty_cell",
        1 => "vertex",
        2 => "poly_vertex",
        3 => "line",
        4 => "poly_line",
        5 => "triangle",
        6 => "triangle_strip",
        7 => "polygon",
        8 => "pixel",
        9 => "quad",
        10 => "tetra",
        11 => "voxel",
        12 => "hexahedron",
        13 => "wedge",
        14 => "pyramid",
        15 => "pentagonal_prism",
        16 => "hexagonal_prism",
        21 => "quadratic_edge",
        22 => "quadratic_triangle",
        23 => "quadratic_quad",
        24 => "quadratic_tetra",
        25 => "quadratic_hexahedron",
        26 => "quadratic_wedge",
        27 => "quadratic_pyramid",
        28 => "biquadratic_quad",
        29 => "triquadratic_hexahedron",
        30 => "quadratic_linear_quad",
        31 => "quadratic_linear_wedge",
        32 => "biquadratic_quadratic_wedge",
        33 => "biquadratic_quadratic_hexahedron",
        34 => "biquadratic_triangle",
        35 => "cubic_line",
        36 => "quadratic_polygon",
        37 => "triquadratic_pyramid",
        42 => "polyhedron",
        c => return format!("vtk_cell_{c}"),
    }
    .to_string()
}

/// How a cell type is handled: its linear corner cell and the node count it needs.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Kind {
    Tet,
    Hex,
    Voxel,
    Wedge,
    Pyramid,
    Tet10,
    /// A volume cell used by its linear corner cell (code, nodes needed).
    Corner(u8),
    /// 0D/1D/2D and unsupported cells.
    Skip,
}

fn kind(code: u8) -> (Kind, usize) {
    match code {
        10 => (Kind::Tet, 4),
        11 => (Kind::Voxel, 8),
        12 => (Kind::Hex, 8),
        13 => (Kind::Wedge, 6),
        14 => (Kind::Pyramid, 5),
        24 => (Kind::Tet10, 10),
        25 => (Kind::Corner(12), 20),
        29 | 33 => (Kind::Corner(12), 27),
        26 | 31 => (Kind::Corner(13), 15),
        32 => (Kind::Corner(13), 18),
        27 => (Kind::Corner(14), 13),
        37 => (Kind::Corner(14), 14),
        _ => (Kind::Skip, 0),
    }
}

const HEX_FACES: [&[usize]; 6] =
    [&[0, 3, 2, 1], &[4, 5, 6, 7], &[0, 1, 5, 4], &[1, 2, 6, 5], &[2, 3, 7, 6], &[3, 0, 4, 7]];
const WEDGE_FACES: [&[usize]; 5] = [&[0, 1, 2], &[3, 5, 4], &[0, 3, 4, 1], &[1, 4, 5, 2], &[2, 5, 3, 0]];
const PYRAMID_FACES: [&[usize]; 5] = [&[0, 3, 2, 1], &[0, 1, 4], &[1, 2, 4], &[2, 3, 4], &[3, 0, 4]];

/// Cones a cell (given by global vertex ids and its faces) from its smallest
/// vertex over the faces not containing it; quads cut through their smallest vertex.
fn cone(v: &[u32], faces: &[&[usize]], out: &mut Vec<[u32; 4]>) {
    let mut apex = 0;
    for i in 1..v.len() {
        if v[i] < v[apex] {
            apex = i;
        }
    }
    for f in faces {
        if f.contains(&apex) {
            continue;
        }
        let a = v[apex];
        if f.len() == 3 {
            out.push([a, v[f[0]], v[f[1]], v[f[2]]]);
        } else {
            let q = [v[f[0]], v[f[1]], v[f[2]], v[f[3]]];
            let mut s = 0;
            for i in 1..4 {
                if q[i] < q[s] {
                    s = i;
                }
            }
            let (q0, q1, q2, q3) = (q[s], q[(s + 1) % 4], q[(s + 2) % 4], q[(s + 3) % 4]);
            out.push([a, q0, q1, q2]);
            out.push([a, q0, q2, q3]);
        }
    }
}

/// Splits one cell (its nodes, already range-checked) into tetrahedra (any orientation).
fn split(k: Kind, n: &[u32], pts: &[[f32; 3]], out: &mut Vec<[u32; 4]>) {
    match k {
        Kind::Tet => out.push([n[0], n[1], n[2], n[3]]),
        Kind::Hex | Kind::Corner(12) => cone(&n[..8], &HEX_FACES, out),
        Kind::Voxel => {
            let h = [n[0], n[1], n[3], n[2], n[4], n[5], n[7], n[6]];
            cone(&h, &HEX_FACES, out)
        }
        Kind::Wedge | Kind::Corner(13) => cone(&n[..6], &WEDGE_FACES, out),
        Kind::Pyramid | Kind::Corner(_) => cone(&n[..5], &PYRAMID_FACES, out),
        Kind::Tet10 => {
            // VTK mid-edge order: 4=(0,1) 5=(1,2) 6=(2,0) 7=(0,3) 8=(1,3) 9=(2,3).
            out.push([n[0], n[4], n[6], n[7]]);
            out.push([n[1], n[5], n[4], n[8]]);
            out.push([n[2], n[6], n[5], n[9]]);
            out.push([n[3], n[8], n[7], n[9]]);
            // Inner octahedron: opposite pairs (4,9), (5,7), (6,8); split along the shortest.
            let pairs = [(4usize, 9usize), (5, 7), (6, 8)];
            let d2 = |(a, b): (usize, usize)| {
                let (p, q) = (pts[n[a] as usize], pts[n[b] as usize]);
                (0..3).map(|k| ((p[k] - q[k]) as f64).powi(2)).sum::<f64>()
            };
            let mut best = 0;
            for i in 1..3 {
                if d2(pairs[i]) < d2(pairs[best]) {
                    best = i;
                }
            }
            let (a, b) = pairs[best];
            let (c, c2) = pairs[(best + 1) % 3];
            let (d, d2_) = pairs[(best + 2) % 3];
            let ring = [c, d, c2, d2_];
            for i in 0..4 {
                out.push([n[a], n[b], n[ring[i]], n[ring[(i + 1) % 4]]]);
            }
        }
        Kind::Skip => {}
    }
}

/// Per-chunk result of the parallel split.
#[derive(Default)]
struct Part {
    tets: Vec<[u32; 4]>,
    volumes: Vec<f32>,
    source: Vec<u32>,
    total: f64,
    inverted: usize,
    degenerate: usize,
}

/// Whether each tetrahedron's source cell was split (is not a tetrahedron itself).
fn types_of(types: &[u8], source: &[u32]) -> Vec<bool> {
    source.iter().map(|&s| kind(types[s as usize]).0 != Kind::Tet).collect()
}

/// The global id of each tetrahedron from the cell array `f` (one integer in 0..2^32 per
/// source cell); refused when a split cell carries one (its tetrahedra would share a word).
fn global_ids(file: &str, f: &RawField, source: &[u32], split: &[bool]) -> Result<Vec<u32>> {
    if f.components != 1 {
        return Err(Error::parse(
            file,
            "CellData",
            format!("'{CELL_ID_FIELD}' has {} components, expected 1", f.components),
        ));
    }
    let mut ids = Vec::with_capacity(source.len());
    for (t, &s) in source.iter().enumerate() {
        let v = f.values[s as usize];
        if !(v >= 0.0 && v <= u32::MAX as f64 && v.fract() == 0.0) {
            return Err(Error::parse(
                file,
                "CellData",
                format!("'{CELL_ID_FIELD}' of cell {s} is {v}, not an integer in 0..2^32"),
            ));
        }
        if split[t] {
            return Err(Error::parse(
                file,
                "CellData",
                format!("'{CELL_ID_FIELD}' on cell {s}, which is not a tetrahedron: global ids need tetrahedra"),
            ));
        }
        ids.push(v as u32);
    }
    Ok(ids)
}

/// Point indices of all cells, concatenated, kept in groups of four (the last group padded
/// with zeros): when every cell is a tetrahedron the groups are the mesh's tetrahedra, handed
/// over without a copy.
#[derive(Clone, Debug, Default)]
pub(crate) struct Conn {
    quads: Vec<[u32; 4]>,
    len: usize,
}

impl Conn {
    /// `len` zero indices (memory from the allocator's zeroed pages, touched when written).
    pub(crate) fn zeroed(len: usize) -> Conn {
        Conn { quads: vec![[0; 4]; len.div_ceil(4)], len }
    }

    /// The indices.
    pub(crate) fn as_slice(&self) -> &[u32] {
        &self.quads.as_flattened()[..self.len]
    }

    /// The indices, to fill.
    pub(crate) fn as_mut_slice(&mut self) -> &mut [u32] {
        &mut self.quads.as_flattened_mut()[..self.len]
    }

    /// Tetrahedra (or any cells of four nodes) as a connectivity.
    pub(crate) fn from_quads(quads: Vec<[u32; 4]>) -> Conn {
        Conn { len: 4 * quads.len(), quads }
    }

    /// Count of indices.
    pub(crate) fn len(&self) -> usize {
        self.len
    }
}

/// Where each cell ends in the connectivity.
#[derive(Clone, Debug)]
pub(crate) enum Ends {
    /// Every cell has this many nodes (cell `c` ends at `(c + 1) * k`).
    Stride(usize),
    /// One past the last index of each cell, as [`RawMesh::offsets`].
    List(Vec<usize>),
}

impl Ends {
    /// `offsets` as given, or [`Ends::Stride`] when they are those of equal cells.
    pub(crate) fn from_offsets(offsets: Vec<usize>) -> Ends {
        let k = offsets.first().copied().unwrap_or(0);
        if k > 0 && offsets.iter().enumerate().all(|(i, &e)| Some(e) == (i + 1).checked_mul(k)) {
            Ends::Stride(k)
        } else {
            Ends::List(offsets)
        }
    }

    /// The connectivity range of cell `c`.
    fn range(&self, c: usize) -> std::ops::Range<usize> {
        match self {
            Ends::Stride(k) => c * k..(c + 1) * k,
            Ends::List(v) => (if c == 0 { 0 } else { v[c - 1] })..v[c],
        }
    }
}

/// A reader's arrays once indices and coordinates are checked and converted to the mesh's
/// types: what [`build`] splits, orients and measures. A reader that checks while it decodes
/// (the legacy one) produces this directly; [`assemble`] makes it from a [`RawMesh`].
pub(crate) struct Checked {
    /// Finite coordinates that fit f32, converted.
    pub points: Vec<[f32; 3]>,
    /// Bounding box of `points`.
    pub bounds: Aabb,
    /// Point indices of all cells, every one below `points.len()`.
    pub conn: Conn,
    /// Where each cell ends in `conn` (checked by [`build`]).
    pub ends: Ends,
    /// VTK cell type code of each cell.
    pub types: Vec<u8>,
    /// Point data, converted, with its ranges (lengths checked by [`build`]).
    pub point_fields: Vec<Field>,
    /// Cell data (one tuple per original cell), as read.
    pub cell_fields: Vec<RawField>,
    /// Volumes a reader took while decoding `conn` as tetrahedra (before it knew the cell
    /// types), with [`Sums::add`] over chunks of [`CHUNK`] cells; used when every cell is a
    /// tetrahedron, measured here otherwise.
    pub measured: Option<Measured>,
    /// Notes from the reader.
    pub notes: Vec<String>,
    /// File name for error messages.
    pub file: String,
    /// Points per axis of a structured grid whose voxels are the cells (`conn`, `ends` and
    /// `types` empty until [`build`] expands them).
    pub grid: Option<[usize; 3]>,
}

/// Volumes of the tetrahedra `conn` holds (four indices each), in cell order, with their sums.
pub(crate) struct Measured {
    /// Signed volume of each tetrahedron as f32 (its sign that of the f64 volume); NaN when
    /// the tetrahedron is degenerate.
    pub volumes: Vec<f32>,
    /// Sum of the absolute volumes (f64), chunk by chunk of [`CHUNK`] cells, then over the chunks.
    pub total: f64,
    /// Count of negative volumes.
    pub inverted: usize,
    /// Count of degenerate tetrahedra.
    pub degenerate: usize,
}

impl Measured {
    /// The volumes with the sums of their chunks, added in chunk order.
    pub(crate) fn from_parts(volumes: Vec<f32>, parts: &[Sums]) -> Measured {
        Measured {
            volumes,
            total: parts.iter().map(|p| p.total).sum::<f64>(),
            inverted: parts.iter().map(|p| p.inverted).sum(),
            degenerate: parts.iter().map(|p| p.degenerate).sum(),
        }
    }
}

/// Point `i` converted to f32, or the message refusing it (NaN/Inf, or too large for f32).
#[inline(always)]
pub(crate) fn check_point(i: usize, p: [f64; 3]) -> std::result::Result<[f32; 3], String> {
    let q = p.map(|c| c as f32);
    if q.iter().all(|c| c.is_finite()) {
        Ok(q)
    } else {
        Err(point_fault(i, p))
    }
}

#[cold]
#[inline(never)]
fn point_fault(i: usize, p: [f64; 3]) -> String {
    if !p.iter().all(|c| c.is_finite()) {
        format!("NaN or infinite coordinate at point {i}: {p:?}")
    } else {
        format!("coordinate of point {i} overflows f32: {p:?}")
    }
}

/// The message for a cell index outside `0..np` (`cell` names point `v`).
pub(crate) fn index_message(cell: usize, v: i64, np: usize) -> String {
    format!("cell index out of range: cell {cell} names point {v}, but the points are 0..{}", np as i64 - 1)
}

/// Turns reader output into a validated tetrahedral mesh and its load report.
pub fn assemble(raw: RawMesh) -> Result<Loaded> {
    build(check(raw)?)
}

/// Checks a [`RawMesh`]'s coordinates and indices and converts them (and its point data).
fn check(raw: RawMesh) -> Result<Checked> {
    let file = raw.file;
    let bad = |section: &str, msg: String| Error::parse(&file, section, msg);
    let computed = raw.grid.as_ref().filter(|_| raw.points.is_empty());
    let np = computed.map_or(raw.points.len(), |g| g.n_points());
    if np > u32::MAX as usize {
        return Err(bad("Points", format!("{np} points exceed the 2^32 limit")));
    }
    // Coordinates: refuse NaN/Inf, convert, bound.
    let mut points = Vec::with_capacity(np);
    let mut bounds = Aabb::EMPTY;
    for i in 0..np {
        let p = computed.map_or_else(|| raw.points[i], |g| g.point_at(i));
        let q = check_point(i, p).map_err(|m| bad("Points", m))?;
        bounds.include(q.map(|c| c as f64));
        points.push(q);
    }
    drop(raw.points);
    if let Some((i, &v)) = raw.connectivity.iter().enumerate().find(|(_, &v)| v < 0 || v as u64 >= np as u64) {
        // Find the cell for the message.
        let cell = raw.offsets.partition_point(|&e| e <= i);
        return Err(bad("Cells/connectivity", index_message(cell, v, np)));
    }
    let mut conn = Conn::zeroed(raw.connectivity.len());
    conn.as_mut_slice().par_iter_mut().zip(&raw.connectivity).for_each(|(o, &v)| *o = v as u32);
    drop(raw.connectivity);
    let mut point_fields = Vec::with_capacity(raw.point_fields.len());
    for f in &raw.point_fields {
        check_len(&file, "PointData", &f.name, f.components, f.values.len(), np)?;
        point_fields.push(Field::from_f64(&f.name, Location::Point, f.components, &f.values));
    }
    Ok(Checked {
        points,
        bounds,
        conn,
        ends: Ends::from_offsets(raw.offsets),
        types: raw.types,
        point_fields,
        cell_fields: raw.cell_fields,
        measured: None,
        notes: raw.notes,
        file,
        grid: raw.grid.map(|g| g.dims()),
    })
}

/// The degeneracy threshold of the longest edge a mesh with bounding box `b` can have:
/// `1e-12 * d2 * sqrt(d2)` with `d2` the box's squared diagonal, computed in the same order as
/// [`measure`]'s edges' `l2`, so `l2 <= d2` holds in floating point too (every coordinate
/// difference is at most the box's extent, and rounding is monotone).
pub(crate) fn degeneracy_bound(b: &Aabb) -> f64 {
    let d2 = (0..3).map(|k| (b.max[k] - b.min[k]).powi(2)).sum::<f64>();
    if d2.is_finite() {
        1e-12 * d2 * d2.sqrt()
    } else {
        f64::INFINITY
    }
}

/// Signed volume of tetrahedron `t`, or `None` when it is degenerate (`|6v| <= 1e-12 l^3`
/// with `l` its longest edge, or not finite). `b3` is [`degeneracy_bound`] of the points' box:
/// a cell above it is not degenerate, and its edges need not be measured.
#[inline(always)]
fn measure(t: [u32; 4], pts: &[[f32; 3]], b3: f64) -> Option<f64> {
    // (Spelled out: `t.map(...)` compiled to a call returning through the stack.)
    let g = |i: u32| {
        let p = pts[i as usize];
        [p[0] as f64, p[1] as f64, p[2] as f64]
    };
    let q = [g(t[0]), g(t[1]), g(t[2]), g(t[3])];
    let v = signed_volume(q[0], q[1], q[2], q[3]);
    if v.is_finite() && (6.0 * v).abs() > b3 {
        return Some(v);
    }
    let mut l2 = 0.0f64;
    for a in 0..4 {
        for b in a + 1..4 {
            l2 = l2.max((0..3).map(|k| (q[a][k] - q[b][k]).powi(2)).sum::<f64>());
        }
    }
    if (6.0 * v).abs() <= 1e-12 * l2 * l2.sqrt() || !v.is_finite() {
        None
    } else {
        Some(v)
    }
}

/// The running sums of [`Measured`] over one chunk of tetrahedra.
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct Sums {
    /// Sum of the absolute volumes.
    pub total: f64,
    /// Count of negative volumes.
    pub inverted: usize,
    /// Count of degenerate tetrahedra.
    pub degenerate: usize,
}

impl Sums {
    /// Measures tetrahedron `t` (indices below `pts.len()`; `b3` the [`degeneracy_bound`]),
    /// adds it to the sums and returns its volume as [`Measured::volumes`] holds it.
    #[inline(always)]
    pub(crate) fn add(&mut self, t: [u32; 4], pts: &[[f32; 3]], b3: f64) -> f32 {
        match measure(t, pts, b3) {
            Some(x) => {
                self.inverted += (x < 0.0) as usize;
                self.total += x.abs();
                x as f32
            }
            None => {
                self.degenerate += 1;
                f32::NAN
            }
        }
    }
}

/// Measures tetrahedra `ts` into `vol` (one each) with their sums.
fn measure_tets(ts: &[[u32; 4]], pts: &[[f32; 3]], b3: f64, vol: &mut [f32]) -> Sums {
    let mut s = Sums::default();
    for (t, v) in ts.iter().zip(vol) {
        *v = s.add(*t, pts, b3);
    }
    s
}

/// Cells per parallel task of the split and of the measure.
pub(crate) const CHUNK: usize = 1 << 15;

/// Splits, orients and measures checked arrays into a tetrahedral mesh and its load report.
pub(crate) fn build(mut a: Checked) -> Result<Loaded> {
    if let Some(dims) = a.grid {
        if let Some((g, total)) = grid_tets(&a.points, dims, degeneracy_bound(&a.bounds)) {
            let voxels = g.len() / 6;
            let cells = Cells {
                tets: Tets::Grid(g),
                volumes: Vec::new(),
                source: Source::Voxels,
                total,
                inverted: 0,
                degenerate: 0,
                cells_in: BTreeMap::from([(cell_type_name(12), voxels)]),
                skipped: 0,
                ncells: voxels,
            };
            return finish(a.file, a.points, a.bounds, a.point_fields, a.cell_fields, &[], a.notes, cells);
        }
        // A degenerate tetrahedron: the grid as hexahedra, whose split drops it.
        expand_grid(&mut a, dims)?;
    }
    let file = a.file;
    let bad = |section: &str, msg: String| Error::parse(&file, section, msg);
    let np = a.points.len();
    if np > u32::MAX as usize {
        return Err(bad("Points", format!("{np} points exceed the 2^32 limit")));
    }
    debug_assert!(a.conn.as_slice().iter().all(|&v| (v as usize) < np), "Checked::conn has an index past the points");
    let ncells = a.types.len();
    let types = &a.types;
    let mut counts = [0usize; 256];
    if let Some(&t0) = types.first().filter(|&&t0| types.iter().all(|&t| t == t0)) {
        // One cell type (the usual case): a vectorised compare instead of the histogram, whose
        // every increment waits for the one before.
        counts[t0 as usize] = ncells;
    } else {
        for &t in types {
            counts[t as usize] += 1;
        }
    }
    // Cell structure: ends monotone and inside the connectivity, node counts.
    match &a.ends {
        Ends::Stride(k) => {
            if k.checked_mul(ncells).is_none_or(|n| n > a.conn.len()) {
                return Err(bad(
                    "Cells/offsets",
                    format!("{ncells} cells of {k} nodes each run past the connectivity ({} indices)", a.conn.len()),
                ));
            }
            for (code, &n) in counts.iter().enumerate() {
                let (kd, need) = kind(code as u8);
                if n > 0 && kd != Kind::Skip && *k < need {
                    let c = types.iter().position(|&t| t as usize == code).unwrap_or(0);
                    return Err(bad(
                        "Cells",
                        format!("cell {c} ({}) has {k} nodes, needs {need}", cell_type_name(code as u8)),
                    ));
                }
            }
        }
        Ends::List(offsets) => {
            if offsets.len() != ncells {
                return Err(bad("Cells", format!("{} offsets for {} cell types", offsets.len(), ncells)));
            }
            let mut start = 0usize;
            for (c, (&end, &t)) in offsets.iter().zip(types).enumerate() {
                if end < start || end > a.conn.len() {
                    return Err(bad(
                        "Cells/offsets",
                        format!("cell {c}: offset {end} out of order or past the connectivity"),
                    ));
                }
                let (k, need) = kind(t);
                if k != Kind::Skip && end - start < need {
                    return Err(bad(
                        "Cells",
                        format!("cell {c} ({}) has {} nodes, needs {need}", cell_type_name(t), end - start),
                    ));
                }
                start = end;
            }
        }
    }
    let mut cells_in: BTreeMap<String, usize> = BTreeMap::new();
    let mut notes = a.notes;
    let mut skipped = 0;
    for (code, &n) in counts.iter().enumerate() {
        if n > 0 {
            cells_in.insert(cell_type_name(code as u8), n);
            if let Kind::Corner(_) = kind(code as u8).0 {
                notes.push(format!("{n} {} cells used by their linear corner cells", cell_type_name(code as u8)));
            }
            if kind(code as u8).0 == Kind::Skip {
                notes.push(format!("{n} {} cells skipped (not volume cells)", cell_type_name(code as u8)));
                skipped += n;
            }
        }
    }
    let b3 = degeneracy_bound(&a.bounds);
    let pts = &a.points;
    // Tetrahedra, their volumes and their source cells (`None`: tetrahedron i is cell i).
    let (tets, volumes, source, total, inverted, degenerate);
    if counts[10] == ncells && matches!(a.ends, Ends::Stride(4)) {
        // Tetrahedra only: the connectivity is the tetrahedra; measured (unless the reader
        // did), then oriented in place, no split.
        let mut t4 = a.conn.quads;
        t4.truncate(ncells);
        let m = match a.measured {
            Some(m) if m.volumes.len() == ncells => m,
            _ => {
                let mut vol = vec![0f32; ncells];
                let parts: Vec<Sums> = t4
                    .par_chunks(CHUNK)
                    .zip(vol.par_chunks_mut(CHUNK))
                    .map(|(ts, vs)| measure_tets(ts, pts, b3, vs))
                    .collect();
                Measured::from_parts(vol, &parts)
            }
        };
        let mut vol = m.volumes;
        if m.inverted > 0 {
            t4.par_iter_mut().zip(vol.par_iter_mut()).for_each(|(t, v)| {
                // (A degenerate one's NaN is positive.)
                if v.is_sign_negative() {
                    t.swap(2, 3);
                    *v = -*v;
                }
            });
        }
        if m.degenerate > 0 {
            // Drop the degenerate ones (NaN volumes), keeping the order.
            let mut src = Vec::with_capacity(ncells - m.degenerate);
            let mut w = 0;
            for c in 0..ncells {
                if !vol[c].is_nan() {
                    t4[w] = t4[c];
                    vol[w] = vol[c];
                    src.push(c as u32);
                    w += 1;
                }
            }
            t4.truncate(w);
            vol.truncate(w);
            source = Some(src);
        } else {
            source = None;
        }
        (tets, volumes, total, inverted, degenerate) = (t4, vol, m.total, m.inverted, m.degenerate);
    } else {
        // Split, orient, measure, in parallel chunks of cells.
        let conn = a.conn.as_slice();
        let ends = &a.ends;
        let parts: Vec<Part> = (0..ncells.div_ceil(CHUNK))
            .into_par_iter()
            .map(|ch| {
                let (lo, hi) = (ch * CHUNK, ((ch + 1) * CHUNK).min(ncells));
                let mut p = Part::default();
                let mut buf = Vec::with_capacity(8);
                for c in lo..hi {
                    let r = ends.range(c);
                    let (k, _) = kind(types[c]);
                    buf.clear();
                    if k == Kind::Tet {
                        let n = &conn[r.start..r.start + 4];
                        buf.push([n[0], n[1], n[2], n[3]]);
                    } else {
                        split(k, &conn[r], pts, &mut buf);
                    }
                    for t in &buf {
                        let Some(v) = measure(*t, pts, b3) else {
                            p.degenerate += 1;
                            continue;
                        };
                        let mut t = *t;
                        if v < 0.0 {
                            t.swap(2, 3);
                            if k == Kind::Tet {
                                p.inverted += 1;
                            }
                        }
                        p.tets.push(t);
                        p.volumes.push(v.abs() as f32);
                        p.source.push(c as u32);
                        p.total += v.abs();
                    }
                }
                p
            })
            .collect();
        let ntets: usize = parts.iter().map(|p| p.tets.len()).sum();
        let mut t = Vec::with_capacity(ntets);
        let mut vol = Vec::with_capacity(ntets);
        let mut src = Vec::with_capacity(ntets);
        let (mut tot, mut inv, mut deg) = (0.0f64, 0, 0);
        for p in parts {
            t.extend_from_slice(&p.tets);
            vol.extend_from_slice(&p.volumes);
            src.extend_from_slice(&p.source);
            tot += p.total;
            inv += p.inverted;
            deg += p.degenerate;
        }
        let identity = ntets == ncells && src.iter().enumerate().all(|(i, &s)| s as usize == i);
        (tets, volumes, total, inverted, degenerate) = (t, vol, tot, inv, deg);
        source = if identity { None } else { Some(src) };
    }
    let source = source.map_or(Source::Identity, Source::List);
    let cells =
        Cells { tets: Tets::List(tets), volumes, source, total, inverted, degenerate, cells_in, skipped, ncells };
    finish(file, a.points, a.bounds, a.point_fields, a.cell_fields, types, notes, cells)
}

/// The corner numbers (VTK's hexahedron order) of the six tetrahedra the split makes of every
/// voxel of a structured grid: the split (cone from the smallest index, quads cut through
/// theirs) depends only on the order of the corners' point indices, which is the same in every
/// voxel of every grid (i fastest, then j, then k), so one voxel's split is all of them.
pub(crate) fn hex_pattern() -> [[u8; 4]; 6] {
    let ids = GridTets::corners([3, 3, 3], 0).map(|i| i as u32);
    let mut out = Vec::with_capacity(6);
    split(Kind::Hex, &ids, &[], &mut out);
    std::array::from_fn(|k| out[k].map(|i| ids.iter().position(|&c| c == i).unwrap_or(0) as u8))
}

/// A grid's tetrahedra ([`hex_pattern`] of each voxel) measured: each oriented, and their total
/// volume summed as [`build`] sums a split's (by chunks of [`CHUNK`] cells); `None` when one is
/// degenerate (the grid is then expanded, and the split drops it as it drops any).
fn grid_tets(pts: &[[f32; 3]], dims: [usize; 3], b3: f64) -> Option<(GridTets, f64)> {
    let mut g = GridTets::new(dims, hex_pattern());
    let voxels = g.len() / 6;
    let parts: Vec<Option<(Vec<u64>, f64)>> = (0..voxels.div_ceil(CHUNK))
        .into_par_iter()
        .map(|ch| {
            let (lo, hi) = (6 * ch * CHUNK, 6 * ((ch + 1) * CHUNK).min(voxels));
            // (6 · CHUNK tetrahedra a chunk: a whole number of words.)
            let mut words = vec![0u64; (hi - lo).div_ceil(64)];
            let mut total = 0.0f64;
            for t in lo..hi {
                let v = measure(g.get(t), pts, b3)?;
                if v < 0.0 {
                    words[(t - lo) / 64] |= 1 << ((t - lo) % 64);
                }
                total += v.abs();
            }
            Some((words, total))
        })
        .collect();
    let mut words = Vec::with_capacity(g.len().div_ceil(64));
    let mut total = 0.0f64;
    for p in parts {
        let (w, t) = p?;
        words.extend_from_slice(&w);
        total += t;
    }
    g.orient(words);
    Some((g, total))
}

/// Lists a grid's voxels as hexahedra (VTK's order), the cells [`build`] splits.
fn expand_grid(a: &mut Checked, dims: [usize; 3]) -> Result<()> {
    let n = super::grid::cells_of(dims);
    if n > super::grid::MAX_GRID_CELLS {
        return Err(Error::Refused(format!(
            "{}: a {}x{}x{} grid with zero-volume tetrahedra is split as hexahedra, at most {} cells; it has {n}: \
             crop or subsample it (ParaView's Extract Subset, vtkExtractVOI)",
            a.file,
            dims[0],
            dims[1],
            dims[2],
            super::grid::MAX_GRID_CELLS
        )));
    }
    let mut conn = Conn::zeroed(8 * n);
    conn.as_mut_slice().par_chunks_mut(8).enumerate().for_each(|(c, v)| {
        for (o, i) in v.iter_mut().zip(GridTets::corners(dims, c)) {
            *o = i as u32;
        }
    });
    (a.conn, a.ends, a.types, a.grid) = (conn, Ends::Stride(8), vec![12; n], None);
    Ok(())
}

/// What a split (or a grid) made of a mesh's cells, for [`finish`].
struct Cells {
    tets: Tets,
    /// Per listed tetrahedron (empty for a grid's).
    volumes: Vec<f32>,
    source: Source,
    total: f64,
    inverted: usize,
    degenerate: usize,
    cells_in: BTreeMap<String, usize>,
    skipped: usize,
    /// Cells of the file (what cell data has a tuple for).
    ncells: usize,
}

/// The file's cell each tetrahedron came from.
enum Source {
    /// Tetrahedron t is cell t.
    Identity,
    /// One cell index per tetrahedron.
    List(Vec<u32>),
    /// A grid's: tetrahedron t is one of voxel t / 6's six.
    Voxels,
}

impl Source {
    /// The cell tetrahedron `t` came from.
    fn of(&self, t: usize) -> usize {
        match self {
            Source::Identity => t,
            Source::List(s) => s[t] as usize,
            Source::Voxels => t / 6,
        }
    }
}

/// The mesh from its points and cells: the fields checked and spread to the tetrahedra, the
/// report written.
#[allow(clippy::too_many_arguments)]
fn finish(
    file: String,
    points: Vec<[f32; 3]>,
    bounds: Aabb,
    point_fields: Vec<Field>,
    cell_fields: Vec<RawField>,
    types: &[u8],
    mut notes: Vec<String>,
    cells: Cells,
) -> Result<Loaded> {
    let Cells { tets, volumes, source, total, inverted, degenerate, cells_in, skipped, ncells } = cells;
    let bad = |section: &str, msg: String| Error::parse(&file, section, msg);
    let np = points.len();
    // Volumes are kept as f32: a tetrahedron of f32 coordinates can measure past f32's range
    // (its edges near 1e38), which no density could use.
    if let Some(t) = volumes.iter().position(|v| !v.is_finite()) {
        let cell = source.of(t);
        return Err(bad(
            "Cells",
            format!(
                "cell {cell}: its volume overflows f32 (coordinates near ±3.4e38); scale the mesh down, e.g. to metres"
            ),
        ));
    }
    // Fields.
    let mut fields = Vec::with_capacity(point_fields.len() + cell_fields.len());
    for f in point_fields {
        check_len(&file, "PointData", &f.name, f.components, f.values.len(), np)?;
        fields.push(f);
    }
    // Global cell ids (`pbvr partition`'s pieces): the hash's cell word, not a field.
    let mut cell_ids = None;
    for f in cell_fields.iter().filter(|f| f.name == CELL_ID_FIELD) {
        check_len(&file, "CellData", &f.name, f.components, f.values.len(), ncells)?;
        let identity: Vec<u32>;
        let source: &[u32] = match &source {
            Source::List(s) => s,
            Source::Identity => {
                identity = (0..tets.len() as u32).collect();
                &identity
            }
            Source::Voxels => {
                return Err(bad("CellData", format!("'{CELL_ID_FIELD}' on a grid's cells: global ids need tetrahedra")))
            }
        };
        cell_ids = Some(global_ids(&file, f, source, &types_of(types, source))?);
        notes.push(format!("global cell ids from cell data '{CELL_ID_FIELD}'"));
    }
    // (A set: a file of many arrays made this test quadratic.)
    let point_names: std::collections::HashSet<String> = fields.iter().map(|p| p.name.clone()).collect();
    for f in cell_fields.iter().filter(|f| f.name != CELL_ID_FIELD) {
        check_len(&file, "CellData", &f.name, f.components, f.values.len(), ncells)?;
        let c = f.components;
        let name = if point_names.contains(&f.name) { format!("{} (cell)", f.name) } else { f.name.clone() };
        // min/max/nonfinite over the original cells, as in the file; values per tetrahedron.
        let mut field = Field::from_f64(&name, Location::Cell, c, &f.values);
        if !matches!(source, Source::Identity) {
            field.values = (0..tets.len())
                .into_par_iter()
                .flat_map_iter(|t| {
                    let s = source.of(t);
                    f.values[s * c..(s + 1) * c].iter().map(|&v| v as f32)
                })
                .collect();
        }
        fields.push(field);
    }
    for f in &fields {
        if f.nonfinite > 0 {
            notes.push(format!("field '{}' has {} non-finite values", f.name, f.nonfinite));
        }
    }
    if inverted > 0 {
        notes.push(format!("{inverted} inverted tetrahedra re-oriented"));
    }
    if degenerate > 0 {
        notes.push(format!("{degenerate} zero-volume tetrahedra dropped"));
    }
    let mesh = Mesh { points, tets, volumes, total_volume: total, bounds, fields, cell_ids };
    let report = LoadReport {
        cells_in,
        skipped_cells: skipped,
        inverted_fixed: inverted,
        degenerate_dropped: degenerate,
        notes,
        ..LoadReport::default()
    };
    Ok(Loaded { mesh, report })
}

/// Refuses an array of `len` values that is not `tuples` tuples of `components` (≥ 1) values.
pub(crate) fn check_len(
    file: &str,
    section: &str,
    name: &str,
    components: usize,
    len: usize,
    tuples: usize,
) -> Result<()> {
    if components == 0 || Some(len) != tuples.checked_mul(components) {
        return Err(Error::parse(
            file,
            &format!("{section}/{name}"),
            format!(
                "wrong array length: field '{name}' has {len} values, expected {tuples} tuples × {components} components"
            ),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit_raw(points: Vec<[f64; 3]>, conn: Vec<i64>, code: u8) -> RawMesh {
        let n = conn.len();
        RawMesh { points, connectivity: conn, offsets: vec![n], types: vec![code], ..RawMesh::default() }
    }

    fn cube() -> Vec<[f64; 3]> {
        // VTK hexahedron order.
        vec![
            [0., 0., 0.],
            [1., 0., 0.],
            [1., 1., 0.],
            [0., 1., 0.],
            [0., 0., 1.],
            [1., 0., 1.],
            [1., 1., 1.],
            [0., 1., 1.],
        ]
    }

    #[test]
    fn hexahedron_gives_six_positive_tets_of_volume_one() {
        let l = assemble(unit_raw(cube(), (0..8).collect(), 12)).unwrap();
        assert_eq!(l.mesh.tets.len(), 6);
        assert!((l.mesh.total_volume - 1.0).abs() < 1e-12);
        assert_eq!(l.report.inverted_fixed, 0);
    }

    #[test]
    fn wedge_and_pyramid_counts() {
        let w = vec![[0., 0., 0.], [1., 0., 0.], [0., 1., 0.], [0., 0., 1.], [1., 0., 1.], [0., 1., 1.]];
        let l = assemble(unit_raw(w, (0..6).collect(), 13)).unwrap();
        assert_eq!(l.mesh.tets.len(), 3);
        assert!((l.mesh.total_volume - 0.5).abs() < 1e-12);
        let p = vec![[0., 0., 0.], [1., 0., 0.], [1., 1., 0.], [0., 1., 0.], [0.5, 0.5, 1.]];
        // Apex with the smallest index too.
        for conn in [vec![0, 1, 2, 3, 4], vec![1, 2, 3, 4, 0]] {
            let mut pts = p.clone();
            if conn[0] == 1 {
                pts = vec![p[4], p[0], p[1], p[2], p[3]];
            }
            let l = assemble(unit_raw(pts, conn, 14)).unwrap();
            assert_eq!(l.mesh.tets.len(), 2);
            assert!((l.mesh.total_volume - 1.0 / 3.0).abs() < 1e-12);
        }
    }

    #[test]
    fn two_hexes_share_their_face_diagonal() {
        // Two unit cubes side by side along x, sharing face x = 1.
        let mut pts = cube();
        pts.extend([[2., 0., 0.], [2., 1., 0.], [2., 0., 1.], [2., 1., 1.]]);
        let conn = vec![0, 1, 2, 3, 4, 5, 6, 7, 1, 8, 9, 2, 5, 10, 11, 6];
        let raw = RawMesh {
            points: pts,
            connectivity: conn,
            offsets: vec![8, 16],
            types: vec![12, 12],
            ..RawMesh::default()
        };
        let l = assemble(raw).unwrap();
        // Triangles on the shared face (points 1, 2, 5, 6) from each side must be equal sets.
        let shared = [1u32, 2, 5, 6];
        let faces = |range: std::ops::Range<usize>| {
            let mut fs = Vec::new();
            for t in &l.mesh.tets.to_vec()[range] {
                let on: Vec<u32> = t.iter().copied().filter(|v| shared.contains(v)).collect();
                if on.len() == 3 {
                    let mut f = on.clone();
                    f.sort();
                    fs.push(f);
                }
            }
            fs.sort();
            fs
        };
        assert_eq!(faces(0..6), faces(6..12));
        assert_eq!(faces(0..6).len(), 2);
    }

    #[test]
    fn tet10_splits_into_eight_of_equal_total() {
        let c = [[0., 0., 0.], [1., 0., 0.], [0., 1., 0.], [0., 0., 1.]];
        let mid = |a: usize, b: usize| [0, 1, 2].map(|k| 0.5 * (c[a][k] + c[b][k]));
        let mut pts = c.to_vec();
        for (a, b) in [(0, 1), (1, 2), (2, 0), (0, 3), (1, 3), (2, 3)] {
            pts.push(mid(a, b));
        }
        let l = assemble(unit_raw(pts, (0..10).collect(), 24)).unwrap();
        assert_eq!(l.mesh.tets.len(), 8);
        assert!((l.mesh.total_volume - 1.0 / 6.0).abs() < 1e-12);
        for v in &l.mesh.volumes {
            assert!((*v as f64 - 1.0 / 48.0).abs() < 1e-7);
        }
    }

    #[test]
    fn inverted_and_degenerate_are_fixed_and_counted() {
        let pts = vec![[0., 0., 0.], [1., 0., 0.], [0., 1., 0.], [0., 0., 1.], [1., 1., 0.]];
        let raw = RawMesh {
            points: pts,
            connectivity: vec![0, 2, 1, 3, 0, 1, 2, 4],
            offsets: vec![4, 8],
            types: vec![10, 10],
            ..RawMesh::default()
        };
        let l = assemble(raw).unwrap();
        assert_eq!(l.report.inverted_fixed, 1);
        assert_eq!(l.report.degenerate_dropped, 1);
        assert_eq!(l.mesh.tets.len(), 1);
    }

    #[test]
    fn the_box_bound_never_changes_what_is_degenerate() {
        // Tetrahedra flattened towards their base, across the 1e-12 threshold, in a box whose
        // bound sits near their own scale: measured with the bound and without it (every edge).
        let mut pts = vec![[0f32, 0., 0.], [1., 0., 0.], [0., 1., 0.], [100., 100., 100.]];
        let mut tets = Vec::new();
        for k in 0..400 {
            let h = 10f64.powf(-4.0 - 0.02 * k as f64) as f32;
            pts.push([0.3, 0.3, if k % 2 == 0 { h } else { -h }]);
            tets.push([0, 1, 2, pts.len() as u32 - 1]);
        }
        let mut b = Aabb::EMPTY;
        for p in &pts {
            b.include(p.map(|c| c as f64));
        }
        let b3 = degeneracy_bound(&b);
        let (mut kept, mut dropped) = (0, 0);
        for &t in &tets {
            let (with, without) = (measure(t, &pts, b3), measure(t, &pts, f64::INFINITY));
            assert_eq!(with.map(f64::to_bits), without.map(f64::to_bits), "{t:?}");
            if with.is_some() {
                kept += 1;
            } else {
                dropped += 1;
            }
        }
        assert!(kept > 0 && dropped > 0, "{kept} kept, {dropped} dropped: the threshold was not crossed");
    }

    #[test]
    fn equal_cells_are_recognised_from_their_offsets() {
        assert!(matches!(Ends::from_offsets(vec![4, 8, 12]), Ends::Stride(4)));
        for odd in [vec![4, 8, 13], vec![4, 9, 12], vec![0, 0], vec![]] {
            let e = Ends::from_offsets(odd.clone());
            assert!(matches!(&e, Ends::List(v) if *v == odd), "{odd:?}");
        }
        assert_eq!(Ends::Stride(4).range(2), 8..12);
        assert_eq!(Ends::List(vec![3, 7]).range(1), 3..7);
    }

    #[test]
    fn volumes_taken_by_a_reader_are_used_and_oriented_as_measured_here() {
        // The same tetrahedra with volumes a reader measured (Sums::add, chunk by chunk), and
        // without: the same mesh (the inverted one turned, the degenerate one dropped).
        let pts = vec![[0., 0., 0.], [1., 0., 0.], [0., 1., 0.], [0., 0., 1.], [1., 1., 0.]];
        let tets = vec![[0, 1, 2, 3], [0, 2, 1, 3], [0, 1, 2, 4], [1, 2, 3, 0]];
        let plain = assemble(RawMesh::tetrahedra(pts.clone(), tets.clone())).unwrap();
        let mut c = check(RawMesh::tetrahedra(pts, tets)).unwrap();
        let q: Vec<[u32; 4]> = c.conn.as_slice().chunks(4).map(|t| [t[0], t[1], t[2], t[3]]).collect();
        let mut vol = vec![0f32; q.len()];
        let sums = measure_tets(&q, &c.points, degeneracy_bound(&c.bounds), &mut vol);
        // ([1, 2, 3, 0] is an odd permutation of the positive [0, 1, 2, 3].)
        assert_eq!((sums.inverted, sums.degenerate), (2, 1));
        c.measured = Some(Measured::from_parts(vol, &[sums]));
        let pre = build(c).unwrap();
        assert_eq!(pre.mesh.tets, plain.mesh.tets);
        assert_eq!(pre.mesh.volumes, plain.mesh.volumes);
        assert_eq!(pre.mesh.total_volume, plain.mesh.total_volume);
        assert_eq!((pre.report.inverted_fixed, pre.report.degenerate_dropped), (2, 1));
        // Independently: three tetrahedra of 1/6, all positive.
        assert_eq!(plain.mesh.tets.len(), 3);
        assert!((plain.mesh.total_volume - 0.5).abs() < 1e-12);
        for t in &plain.mesh.tets {
            let q = t.map(|i| plain.mesh.points[i as usize].map(|x| x as f64));
            assert!(signed_volume(q[0], q[1], q[2], q[3]) > 0.0, "{t:?}");
        }
    }

    #[test]
    fn bad_index_and_nan_are_refused() {
        let e = assemble(unit_raw(cube(), vec![0, 1, 2, 9], 10)).unwrap_err().to_string();
        assert!(e.contains("out of range") && e.contains("cell 0") && e.contains("9"), "{e}");
        let mut pts = cube();
        pts[3][1] = f64::NAN;
        let e = assemble(unit_raw(pts, vec![0, 1, 2, 4], 10)).unwrap_err().to_string();
        assert!(e.contains("NaN") && e.contains("point 3"), "{e}");
    }
}

//! The tetrahedral mesh model every stage consumes: points (f32), tetrahedra
//! (4 × u32, positively oriented: listed, or derived from a grid's extent, [`Tets`]),
//! named fields, bounds and per-cell volumes.
//!
//! Memory per listed tetrahedron: 16 B connectivity + 4 B volume (f32, computed in
//! f64) = 20 B, plus per point 12 B position + 4 B per field component; a
//! tetrahedral mesh has about 6 tetrahedra per point, so a 1 M-cell mesh with
//! one scalar field takes about 20 + 16/6 ≈ 23 B/cell (≈ 23 MB). A grid's
//! tetrahedra take at most 1 bit each (their volumes are measured when asked),
//! so a grid costs its points and fields: 16 B a point with one scalar. Nothing here
//! depends on a render setting.

use crate::error::{Error, Result};
use rayon::prelude::*;

mod tets;
pub use tets::{GridTets, Tets};

/// Where a field's values live.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Location {
    /// One value (tuple) per point; interpolated linearly inside each tetrahedron.
    Point,
    /// One value (tuple) per tetrahedron (a split cell gives its value to each
    /// of its pieces); drawn constant per cell, or averaged to points with
    /// [`Mesh::cell_to_point`].
    Cell,
}

/// A named array of `components` values per point or per tetrahedron.
#[derive(Clone, Debug)]
pub struct Field {
    /// Name as in the file.
    pub name: String,
    /// Point or cell data.
    pub location: Location,
    /// Values per tuple (1 for a scalar, 3 for a vector, ...).
    pub components: usize,
    /// Interleaved values, `components` per point (or per tetrahedron).
    pub values: Vec<f32>,
    /// Smallest finite value over all components (computed from the file's precision).
    pub min: f64,
    /// Largest finite value over all components.
    pub max: f64,
    /// Count of NaN/±Inf values over all components.
    pub nonfinite: usize,
    /// The expression it was derived from (a scene's `derived_fields`, see [`crate::derive`]);
    /// `None` for a field read from a file or given as an array.
    pub expression: Option<String>,
}

impl Field {
    /// Builds a field from f64 values, computing min/max over finite values and
    /// counting the non-finite ones.
    pub fn from_f64(name: &str, location: Location, components: usize, values: &[f64]) -> Field {
        let (mut min, mut max, mut nonfinite) = (f64::INFINITY, f64::NEG_INFINITY, 0usize);
        let mut out = Vec::with_capacity(values.len());
        for &v in values {
            if v.is_finite() {
                min = min.min(v);
                max = max.max(v);
            } else {
                nonfinite += 1;
            }
            out.push(v as f32);
        }
        if min > max {
            (min, max) = (f64::NAN, f64::NAN);
        }
        Field { name: name.to_string(), location, components, values: out, min, max, nonfinite, expression: None }
    }

    /// Number of tuples (points or tetrahedra) the field covers.
    pub fn tuples(&self) -> usize {
        self.values.len() / self.components.max(1)
    }

    /// The magnitude of each tuple as a new scalar field named `NAME_magnitude`.
    pub fn magnitude(&self) -> Field {
        let c = self.components.max(1);
        let mags: Vec<f64> = self
            .values
            .chunks_exact(c)
            .map(|t| t.iter().map(|&v| (v as f64) * (v as f64)).sum::<f64>().sqrt())
            .collect();
        Field::from_f64(&format!("{}_magnitude", self.name), self.location, 1, &mags)
    }

    /// Component `k` of each tuple as a new scalar field named `NAME_k`.
    pub fn component(&self, k: usize) -> Field {
        let c = self.components.max(1);
        let vals: Vec<f64> = self.values.chunks_exact(c).map(|t| t[k] as f64).collect();
        Field::from_f64(&format!("{}_{}", self.name, k), self.location, 1, &vals)
    }
}

/// ParaView's name of component `k` of an array of `n` components (ParaView's
/// vtkPVPostFilterPrivateTools::DefaultComponentName): X, Y, Z for 2–3 components; XX, YY, ZZ, XY,
/// YZ, XZ for 6 (a symmetric tensor); the index otherwise.
pub fn paraview_component_name(k: usize, n: usize) -> String {
    match n {
        2 | 3 => ["X", "Y", "Z"][k.min(2)].to_string(),
        6 => ["XX", "YY", "ZZ", "XY", "YZ", "XZ"][k.min(5)].to_string(),
        _ => k.to_string(),
    }
}

/// Axis-aligned bounding box.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// Smallest corner.
    pub min: [f64; 3],
    /// Largest corner.
    pub max: [f64; 3],
}

impl Aabb {
    /// The empty box (min = +inf, max = -inf).
    pub const EMPTY: Aabb = Aabb { min: [f64::INFINITY; 3], max: [f64::NEG_INFINITY; 3] };

    /// Grows the box to contain `p`.
    pub fn include(&mut self, p: [f64; 3]) {
        for k in 0..3 {
            self.min[k] = self.min[k].min(p[k]);
            self.max[k] = self.max[k].max(p[k]);
        }
    }

    /// `[xmin, xmax, ymin, ymax, zmin, zmax]`, VTK's order.
    pub fn vtk_bounds(&self) -> [f64; 6] {
        [self.min[0], self.max[0], self.min[1], self.max[1], self.min[2], self.max[2]]
    }

    /// Centre of the box.
    pub fn center(&self) -> [f64; 3] {
        [0, 1, 2].map(|k| 0.5 * (self.min[k] + self.max[k]))
    }

    /// Length of the diagonal.
    pub fn diagonal(&self) -> f64 {
        (0..3).map(|k| (self.max[k] - self.min[k]).powi(2)).sum::<f64>().sqrt()
    }

    /// The 8 corners.
    pub fn corners(&self) -> [[f64; 3]; 8] {
        let (a, b) = (self.min, self.max);
        std::array::from_fn(|i| {
            [
                if i & 1 == 0 { a[0] } else { b[0] },
                if i & 2 == 0 { a[1] } else { b[1] },
                if i & 4 == 0 { a[2] } else { b[2] },
            ]
        })
    }
}

/// Signed volume of the tetrahedron (a, b, c, d): positive when (b-a, c-a, d-a)
/// is right-handed (VTK/gmsh convention). Computed in f64.
pub fn signed_volume(a: [f64; 3], b: [f64; 3], c: [f64; 3], d: [f64; 3]) -> f64 {
    let u = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
    let v = [c[0] - a[0], c[1] - a[1], c[2] - a[2]];
    let w = [d[0] - a[0], d[1] - a[1], d[2] - a[2]];
    (u[0] * (v[1] * w[2] - v[2] * w[1]) - u[1] * (v[0] * w[2] - v[2] * w[0]) + u[2] * (v[0] * w[1] - v[1] * w[0])) / 6.0
}

/// Name of the cell data array that carries global cell ids ([`Mesh::cell_ids`]); the readers
/// take it out of the fields.
pub const CELL_ID_FIELD: &str = "pbvr_cell_id";

/// A validated tetrahedral mesh with its fields.
#[derive(Clone, Debug)]
pub struct Mesh {
    /// Point positions.
    pub points: Vec<[f32; 3]>,
    /// Tetrahedra as point indices, each with positive signed volume: a list, or derived from
    /// a grid's extent.
    pub tets: Tets,
    /// Volume of each listed tetrahedron (computed in f64, stored as f32); empty for a grid's,
    /// which [`Mesh::volume`] measures when asked. Read through [`Mesh::volume`].
    pub(crate) volumes: Vec<f32>,
    /// Sum of the tetrahedra's volumes, accumulated in f64.
    pub total_volume: f64,
    /// Bounding box of the points.
    pub bounds: Aabb,
    /// Point and cell fields.
    pub fields: Vec<Field>,
    /// Global cell id per tetrahedron, when the mesh is one piece of a larger one (read from a
    /// `.pvtu` written by `pbvr partition`, or kept by a spatial slice): the cell word of the
    /// particle hash, so a piece draws exactly the particles the whole mesh draws in those
    /// cells. `None`: the tetrahedron's index (a whole mesh). See [`Mesh::cell_id`].
    pub cell_ids: Option<Vec<u32>>,
}

impl Mesh {
    /// Builds a mesh from positively oriented, non-degenerate tetrahedra:
    /// checks indices and coordinates, computes volumes and bounds. Use the
    /// loaders (`io`) for raw file data, which also orient and drop cells.
    pub fn new(points: Vec<[f32; 3]>, tets: impl Into<Vec<[u32; 4]>>, fields: Vec<Field>) -> Result<Mesh> {
        let tets: Vec<[u32; 4]> = tets.into();
        let mut bounds = Aabb::EMPTY;
        for (i, p) in points.iter().enumerate() {
            if !p.iter().all(|c| c.is_finite()) {
                return Err(Error::invalid(format!("point {i} has a non-finite coordinate {p:?}")));
            }
            bounds.include(p.map(|c| c as f64));
        }
        let n = points.len() as u64;
        let mut volumes = Vec::with_capacity(tets.len());
        let mut total = 0.0f64;
        for (c, t) in tets.iter().enumerate() {
            if let Some(&bad) = t.iter().find(|&&i| i as u64 >= n) {
                return Err(Error::invalid(format!(
                    "tetrahedron {c} names point {bad}, but there are only {n} points"
                )));
            }
            let p = t.map(|i| points[i as usize].map(|x| x as f64));
            let v = signed_volume(p[0], p[1], p[2], p[3]);
            if v.is_nan() || v <= 0.0 {
                return Err(Error::invalid(format!(
                    "tetrahedron {c} has non-positive volume {v:e} (inverted or degenerate)"
                )));
            }
            total += v;
            volumes.push(v as f32);
        }
        for f in &fields {
            let want = match f.location {
                Location::Point => points.len(),
                Location::Cell => tets.len(),
            };
            if f.values.len() != want * f.components {
                return Err(Error::invalid(format!(
                    "field '{}' has {} values, expected {} × {}",
                    f.name,
                    f.values.len(),
                    want,
                    f.components
                )));
            }
        }
        Ok(Mesh { points, tets: Tets::List(tets), volumes, total_volume: total, bounds, fields, cell_ids: None })
    }

    /// Looks a field up by name. For a field `NAME` of several components,
    /// `NAME_magnitude` and `NAME_k` (k from 0) derive its magnitude and component k
    /// when no field of that exact name exists; ParaView's spellings are aliases,
    /// case-insensitive: `NAME_Magnitude`, `NAME_X`/`_Y`/`_Z` (2–3 components),
    /// `NAME_XX`, `_YY`, `_ZZ`, `_XY`, `_YZ`, `_XZ` (6-component symmetric tensors).
    pub fn field(&self, name: &str) -> Result<std::borrow::Cow<'_, Field>> {
        if let Some(f) = self.fields.iter().find(|f| f.name == name) {
            return Ok(std::borrow::Cow::Borrowed(f));
        }
        for f in self.fields.iter().filter(|f| f.components > 1) {
            let Some(suffix) = name.strip_prefix(f.name.as_str()).and_then(|r| r.strip_prefix('_')) else {
                continue;
            };
            if suffix.eq_ignore_ascii_case("magnitude") {
                return Ok(std::borrow::Cow::Owned(f.magnitude()));
            }
            let k = suffix.parse::<usize>().ok().or_else(|| {
                (0..f.components).find(|&k| paraview_component_name(k, f.components).eq_ignore_ascii_case(suffix))
            });
            if let Some(k) = k.filter(|&k| k < f.components) {
                return Ok(std::borrow::Cow::Owned(f.component(k)));
            }
        }
        let mut names = Vec::new();
        for f in &self.fields {
            names.push(f.name.clone());
            if f.components > 1 {
                names.push(format!("{}_magnitude", f.name));
                names.extend((0..f.components).map(|k| format!("{}_{k}", f.name)));
            }
        }
        Err(Error::MissingField { name: name.to_string(), available: names.join(", ") })
    }

    /// The scalars derived from each field of several components, as `info` lists
    /// them: its magnitude, then each component.
    pub fn derived_fields(&self, field: &Field) -> Vec<Field> {
        if field.components <= 1 {
            return Vec::new();
        }
        std::iter::once(field.magnitude()).chain((0..field.components).map(|k| field.component(k))).collect()
    }

    /// Averages a cell field to the points (volume-weighted over the
    /// tetrahedra around each point); a point field is returned unchanged.
    pub fn cell_to_point(&self, field: &Field) -> Field {
        if field.location == Location::Point {
            return field.clone();
        }
        let c = field.components.max(1);
        let mut acc = vec![0.0f64; self.points.len() * c];
        let mut w = vec![0.0f64; self.points.len()];
        for (t, tet) in self.tets.iter().enumerate() {
            let vol = self.volume(t) as f64;
            for p in tet {
                w[p as usize] += vol;
                for k in 0..c {
                    acc[p as usize * c + k] += vol * field.values[t * c + k] as f64;
                }
            }
        }
        for (p, &wp) in w.iter().enumerate() {
            for k in 0..c {
                acc[p * c + k] = if wp > 0.0 { acc[p * c + k] / wp } else { f64::NAN };
            }
        }
        Field::from_f64(&field.name, Location::Point, c, &acc)
    }

    /// Bytes held by the mesh (points, tetrahedra, volumes, fields).
    pub fn memory_bytes(&self) -> usize {
        self.points.len() * 12
            + self.tets.memory_bytes()
            + self.volumes.len() * 4
            + self.fields.iter().map(|f| f.values.len() * 4 + f.name.len()).sum::<usize>()
    }

    /// The hash's cell word of tetrahedron `c`: its global id when the mesh carries
    /// [`Mesh::cell_ids`], else `c`.
    #[inline]
    pub fn cell_id(&self, c: usize) -> u32 {
        match &self.cell_ids {
            Some(ids) => ids[c],
            None => c as u32,
        }
    }

    /// Volume of tetrahedron `c` (computed in f64, rounded to f32): stored for a list, measured
    /// from the points for a grid's (the same value either way).
    #[inline]
    pub fn volume(&self, c: usize) -> f32 {
        match &self.tets {
            Tets::List(_) => self.volumes[c],
            Tets::Grid(g) => {
                let t = g.get(c);
                signed_volume(self.point(t[0]), self.point(t[1]), self.point(t[2]), self.point(t[3])) as f32
            }
        }
    }

    /// Every tetrahedron's volume ([`Mesh::volume`]) in order.
    pub fn volumes(&self) -> Vec<f32> {
        match &self.tets {
            Tets::List(_) => self.volumes.clone(),
            Tets::Grid(_) => (0..self.tets.len()).into_par_iter().map(|c| self.volume(c)).collect(),
        }
    }

    /// Position of point `i` in f64.
    #[inline]
    pub fn point(&self, i: u32) -> [f64; 3] {
        self.points[i as usize].map(|x| x as f64)
    }
}

//! Gradients of the drawn field for shading (docs/rendering.md, "Shading"):
//! each tetrahedron's constant gradient of the linear interpolant, and per
//! vertex the volume-weighted mean of its cells' gradients (smooth normals,
//! interpolated linearly in each cell, so continuous across cells; exact for a
//! linear field, on the boundary too). Cell data is first averaged to the
//! points (volume-weighted), since a field constant per cell has no gradient
//! inside one. Made once per field and kept by the frame.

use super::Scalars;
use crate::mesh::{signed_volume, Mesh};
use crate::scene::shading::NormalsKind;
use rayon::prelude::*;

/// The gradient a shaded particle's normal comes from, per point (smooth) or per cell (flat).
#[derive(Clone, Debug)]
pub enum Gradients {
    /// One gradient per point, interpolated in the cell.
    Point(Vec<[f32; 3]>),
    /// One gradient per tetrahedron.
    Cell(Vec<[f32; 3]>),
}

impl Gradients {
    /// The gradients of `scalars` over `mesh` for `kind` of normals.
    pub fn of(mesh: &Mesh, scalars: Scalars<'_>, kind: NormalsKind) -> Gradients {
        let averaged;
        let point: &[f32] = match scalars {
            Scalars::Point(v) => v,
            Scalars::Cell(v) => {
                averaged = cell_to_point(mesh, v);
                &averaged
            }
        };
        let cells = cell_gradients(mesh, point);
        match kind {
            NormalsKind::Flat => Gradients::Cell(cells.iter().map(|(g, _)| g.map(|c| c as f32)).collect()),
            NormalsKind::Smooth => {
                let mut sum = vec![([0.0f64; 3], 0.0f64); mesh.points.len()];
                for (t, (g, v)) in mesh.tets.iter().zip(&cells) {
                    for p in t {
                        let s = &mut sum[p as usize];
                        for k in 0..3 {
                            s.0[k] += v * g[k];
                        }
                        s.1 += v;
                    }
                }
                Gradients::Point(
                    sum.par_iter().map(|(g, v)| if *v > 0.0 { g.map(|c| (c / v) as f32) } else { [0.0; 3] }).collect(),
                )
            }
        }
    }

    /// The gradient at the four vertices of tetrahedron `cell` (equal for flat normals).
    #[inline]
    pub fn at(&self, mesh: &Mesh, cell: usize) -> [[f32; 3]; 4] {
        match self {
            Gradients::Point(g) => mesh.tets.get(cell).map(|i| g[i as usize]),
            Gradients::Cell(g) => [g[cell]; 4],
        }
    }

    /// The values' identity for caches keyed by what they were made from (their address and
    /// count, and whether they are per cell). The frame makes a replacement before it drops
    /// the gradients it replaces, so the two never share an address.
    pub fn identity(&self) -> (usize, usize, bool) {
        match self {
            Gradients::Point(g) => (g.as_ptr() as usize, g.len(), false),
            Gradients::Cell(g) => (g.as_ptr() as usize, g.len(), true),
        }
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        match self {
            Gradients::Point(g) | Gradients::Cell(g) => g.len() * 12,
        }
    }
}

/// The gradient of the linear interpolant of `s` over the tetrahedron `p` (zero for a
/// degenerate one).
pub fn tet_gradient(p: [[f64; 3]; 4], s: [f64; 4]) -> [f64; 3] {
    let e = [1, 2, 3].map(|k| [p[k][0] - p[0][0], p[k][1] - p[0][1], p[k][2] - p[0][2]]);
    let d = [s[1] - s[0], s[2] - s[0], s[3] - s[0]];
    // g solves e_k · g = d_k: g = (d0 (e1×e2) + d1 (e2×e0) + d2 (e0×e1)) / (e0 · (e1×e2)).
    let cross =
        |a: [f64; 3], b: [f64; 3]| [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]];
    let c = [cross(e[1], e[2]), cross(e[2], e[0]), cross(e[0], e[1])];
    let det = e[0][0] * c[0][0] + e[0][1] * c[0][1] + e[0][2] * c[0][2];
    if !(det.abs() > 0.0) {
        return [0.0; 3];
    }
    std::array::from_fn(|k| (d[0] * c[0][k] + d[1] * c[1][k] + d[2] * c[2][k]) / det)
}

/// Per tetrahedron: its gradient of the point values `v` and its volume.
fn cell_gradients(mesh: &Mesh, v: &[f32]) -> Vec<([f64; 3], f64)> {
    mesh.tets
        .par_iter()
        .map(|t| {
            let p = t.map(|i| mesh.point(i));
            let s = t.map(|i| v[i as usize] as f64);
            let vol = signed_volume(p[0], p[1], p[2], p[3]).abs();
            let g = tet_gradient(p, s);
            if g.iter().all(|c| c.is_finite()) {
                (g, vol)
            } else {
                ([0.0; 3], 0.0)
            }
        })
        .collect()
}

/// Cell values averaged to the points, weighted by the cells' volumes.
fn cell_to_point(mesh: &Mesh, v: &[f32]) -> Vec<f32> {
    let mut sum = vec![(0.0f64, 0.0f64); mesh.points.len()];
    for (t, &c) in mesh.tets.iter().zip(v) {
        let p = t.map(|i| mesh.point(i));
        let vol = signed_volume(p[0], p[1], p[2], p[3]).abs();
        if !(c.is_finite()) {
            continue;
        }
        for i in t {
            sum[i as usize].0 += vol * c as f64;
            sum[i as usize].1 += vol;
        }
    }
    sum.iter().map(|(s, w)| if *w > 0.0 { (s / w) as f32 } else { 0.0 }).collect()
}

/// The floor below which a particle is drawn unshaded: |∇s|² < (1 % of the field's range
/// `[min, max]` ÷ the mesh's bounding-box diagonal)². Both come from the field's and the mesh's
/// own records, so a distributed renderer that agrees them across its pieces (`--mpi` does) gets
/// the whole mesh's floor on every piece.
pub fn gradient_floor2(mesh: &Mesh, min: f64, max: f64) -> f32 {
    let range = if max > min { max - min } else { 0.0 };
    let diag = mesh.bounds.diagonal();
    let g = if diag > 0.0 && range.is_finite() { 0.01 * range / diag } else { 0.0 };
    (g * g) as f32
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{Field, Location};

    /// A generated block over [0, 2] × [0, 1] × [0, 1] with point field s = 1 + 2x − 3y + 0.5z.
    fn cube() -> Mesh {
        let m =
            crate::generate::Block { dims: [3, 2, 2], lo: [0.0; 3], hi: [2.0, 1.0, 1.0] }.build(&["linear"]).unwrap();
        let s: Vec<f64> =
            m.points.iter().map(|p| 1.0 + 2.0 * p[0] as f64 - 3.0 * p[1] as f64 + 0.5 * p[2] as f64).collect();
        Mesh::new(m.points, m.tets, vec![Field::from_f64("s", Location::Point, 1, &s)]).unwrap()
    }

    #[test]
    fn a_linear_field_has_its_gradient_everywhere() {
        let m = cube();
        let f = m.field("s").unwrap();
        let scalars = Scalars::of(&f, false).unwrap();
        for kind in [NormalsKind::Smooth, NormalsKind::Flat] {
            let g = Gradients::of(&m, scalars, kind);
            for c in 0..m.tets.len() {
                for v in g.at(&m, c) {
                    for (got, want) in v.iter().zip([2.0f32, -3.0, 0.5]) {
                        assert!((got - want).abs() < 1e-5, "{kind:?} cell {c}: {v:?}");
                    }
                }
            }
        }
        // s runs from 1 − 3 = −2 to 1 + 4 + 0.5 = 5.5 over a diagonal of √6.
        let want = 0.01 * 7.5 / 6f64.sqrt();
        assert!((gradient_floor2(&m, f.min, f.max) as f64 - want * want).abs() < 1e-9);
        assert_eq!(tet_gradient([[0.0; 3]; 4], [1.0, 2.0, 3.0, 4.0]), [0.0; 3]);
    }
}

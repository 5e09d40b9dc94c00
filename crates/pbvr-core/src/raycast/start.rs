//! Where the rays of a frame start (docs/scene.md: at the eye, t = 0). Owns the
//! choice between the three cases and the location of the eye:
//! - the eye's box outside the mesh's bounding box (perspective), or the plane
//!   through the eye missing it (orthographic): every ray starts outside the
//!   mesh and enters it at boundary faces ([`Start::Boundary`]);
//! - a perspective eye inside the box: the tetrahedra whose closed region holds
//!   the eye are found once per frame by a scan ([`EyeStar::locate`]); each ray
//!   starts in the one its direction points into ([`EyeStar::pick`]: ties on a
//!   face, edge or vertex broken by the direction), or at the boundary when
//!   there is none (the eye in a hole, or on the boundary looking out);
//! - an orthographic plane through the box: the rays' origins differ, so each ray
//!   is walked from where its line first enters the mesh, behind the eye, and
//!   composited from t = 0 on ([`Start::Behind`]).

use crate::mesh::Mesh;
use glam::DVec3;
use rayon::prelude::*;

/// Barycentric slack within which a tetrahedron counts as holding the eye: above the f32
/// rounding of the mesh's points (an eye given "on" a vertex lies ~1e-7 of a cell away from it)
/// and the tie step's reach, so the cell a tie step lands in is among those found; the part of a
/// ray before it enters a cell found this way is at most this fraction of the cell long.
const ON_CELL: f64 = 1e-5;

/// Distance, in units of a tetrahedron's longest edge, at which the direction breaks ties:
/// a ray starts in the tetrahedron that holds the point this far along it from the eye.
const TIE_STEP: f64 = 1e-6;

/// How the rays of a frame start.
#[derive(Clone, Debug)]
pub enum Start {
    /// At boundary faces beyond the eye (the eye outside the mesh).
    Boundary,
    /// Perspective, the eye inside the mesh's box: in the eye's tetrahedra, else at the boundary.
    Eye(EyeStar),
    /// Orthographic, the plane through the eye crossing the mesh's box: from the boundary behind
    /// the eye, compositing from t = 0.
    Behind,
}

/// One tetrahedron holding the eye: its barycentric coordinates at the eye and their gradients.
#[derive(Clone, Debug)]
pub struct EyeCell {
    /// The tetrahedron.
    pub tet: u32,
    /// Barycentric coordinates of the eye (vertex k's weight at index k).
    pub lambda: [f64; 4],
    /// Gradient of each barycentric coordinate, times the tie step (its change over the tie
    /// step along a unit direction is the dot product).
    grad: [DVec3; 4],
}

/// The tetrahedra whose closed region holds the eye (one when it lies inside a cell, all the
/// cells around a face, edge or vertex it lies on; none when it lies outside the mesh).
#[derive(Clone, Debug, Default)]
pub struct EyeStar {
    /// The cells, in mesh order.
    pub cells: Vec<EyeCell>,
}

impl EyeStar {
    /// Scans `mesh` (the tetrahedra for which `keep` holds) for those holding `eye`.
    pub fn locate(mesh: &Mesh, eye: DVec3, keep: impl Fn(usize) -> bool + Sync) -> EyeStar {
        let cells = (0..mesh.tets.len())
            .into_par_iter()
            .filter(|&t| keep(t))
            .filter_map(|t| {
                let p = mesh.tets.get(t).map(|v| DVec3::from(mesh.point(v)));
                // Box test first: most cells are far from the eye.
                let (lo, hi) = p.iter().fold((p[0], p[0]), |(lo, hi), &q| (lo.min(q), hi.max(q)));
                let pad = (hi - lo).max_element() * ON_CELL;
                if (eye - lo).min_element() < -pad || (hi - eye).min_element() < -pad {
                    return None;
                }
                barycentric(&p, eye).filter(|(l, _)| l.iter().all(|&x| x >= -ON_CELL)).map(|(lambda, g)| {
                    let step = TIE_STEP * longest_edge(&p);
                    EyeCell { tet: t as u32, lambda, grad: g.map(|v| v * step) }
                })
            })
            .collect();
        EyeStar { cells }
    }

    /// The cell a ray from the eye along unit direction `d` starts in: the one that holds the
    /// point a tie step along the ray best (largest smallest barycentric coordinate there), with
    /// that coordinate. The ray starts there even when the coordinate is negative (the eye on the
    /// boundary looking out, or a tie step reaching a cell beyond the slack): the walk then
    /// leaves the cell at t ≈ 0 through the face the ray crosses, into its neighbour or out of
    /// the mesh, so no part of the integral is lost. `None` when no cell holds the eye.
    #[inline]
    pub fn pick(&self, d: DVec3) -> Option<(&EyeCell, f64)> {
        let score = |c: &EyeCell| (0..4).map(|k| c.lambda[k] + c.grad[k].dot(d)).fold(f64::INFINITY, f64::min);
        let mut best: Option<(&EyeCell, f64)> = None;
        for c in &self.cells {
            let s = score(c);
            if best.is_none_or(|(_, b)| s > b) {
                best = Some((c, s));
            }
        }
        best
    }
}

/// The barycentric coordinates of `q` in the tetrahedron `p` and their gradients; `None` for a
/// flat tetrahedron.
fn barycentric(p: &[DVec3; 4], q: DVec3) -> Option<([f64; 4], [DVec3; 4])> {
    let m = glam::DMat3::from_cols(p[1] - p[0], p[2] - p[0], p[3] - p[0]);
    if !(m.determinant().abs() > 0.0) {
        return None;
    }
    // Rows of the inverse are the gradients of the weights of vertices 1..3.
    let inv = m.inverse().transpose();
    let g = [inv.x_axis, inv.y_axis, inv.z_axis];
    let r = q - p[0];
    let l = [g[0].dot(r), g[1].dot(r), g[2].dot(r)];
    let g0 = -(g[0] + g[1] + g[2]);
    Some(([1.0 - l[0] - l[1] - l[2], l[0], l[1], l[2]], [g0, g[0], g[1], g[2]]))
}

fn longest_edge(p: &[DVec3; 4]) -> f64 {
    let mut m: f64 = 0.0;
    for i in 0..4 {
        for j in i + 1..4 {
            m = m.max((p[i] - p[j]).length());
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::Block;

    /// An eye on a grid vertex of a block lies in every tetrahedron around it (the Kuhn split puts
    /// 24 around an inner vertex); each direction picks one that holds the points a little along
    /// it, checked against a direct barycentric test of a point well inside that cone.
    #[test]
    fn an_eye_on_a_vertex_picks_the_cell_each_direction_enters() {
        let m = Block { dims: [4, 4, 4], lo: [0.0; 3], hi: [4.0; 3] }.build(&["linear"]).unwrap();
        let star = EyeStar::locate(&m, DVec3::new(2.0, 2.0, 2.0), |_| true);
        assert_eq!(star.cells.len(), 24, "the Kuhn tetrahedra around an inner vertex");
        let mut picked = std::collections::HashSet::new();
        for k in 0..500u32 {
            let u = |i: u32| pbvr_kernels::hash::unit(pbvr_kernels::hash::particle_words(1, k, i, 0)[0]) as f64;
            let d = DVec3::new(u(0) - 0.5, u(1) - 0.5, u(2) - 0.5).normalize();
            let (c, score) = star.pick(d).expect("an inner vertex is surrounded by cells");
            assert!(score > 0.0, "{d}: {score}");
            let p = m.tets.get(c.tet as usize).map(|v| DVec3::from(m.point(v)));
            let (l, _) = barycentric(&p, DVec3::splat(2.0) + d * 1e-3).unwrap();
            assert!(l.iter().all(|&x| x >= -1e-9), "direction {d} picked cell {} which does not hold the ray", c.tet);
            picked.insert(c.tet);
        }
        assert!(picked.len() >= 20, "random directions reach most cells: {}", picked.len());
        // Strictly inside one cell: that cell, whatever the direction.
        let star = EyeStar::locate(&m, DVec3::new(0.3, 0.2, 0.1), |_| true);
        assert_eq!(star.cells.len(), 1);
        assert!(star.pick(DVec3::X).is_some_and(|c| c.1 > 0.0) && star.pick(-DVec3::Y).is_some_and(|c| c.1 > 0.0));
        // Outside the mesh: none.
        assert!(EyeStar::locate(&m, DVec3::new(5.0, 2.0, 2.0), |_| true).cells.is_empty());
        // On the boundary: looking in, a cell that holds the ray; looking out, none does.
        let star = EyeStar::locate(&m, DVec3::new(0.0, 1.3, 2.7), |_| true);
        assert!(!star.cells.is_empty());
        assert!(star.pick(DVec3::X).is_some_and(|c| c.1 > 0.0));
        assert!(star.pick(-DVec3::X).is_some_and(|c| c.1 < 0.0));
    }
}

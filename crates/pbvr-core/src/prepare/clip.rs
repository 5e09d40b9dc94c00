//! Frustum-clipped sampling (physical mode): a cell that straddles the view
//! frustum (the near plane or a side of the screen), or spans more than a
//! [`DEPTH_RATIO`] of view depths, draws candidates at a bound set by its
//! nearest depth over its whole volume — most of them off screen, before the
//! near plane, or far below the bound. Such a cell is bisected (longest edge,
//! exactly: midpoints of vertices and of their scalars) until each piece is
//! outside the frustum (dropped), inside it and tight (depth ratio at most
//! [`DEPTH_RATIO`]), or small (at most [`MIN_SPLIT`] expected candidates, or
//! [`MAX_DEPTH`] bisections deep); each kept piece is then sampled as a cell of
//! its own with its own bound. The pieces partition the cell, so the image stays
//! an unbiased estimate; a piece's particles are keyed by (cell, piece) through
//! `pbvr_kernels::hash::piece_stream`, so images are the same for any thread count.
//!
//! The frustum is the intersection of five half-spaces, each linear in the world
//! position through the homogeneous subpixel coordinates (X·w, Y·w, z, w):
//! z ≥ z_near, X·w ≥ 0, W·l·w − X·w ≥ 0, Y·w ≥ 0, H·l·w − Y·w ≥ 0. A piece with all
//! four vertices outside one of them is outside; one with all vertices inside
//! every one is inside.

use super::View;
use glam::{DVec3, DVec4};

/// Largest z_max / z_min of a piece that is not bisected further (the 1/z² of the density
/// bound then overshoots by at most this squared at the piece's far end).
pub const DEPTH_RATIO: f64 = 1.5;

/// Expected candidates at or below which a piece is not bisected further (a plan entry costs
/// about as much as a few candidates).
pub const MIN_SPLIT: f64 = 64.0;

/// Expected candidates above which a piece that crosses only the sides of the frustum (not the
/// near plane) and is optically thick is not split for them (see `lazy_sides`): the sampler
/// draws it as a tree that skips its off-screen parts lazily (`sample::strata`).
pub const LAZY_SIDES: f64 = 1024.0;

/// Most bisections of one cell (piece numbers are heap numbers and must fit in 32 bits).
pub const MAX_DEPTH: u32 = 30;

/// A piece of a cell split against the frustum: a tetrahedron inside the cell, sampled as a
/// cell of its own.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Piece {
    /// The cell it belongs to (keys the hash).
    pub cell: u32,
    /// Its heap number in the cell's bisection (the cell is 1, children of n are 2n and 2n + 1):
    /// the hash's ensemble word is `piece_stream(ensemble, id)`.
    pub id: u32,
    /// World positions of its four vertices.
    pub points: [[f64; 3]; 4],
    /// Barycentric weights of its four vertices in the cell (row k: vertex k).
    pub weights: [[f64; 4]; 4],
}

impl Piece {
    /// The scalar at its four vertices from the cell's vertex scalars (linear in the cell).
    #[inline]
    pub fn scalars(&self, cell: [f32; 4]) -> [f32; 4] {
        scalars_at(&self.weights, cell)
    }
}

/// The scalar at the four vertices of a tetrahedron inside a cell (rows of `weights`: each
/// vertex's barycentric weights in the cell) from the cell's vertex scalars `cell`.
#[inline]
pub fn scalars_at(weights: &[[f64; 4]; 4], cell: [f32; 4]) -> [f32; 4] {
    weights.map(|w| (0..4).map(|m| w[m] * cell[m] as f64).sum::<f64>() as f32)
}

/// Where a tetrahedron lies relative to the frustum.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    /// Wholly inside every plane.
    Inside,
    /// Wholly outside one plane.
    Outside,
    /// Crossing at least one plane.
    Straddles,
}

/// The homogeneous subpixel coordinates of world points.
pub fn homogeneous(view: &View, points: &[[f64; 3]; 4]) -> [DVec4; 4] {
    points.map(|p| view.m * DVec3::from(p).extend(1.0))
}

/// Where the tetrahedron with homogeneous vertices `h` lies relative to `view`'s frustum.
pub fn classify(view: &View, h: &[DVec4; 4]) -> Side {
    let (w, hh) = (view.width as f64, view.height as f64);
    type PlaneFn = fn(&DVec4, f64, f64, f64) -> f64;
    let planes: [PlaneFn; 5] = [
        |v, zn, _, _| v.z - zn,
        |v, _, _, _| v.x,
        |v, _, w, _| w * v.w - v.x,
        |v, _, _, _| v.y,
        |v, _, _, h| h * v.w - v.y,
    ];
    let mut straddles = false;
    for f in planes {
        let vals = h.map(|v| f(&v, view.z_near, w, hh));
        if vals.iter().all(|&x| x <= 0.0) {
            return Side::Outside;
        }
        straddles |= vals.iter().any(|&x| x < 0.0);
    }
    if straddles {
        Side::Straddles
    } else {
        Side::Inside
    }
}

/// What to do with a cell that would draw many candidates.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Decision {
    /// It lies outside the frustum: none of its particles can be drawn.
    Drop,
    /// It straddles the frustum (the near plane, or a side unless it is left to the sampler's
    /// tree: over [`LAZY_SIDES`] candidates and optically thick) or spans more than
    /// [`DEPTH_RATIO`] of depths: split it.
    Split,
    /// It is tight: sample it whole.
    Whole,
}

/// The [`Decision`] for a cell with these homogeneous vertices ([`homogeneous`]; the caller
/// checks its expected count first: cells of few candidates are sampled whole).
pub fn decide(view: &View, h: &[DVec4; 4], e: f64) -> Decision {
    match classify(view, h) {
        Side::Outside => Decision::Drop,
        Side::Straddles if !lazy_sides(view, h, e) => Decision::Split,
        Side::Straddles | Side::Inside if depth_ratio(h) > DEPTH_RATIO => Decision::Split,
        Side::Straddles | Side::Inside => Decision::Whole,
    }
}

/// Whether a tetrahedron (homogeneous vertices `h`, `e` expected candidates) that crosses only the
/// sides of the frustum is left whole for the sampler's tree (`sample::strata`) to skip its
/// off-screen part lazily: it draws more than [`LAZY_SIDES`] and is optically thick (more than
/// [`LAZY_DEPTH`] candidates per subpixel of its screen rectangle), so most of it may also be
/// hidden and splitting it here would cost plan entries for nothing. A thin one is split here:
/// the plan's exact split is finer than the tree's.
fn lazy_sides(view: &View, h: &[DVec4; 4], e: f64) -> bool {
    if e <= LAZY_SIDES || crosses_near(view, h) {
        return false;
    }
    let h = h.map(|v| v.as_vec4().to_array());
    super::ScreenRect::of(&h, view.z_near as f32).is_some_and(|r| e > LAZY_DEPTH * r.area() as f64)
}

/// Candidates per subpixel of its rectangle above which [`lazy_sides`] leaves a piece whole.
pub const LAZY_DEPTH: f64 = 1.0;

/// Whether a vertex is nearer than the near plane.
fn crosses_near(view: &View, h: &[DVec4; 4]) -> bool {
    h.iter().any(|v| v.z < view.z_near)
}

fn depth_ratio(h: &[DVec4; 4]) -> f64 {
    let zmin = h.iter().map(|v| v.z).fold(f64::INFINITY, f64::min);
    let zmax = h.iter().map(|v| v.z).fold(f64::NEG_INFINITY, f64::max);
    zmax / zmin
}

/// What splitting one cell gave.
#[derive(Clone, Copy, Debug, Default)]
pub struct SplitStats {
    /// Volume of the kept pieces.
    pub kept_volume: f64,
    /// Pieces examined (kept or dropped).
    pub visited: u64,
}

/// Splits `cell` (world vertices `points`, volume `volume`) against
/// `view`'s frustum. `bound(points, volume)` is the density bound of a tetrahedron: (expected
/// candidates, acceptance factor, smallest view depth). Each kept piece is handed to `keep`
/// with its bound.
pub fn split(
    view: &View,
    cell: u32,
    points: [[f64; 3]; 4],
    volume: f64,
    bound: impl Fn(&[[f64; 3]; 4], &[DVec4; 4], f64) -> (f64, f32, f64),
    mut keep: impl FnMut(Piece, f64, f32, f64),
) -> SplitStats {
    let mut st = SplitStats::default();
    let identity: [[f64; 4]; 4] = std::array::from_fn(|k| std::array::from_fn(|m| (k == m) as u32 as f64));
    // (points, barycentric weights, heap number, depth, volume)
    type Node = ([[f64; 3]; 4], [[f64; 4]; 4], u32, u32, f64);
    let mut stack: Vec<Node> = vec![(points, identity, 1, 0, volume)];
    while let Some((p, s, id, depth, v)) = stack.pop() {
        st.visited += 1;
        let h = homogeneous(view, &p);
        let side = classify(view, &h);
        if side == Side::Outside {
            continue;
        }
        let (e, a, zmin) = bound(&p, &h, v);
        let sides_ok = side == Side::Inside || lazy_sides(view, &h, e);
        let tight = sides_ok && depth_ratio(&h) <= DEPTH_RATIO;
        if tight || e <= MIN_SPLIT || depth >= MAX_DEPTH {
            if e > 0.0 {
                st.kept_volume += v;
                keep(Piece { cell, id, points: p, weights: s }, e, a, zmin);
            }
            continue;
        }
        let [(pa, sa), (pb, sb)] = bisect(&p, &s);
        stack.push((pb, sb, id.wrapping_mul(2).wrapping_add(1), depth + 1, 0.5 * v));
        stack.push((pa, sa, id.wrapping_mul(2), depth + 1, 0.5 * v));
    }
    st
}

/// A tetrahedron given by its world vertices and their barycentric weights in its cell.
pub type Tet = ([[f64; 3]; 4], [[f64; 4]; 4]);

/// The two halves of the tetrahedron `p` (weights `s`), cut through the midpoint of its longest
/// edge (world length; ties to the first edge in a fixed order): the first half keeps the
/// edge's first vertex (heap child 2·id), the second its other one (2·id + 1). The halves have
/// equal volumes; the one bisection of the frustum split and of deep cells (`sample::strata`).
pub fn bisect(p: &[[f64; 3]; 4], s: &[[f64; 4]; 4]) -> [Tet; 2] {
    let (i, j) = longest_edge(p);
    let (pa, pb) = halves(p, i, j);
    let (sa, sb) = halves(s, i, j);
    [(pa, sa), (pb, sb)]
}

/// The longest edge (i, j), i < j, of the tetrahedron `p` (world length; ties to the first in
/// the order (0,1), (0,2), (0,3), (1,2), (1,3), (2,3)): the edge [`bisect`] cuts.
pub fn longest_edge(p: &[[f64; 3]; 4]) -> (usize, usize) {
    const EDGES: [(usize, usize); 6] = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)];
    let len = |(i, j): (usize, usize)| DVec3::from(p[i]).distance_squared(DVec3::from(p[j]));
    let mut best = EDGES[0];
    for e in EDGES {
        if len(e) > len(best) {
            best = e;
        }
    }
    best
}

/// Per-vertex values `v` of a tetrahedron (positions, weights, homogeneous coordinates: anything
/// affine in the position) at the vertices of its two halves cut at the midpoint of edge (i, j):
/// the first half has the midpoint in place of vertex j, the second in place of vertex i.
pub fn halves<const N: usize>(v: &[[f64; N]; 4], i: usize, j: usize) -> ([[f64; N]; 4], [[f64; N]; 4]) {
    let m: [f64; N] = std::array::from_fn(|k| 0.5 * (v[i][k] + v[j][k]));
    let (mut a, mut b) = (*v, *v);
    a[j] = m;
    b[i] = m;
    (a, b)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Aabb;
    use crate::scene::camera::{Camera, Projection};

    fn view() -> View {
        let mut cam = Camera::new(
            DVec3::new(0.0, 0.0, 0.0),
            DVec3::new(0.0, 1.0, 0.0),
            DVec3::Z,
            Projection::Perspective { view_angle: 60.0 },
            64,
            48,
        )
        .unwrap();
        cam.fit_clipping(&Aabb { min: [-1.0; 3], max: [1.0; 3] });
        View::new(&cam, 2)
    }

    /// A point's frustum membership from its projection (independent of the plane functions).
    fn inside(view: &View, p: [f64; 3]) -> bool {
        let (x, y, z) = view.project(DVec3::from(p));
        z >= view.z_near && x >= 0.0 && x <= view.width as f64 && y >= 0.0 && y <= view.height as f64
    }

    #[test]
    fn pieces_partition_the_visible_part_of_a_cell_around_the_eye() {
        let v = view();
        // A cell holding the eye: most of it is behind the camera or off screen.
        let pts = [[-1.0, -1.0, -1.0], [1.5, -1.0, -1.0], [0.0, 1.5, -1.0], [0.0, 0.0, 1.5]];
        let vol = crate::mesh::signed_volume(pts[0], pts[1], pts[2], pts[3]).abs();
        let mut pieces = Vec::new();
        let st = split(
            &v,
            7,
            pts,
            vol,
            |p, _, v| (v * 1e6, 1.0, p.iter().map(|q| q[1]).fold(f64::INFINITY, f64::min)),
            |piece, e, _, _| pieces.push((piece, e)),
        );
        assert!(pieces.len() > 8, "the cell is split ({} pieces)", pieces.len());
        // Kept volume: every piece's own volume sums to the kept volume, the pieces are disjoint
        // parts of the cell, and a Monte Carlo estimate of the cell's visible volume (points of
        // a lattice inside the cell and the frustum) lies within the kept volume.
        let sum: f64 = pieces
            .iter()
            .map(|(p, _)| crate::mesh::signed_volume(p.points[0], p.points[1], p.points[2], p.points[3]).abs())
            .sum();
        assert!((sum - st.kept_volume).abs() < 1e-9 * vol, "{sum} vs {}", st.kept_volume);
        assert!(st.kept_volume < 0.5 * vol, "most of the cell is dropped: kept {} of {vol}", st.kept_volume);
        let bary = |p: [f64; 3], t: &[[f64; 3]; 4]| {
            let v0 = crate::mesh::signed_volume(t[0], t[1], t[2], t[3]);
            let w = [
                crate::mesh::signed_volume(p, t[1], t[2], t[3]) / v0,
                crate::mesh::signed_volume(t[0], p, t[2], t[3]) / v0,
                crate::mesh::signed_volume(t[0], t[1], p, t[3]) / v0,
                crate::mesh::signed_volume(t[0], t[1], t[2], p) / v0,
            ];
            (w.iter().all(|&x| x >= -1e-12), w)
        };
        let (mut visible, mut total, n) = (0u64, 0u64, 48);
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    let p = [-1.0f64; 3];
                    let q = [
                        p[0] + 2.5 * (i as f64 + 0.5) / n as f64,
                        p[1] + 2.5 * (j as f64 + 0.5) / n as f64,
                        p[2] + 2.5 * (k as f64 + 0.5) / n as f64,
                    ];
                    if !bary(q, &pts).0 {
                        continue;
                    }
                    total += 1;
                    let holders = pieces.iter().filter(|(pc, _)| bary(q, &pc.points).0).count();
                    let interior =
                        pieces.iter().filter(|(pc, _)| bary(q, &pc.points).1.iter().all(|&w| w > 1e-9)).count();
                    assert!(interior <= 1, "pieces overlap at {q:?}");
                    if inside(&v, q) {
                        visible += 1;
                        assert!(holders >= 1, "visible point {q:?} in no piece");
                    }
                }
            }
        }
        let frac = visible as f64 / total as f64;
        assert!(frac * vol <= st.kept_volume * 1.02 + 1e-3, "visible {} > kept {}", frac * vol, st.kept_volume);
        // Scalars are the linear interpolation of the cell's.
        for (pc, _) in &pieces {
            for (q, s) in pc.points.iter().zip(pc.scalars([0.0, 1.0, 2.0, 3.0])) {
                let (_, w) = bary(*q, &pts);
                let want = w[1] + 2.0 * w[2] + 3.0 * w[3];
                assert!((s as f64 - want).abs() < 1e-5, "scalar {s} vs {want}");
            }
        }
        // Heap numbers are distinct.
        let mut ids: Vec<u32> = pieces.iter().map(|(p, _)| p.id).collect();
        ids.sort();
        ids.dedup();
        assert_eq!(ids.len(), pieces.len());
    }

    #[test]
    fn classify_agrees_with_point_membership() {
        let v = view();
        let far_inside = [[0.0, 0.5, 0.0], [0.05, 0.55, 0.0], [0.0, 0.55, 0.05], [-0.05, 0.6, 0.0]];
        assert!(far_inside.iter().all(|&p| inside(&v, p)));
        let h = far_inside.map(|p| v.m * DVec3::from(p).extend(1.0));
        assert_eq!(classify(&v, &h), Side::Inside);
        let behind = far_inside.map(|p| [p[0], -p[1], p[2]]);
        let h = behind.map(|p| v.m * DVec3::from(p).extend(1.0));
        assert_eq!(classify(&v, &h), Side::Outside);
        let left = far_inside.map(|p| [p[0] - 5.0, p[1], p[2]]);
        assert!(left.iter().all(|&p| !inside(&v, p)));
        let h = left.map(|p| v.m * DVec3::from(p).extend(1.0));
        assert_eq!(classify(&v, &h), Side::Outside);
        let across = [[-5.0, 0.5, 0.0], [5.0, 0.5, 0.0], [0.0, 0.6, 0.01], [0.0, 0.5, 0.02]];
        let h = across.map(|p| v.m * DVec3::from(p).extend(1.0));
        assert_eq!(classify(&v, &h), Side::Straddles);
    }
}

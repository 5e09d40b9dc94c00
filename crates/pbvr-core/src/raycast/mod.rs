//! The exact reference renderer: one ray through each pixel centre, from the
//! eye (t = 0, docs/scene.md) on, walked from tetrahedron to tetrahedron through
//! shared faces, with the emission–absorption integral of docs/scene.md
//! evaluated per piece on which colour and opacity are linear (`integrate`).
//! Rays start anywhere ([`start`]): at boundary faces found with a BVH when the
//! eye is outside the mesh (so non-convex meshes and holes are exact: a ray may
//! leave and re-enter), in the tetrahedron holding the eye (located once per
//! frame, ties broken per ray by its direction) when a perspective eye is
//! inside it, and from where the ray's line enters the mesh behind the eye
//! (composited from t = 0) when an orthographic image plane cuts it. Parallel
//! over image rows with rayon.
//!
//! Robustness: every face and edge test is the sign of the triple product
//! d·(a′ × b′) of the ray direction with two origin-relative vertices, which is
//! exactly antisymmetric in floating point; two tetrahedra sharing a face, and a
//! boundary triangle and the tetrahedron behind it, therefore agree bit for bit
//! on whether the ray crosses it, and rays through edges or vertices neither
//! leak nor loop (a per-ray step cap counts any failure).
//!
//! [`Options::near_cut`] (off by default) keeps the old emulation of the VTK
//! reference script (`shared/datasets/make/render_scene_vtk.py`), whose ray
//! caster cannot start inside a mesh: with the camera inside the mesh's
//! bounding box only the tetrahedra entirely beyond a plane are drawn.

mod bvh;
mod integrate;
mod start;
mod topology;

use crate::error::{Error, Result};
use crate::mesh::{Location, Mesh};
use crate::picture::Picture;
use crate::prepare::gradient::{gradient_floor2, Gradients};
use crate::scene::camera::Projection;
use crate::scene::Scene;
use glam::DVec3;
use integrate::{Accum, Table};
use rayon::prelude::*;
use start::{EyeStar, Start};
use std::sync::atomic::{AtomicUsize, Ordering};
use topology::{Topology, BOUNDARY, FACES};
use web_time::Instant;

/// Side of the pixel tiles traced together.
const TILE: usize = 8;

/// Transmittance below which a ray stops (the rest adds at most this much).
pub const EARLY_TERMINATION: f64 = 1e-4;

/// Relative slack below the last exit distance within which the next entering
/// boundary face is still taken (see `Tracer::next_entry`): far above the
/// rounding of t (~1e-15 relative), far below any real gap between faces.
const REENTRY_SLACK: f64 = 1e-9;

/// Knobs of the reference renderer.
#[derive(Clone, Debug)]
pub struct Options {
    /// Near cut, as a fraction of the camera–focal distance, used when the
    /// camera is inside the mesh bounds: only the tetrahedra wholly beyond the plane normal to
    /// the view direction there are drawn, as the VTK reference script does (0.35 there).
    /// 0 (the default): never cut; rays start at the eye wherever it is.
    pub near_cut: f64,
    /// Most tetrahedra one ray may visit before it is counted as failed.
    pub step_cap: usize,
}

impl Default for Options {
    fn default() -> Self {
        Options { near_cut: 0.0, step_cap: 200_000 }
    }
}

/// What a ray-cast frame did and how long it took.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct RaycastStats {
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Tetrahedra drawn (after a near cut).
    pub tetrahedra: usize,
    /// Tetrahedra dropped by the near cut ([`Options::near_cut`], off by default).
    pub near_cut_dropped: usize,
    /// Tetrahedra holding a perspective eye (0 when it lies outside the mesh, or for an
    /// orthographic camera).
    pub eye_cells: usize,
    /// Rays that started inside the mesh, in a tetrahedron holding the eye (perspective).
    pub rays_from_eye: u64,
    /// Orthographic rays walked from behind the image plane (it cuts the mesh's box).
    pub rays_from_behind: u64,
    /// Tetrahedra visited behind the eye by those rays (walked, not composited).
    pub steps_behind: u64,
    /// Boundary triangles in the BVH.
    pub boundary_faces: usize,
    /// Faces shared by more than two tetrahedra.
    pub nonmanifold_faces: usize,
    /// BVH nodes.
    pub bvh_nodes: usize,
    /// Rays that entered the mesh at least once.
    pub rays_hit: u64,
    /// Times a ray entered the mesh through a boundary face.
    pub entries: u64,
    /// Tetrahedra visited, over all rays.
    pub steps: u64,
    /// Integrated pieces (segments split at transfer-function breakpoints).
    pub pieces: u64,
    /// Exit faces chosen by the fallback (no face passed the sign test: rounding at an edge or vertex).
    pub fallbacks: u64,
    /// Walks cut short at a fold (a face crossed into a tetrahedron lying on the
    /// same side of it: inverted or overlapping cells, e.g. crushed hexahedra)
    /// or at a revisit after fallbacks; the ray resumes at the next boundary entry.
    pub folds: u64,
    /// Rays stopped by the step cap (failures).
    pub step_cap_hits: u64,
    /// Rays stopped by early termination.
    pub early_terminated: u64,
    /// Seconds to build adjacency and BVH.
    pub prepare_s: f64,
    /// Seconds to trace the rays.
    pub trace_s: f64,
}

impl RaycastStats {
    fn add(&mut self, o: &RaycastStats) {
        self.rays_hit += o.rays_hit;
        self.rays_from_eye += o.rays_from_eye;
        self.rays_from_behind += o.rays_from_behind;
        self.steps_behind += o.steps_behind;
        self.entries += o.entries;
        self.steps += o.steps;
        self.pieces += o.pieces;
        self.fallbacks += o.fallbacks;
        self.folds += o.folds;
        self.step_cap_hits += o.step_cap_hits;
        self.early_terminated += o.early_terminated;
    }
}

/// Renders `scene` of `mesh` (the field named by `scene.field`) exactly.
pub fn render(mesh: &Mesh, scene: &Scene) -> Result<(Picture, RaycastStats)> {
    render_with(mesh, scene, &Options::default(), &|_| {})
}

/// As [`render`], calling `progress` with the fraction of rows done (from any thread).
pub fn render_with_progress(
    mesh: &Mesh,
    scene: &Scene,
    progress: &(dyn Fn(f64) + Sync),
) -> Result<(Picture, RaycastStats)> {
    render_with(mesh, scene, &Options::default(), progress)
}

/// Most tetrahedra of a grid the ray caster walks: it lists each one's neighbours ([`Topology`],
/// about 80 bytes a tetrahedron while it is built), which a listed mesh's own 20 bytes a
/// tetrahedron keep in proportion but a grid (whose tetrahedra take no memory) does not:
/// 2²⁴ of them is about 1.3 GB.
pub const MAX_GRID_TETRAHEDRA: usize = 1 << 24;

/// Refuses a grid whose neighbour lists would not fit [`MAX_GRID_TETRAHEDRA`].
fn check_topology_fits(mesh: &Mesh) -> Result<()> {
    let n = mesh.tets.len();
    if !mesh.tets.is_listed() && n > MAX_GRID_TETRAHEDRA {
        return Err(Error::Refused(format!(
            "the ray caster lists every tetrahedron's neighbours (about 80 bytes each, {:.1} GB for this grid's {n}); \
             it takes grids of at most {MAX_GRID_TETRAHEDRA} tetrahedra for now: render this one with particles \
             (--method particles), or crop or subsample it (ParaView's Extract Subset)",
            n as f64 * 80.0 / 1e9
        )));
    }
    Ok(())
}

/// As [`render_with_progress`], with explicit [`Options`].
pub fn render_with(
    mesh: &Mesh,
    scene: &Scene,
    opts: &Options,
    progress: &(dyn Fn(f64) + Sync),
) -> Result<(Picture, RaycastStats)> {
    let t0 = Instant::now();
    let field = mesh.field(scene.opacity_field())?;
    // The colour field, when it is another (`color_field`): colour from it, opacity from `field`.
    let color = match scene.color_field() == scene.opacity_field() {
        true => None,
        false => Some(mesh.field(scene.color_field())?),
    };
    for f in std::iter::once(&field).chain(color.as_ref()) {
        if f.components != 1 {
            return Err(Error::Refused(format!(
                "field '{}' has {} components; name a scalar (e.g. '{}_magnitude')",
                f.name, f.components, f.name
            )));
        }
        if f.nonfinite > 0 && !scene.pbvr.nonfinite_transparent {
            return Err(Error::Refused(format!(
                "field '{}' has {} non-finite values (set pbvr.nonfinite_transparent to draw those cells transparent)",
                f.name, f.nonfinite
            )));
        }
    }
    check_topology_fits(mesh)?;
    let cam = scene.camera;
    let mut stats = RaycastStats { width: cam.width, height: cam.height, ..Default::default() };

    // Camera inside the bounds: keep only the tetrahedra beyond the near cut.
    let b = mesh.bounds;
    let inside = (0..3).all(|k| b.min[k] <= cam.position[k] && cam.position[k] <= b.max[k]);
    let active: Option<Vec<u32>> = if inside && opts.near_cut > 0.0 {
        let dvec = cam.focal_point - cam.position;
        let n = dvec.normalize();
        let origin = cam.position + n * (opts.near_cut * dvec.length());
        let keep: Vec<u32> = (0..mesh.tets.len() as u32)
            .into_par_iter()
            .filter(|&t| mesh.tets.get(t as usize).iter().all(|&v| (DVec3::from(mesh.point(v)) - origin).dot(n) > 0.0))
            .collect();
        stats.near_cut_dropped = mesh.tets.len() - keep.len();
        Some(keep)
    } else {
        None
    };
    stats.tetrahedra = active.as_ref().map_or(mesh.tets.len(), |a| a.len());

    let topo = Topology::build(&mesh.tets, active.as_deref());
    let tris: Vec<[[f32; 3]; 3]> = topo
        .boundary
        .iter()
        .map(|&f| {
            let v = mesh.tets.get((f >> 2) as usize);
            FACES[(f & 3) as usize].map(|i| mesh.points[v[i] as usize])
        })
        .collect();
    let bvh = bvh::Bvh::build(&tris);
    stats.boundary_faces = topo.boundary.len();
    stats.nonmanifold_faces = topo.nonmanifold;
    stats.bvh_nodes = bvh.node_count();

    // Tetrahedra drawn transparent (a non-finite value at a vertex or in the cell, of either field).
    let bad = |f: &crate::mesh::Field| -> Vec<bool> {
        match f.location {
            Location::Point => {
                mesh.tets.par_iter().map(|t| t.iter().any(|&v| !f.values[v as usize].is_finite())).collect()
            }
            Location::Cell => f.values.par_iter().map(|v| !v.is_finite()).collect(),
        }
    };
    let mut transparent: Vec<bool> = if field.nonfinite > 0 { bad(&field) } else { Vec::new() };
    if let Some(c) = color.as_ref().filter(|c| c.nonfinite > 0) {
        let b = bad(c);
        transparent =
            if transparent.is_empty() { b } else { transparent.iter().zip(&b).map(|(x, y)| *x || *y).collect() };
    }
    // Where the rays start (module `start`).
    let start = if active.is_some() {
        Start::Boundary
    } else {
        match cam.projection {
            Projection::Perspective { .. } if inside => {
                let star = EyeStar::locate(mesh, cam.position, |_| true);
                stats.eye_cells = star.cells.len();
                if star.cells.is_empty() {
                    Start::Boundary
                } else {
                    Start::Eye(star)
                }
            }
            Projection::Perspective { .. } => Start::Boundary,
            Projection::Orthographic { .. } => {
                let f = cam.frame().forward;
                if b.corners().iter().any(|&c| (DVec3::from(c) - cam.position).dot(f) < 0.0) {
                    Start::Behind
                } else {
                    Start::Boundary
                }
            }
        }
    };
    // Shading: the same gradients and light as the particles' (prepare::gradient, lighting).
    let gradients = scene.shading.enabled.then(|| {
        let scalars = match field.location {
            Location::Point => crate::prepare::Scalars::Point(&field.values),
            Location::Cell => crate::prepare::Scalars::Cell(&field.values),
        };
        let g = Gradients::of(mesh, scalars, scene.shading.normals);
        (g, gradient_floor2(mesh, field.min, field.max))
    });
    let shade = gradients.as_ref().map(|(g, floor)| RayShade {
        gradients: g,
        floor2: *floor,
        lighting: scene.shading.lighting(),
        light: crate::prepare::lighting::towards_light(&scene.shading, &cam).to_array().map(|c| c as f32),
    });
    let tracer = Tracer {
        mesh,
        shade,
        values: &field.values,
        cell: field.location == Location::Cell,
        colors: color.as_ref().map(|c| (&c.values[..], c.location == Location::Cell)),
        transparent: &transparent,
        topo: &topo,
        bvh: &bvh,
        table: Table::new(&scene.transfer_function),
        step_cap: opts.step_cap,
        start: &start,
    };
    stats.prepare_s = t0.elapsed().as_secs_f64();

    let t1 = Instant::now();
    let (w, h) = (cam.width as usize, cam.height as usize);
    let bg = scene.background;
    let mut pic = Picture::filled(cam.width, cam.height, [0.0; 3]);
    let done = AtomicUsize::new(0);
    // Bands of TILE rows in parallel; inside a band, TILE x TILE tiles, so that
    // consecutive rays visit mostly the same tetrahedra (cache locality).
    let ray_stats = pic
        .pixels
        .par_chunks_mut(w * TILE)
        .enumerate()
        .map(|(band, rows)| {
            let mut st = RaycastStats::default();
            let mut scratch = Scratch::default();
            let nrows = rows.len() / w;
            for x0 in (0..w).step_by(TILE) {
                for r in 0..nrows {
                    let j = band * TILE + r;
                    for i in x0..(x0 + TILE).min(w) {
                        let (o, d) = cam.ray(i as f64 + 0.5, j as f64 + 0.5);
                        let acc = tracer.trace(o, d, &mut scratch, &mut st);
                        rows[r * w + i] = [0, 1, 2].map(|k| (acc.color[k] + acc.transmittance * bg[k]) as f32);
                    }
                }
            }
            let n = done.fetch_add(nrows, Ordering::Relaxed) + nrows;
            progress(n as f64 / h as f64);
            st
        })
        .reduce(RaycastStats::default, |mut a, b| {
            a.add(&b);
            a
        });
    stats.add(&ray_stats);
    stats.trace_s = t1.elapsed().as_secs_f64();
    Ok((pic, stats))
}

#[derive(Default)]
struct Scratch {
    stack: Vec<(u32, f64)>,
    entered: Vec<u32>,
    /// Tetrahedra left by a fallback exit in the current walk (revisit check).
    fell: Vec<u32>,
    /// Where a segment splits at breakpoints of two fields (separate colour field).
    splits: Vec<f64>,
}

/// A shaded ray cast's lighting: the opacity field's gradients (as the particles'), their
/// floor, the coefficients and the world direction towards the light.
struct RayShade<'a> {
    gradients: &'a Gradients,
    floor2: f32,
    lighting: pbvr_kernels::shade::Lighting,
    light: [f32; 3],
}

/// Most sub-steps a shaded segment is split into, and the change of the normal's direction
/// (radians) per sub-step below which no more are taken.
const SHADE_SUBSTEPS: usize = 32;
const SHADE_ANGLE: f64 = 0.05;

impl RayShade<'_> {
    /// The lighting factors (ambient + diffuse·(n·l)⁺, specular·(n·h)⁺^p) at gradient `g` seen
    /// along unit ray direction `d`: (1, 0), unshaded, below the gradient floor (the particles'
    /// rule, `pbvr_kernels::shade`).
    fn factors(&self, g: [f64; 3], d: DVec3) -> (f64, f64) {
        let g32 = g.map(|c| c as f32);
        let m2 = g32[0] * g32[0] + g32[1] * g32[1] + g32[2] * g32[2];
        if !(m2 >= self.floor2 && m2 > 0.0 && m2 < f32::INFINITY) {
            return (1.0, 0.0);
        }
        let m = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
        let n = g.map(|c| (-c / m) as f32);
        let v = (-d).to_array().map(|c| c as f32);
        let (a, b) = pbvr_kernels::shade::factors(n, self.light, v, &self.lighting);
        (a as f64, b as f64)
    }
}

/// Sub-steps for a segment whose gradient goes from `g0` to `g1`: one per [`SHADE_ANGLE`] of
/// turn of the normal, at most [`SHADE_SUBSTEPS`].
fn substeps(g0: [f64; 3], g1: [f64; 3]) -> usize {
    let (a, b) = (DVec3::from(g0), DVec3::from(g1));
    if a == b || a.length_squared() == 0.0 || b.length_squared() == 0.0 {
        return 1;
    }
    let angle = a.angle_between(b);
    (1 + (angle / SHADE_ANGLE) as usize).min(SHADE_SUBSTEPS)
}

struct Tracer<'a> {
    mesh: &'a Mesh,
    /// Shading, when the scene's block is on.
    shade: Option<RayShade<'a>>,
    values: &'a [f32],
    cell: bool,
    /// The colour field's values and whether they are cell data, when it is not `values`.
    colors: Option<(&'a [f32], bool)>,
    transparent: &'a [bool],
    topo: &'a Topology,
    bvh: &'a bvh::Bvh,
    table: Table,
    step_cap: usize,
    start: &'a Start,
}

/// `k_in` of a walk that starts inside a tetrahedron (no entry face).
const NO_FACE: usize = 4;

/// d · (a × b): the side of edge a→b the ray passes (origin-relative points);
/// exactly antisymmetric in a and b.
#[inline(always)]
fn side(d: DVec3, a: DVec3, b: DVec3) -> f64 {
    d.dot(a.cross(b))
}

impl Tracer<'_> {
    #[inline]
    fn rel(&self, v: u32, o: DVec3) -> DVec3 {
        DVec3::from(self.mesh.point(v)) - o
    }

    /// (Opacity scalar, colour scalar) at a point of tetrahedron `t` with the given vertex
    /// weights (the two are one when the scene colours by its field).
    #[inline]
    fn scalar(&self, t: usize, verts: [u32; 3], l: [f64; 3]) -> (f64, f64) {
        let at = |values: &[f32], cell: bool| -> f64 {
            if cell {
                values[t] as f64
            } else {
                (0..3).map(|k| l[k] * values[verts[k] as usize] as f64).sum()
            }
        };
        let s = at(self.values, self.cell);
        (s, self.colors.map_or(s, |(c, cell)| at(c, cell)))
    }

    /// The shading gradient at a point of tetrahedron `t` with the given vertex weights (zero
    /// without shading; the cell's own for flat normals).
    #[inline]
    fn gradient<const N: usize>(&self, t: usize, verts: [u32; N], l: [f64; N]) -> [f64; 3] {
        match self.shade.as_ref().map(|s| s.gradients) {
            None => [0.0; 3],
            Some(Gradients::Cell(g)) => g[t].map(|c| c as f64),
            Some(Gradients::Point(g)) => {
                std::array::from_fn(|k| (0..N).map(|i| l[i] * g[verts[i] as usize][k] as f64).sum())
            }
        }
    }

    /// Composites the segment of length `len` on which the opacity scalar goes from `s.0` to
    /// `s_out.0`, the colour scalar from `s.1` to `s_out.1` and (shaded) the gradient from `g0`
    /// to `g1`, all linearly: with shading in sub-steps, each lit by the normal at its middle
    /// (its emission times the diffuse factor plus the white specular times its opacity).
    /// Returns the pieces integrated.
    #[allow(clippy::too_many_arguments)]
    fn segment(
        &self,
        s: (f64, f64),
        s_out: (f64, f64),
        (g0, g1): ([f64; 3], [f64; 3]),
        len: f64,
        d: DVec3,
        acc: &mut Accum,
        splits: &mut Vec<f64>,
    ) -> usize {
        let integrate =
            |a: (f64, f64), b: (f64, f64), len: f64, acc: &mut Accum, splits: &mut Vec<f64>| match self.colors {
                None => self.table.segment(a.0, b.0, len, acc),
                Some(_) => self.table.segment2(a.1, b.1, a.0, b.0, len, acc, splits),
            };
        let Some(sh) = &self.shade else {
            return integrate(s, s_out, len, acc, splits);
        };
        let m = substeps(g0, g1);
        let lerp = |a: f64, b: f64, f: f64| a + (b - a) * f;
        let at = |f: f64| (lerp(s.0, s_out.0, f), lerp(s.1, s_out.1, f));
        let mut pieces = 0;
        for j in 0..m {
            let (f0, f1) = (j as f64 / m as f64, (j + 1) as f64 / m as f64);
            let mut sub = Accum::default();
            pieces += integrate(at(f0), at(f1), len / m as f64, &mut sub, splits);
            let fm = 0.5 * (f0 + f1);
            let (diffuse, specular) = sh.factors(std::array::from_fn(|k| lerp(g0[k], g1[k], fm)), d);
            for k in 0..3 {
                acc.color[k] += acc.transmittance * (diffuse * sub.color[k] + specular * (1.0 - sub.transmittance));
            }
            acc.transmittance *= sub.transmittance;
        }
        pieces
    }

    fn trace(&self, o: DVec3, d: DVec3, sc: &mut Scratch, st: &mut RaycastStats) -> Accum {
        let mut acc = Accum::default();
        let (mut steps, mut hit) = (0usize, false);
        sc.entered.clear();
        // Where compositing starts; an orthographic ray cut by the image plane is walked from
        // its line's first entry, however far behind the eye.
        let mut t_done = match self.start {
            Start::Behind => {
                st.rays_from_behind += 1;
                f64::NEG_INFINITY
            }
            _ => 0.0,
        };
        if let Start::Eye(star) = self.start {
            if let Some((c, _)) = star.pick(d) {
                st.rays_from_eye += 1;
                st.rays_hit += 1;
                hit = true;
                let t = c.tet as usize;
                let v = self.mesh.tets.get(t);
                let at = |values: &[f32], cell: bool| -> f64 {
                    if cell {
                        values[t] as f64
                    } else {
                        (0..4).map(|k| c.lambda[k] * values[v[k] as usize] as f64).sum()
                    }
                };
                let s0 = at(self.values, self.cell);
                let s0 = (s0, self.colors.map_or(s0, |(cv, cell)| at(cv, cell)));
                let start = (t, NO_FACE, 0.0, s0, self.gradient(t, v, c.lambda));
                match self.walk(o, d, start, &mut steps, &mut acc, &mut sc.fell, &mut sc.splits, st) {
                    Some(t_exit) => t_done = t_exit,
                    None => {
                        st.steps += steps as u64;
                        return acc;
                    }
                }
            }
        }
        while let Some((t_hit, face, s_hit, g_hit)) = self.next_entry(o, d, t_done, sc) {
            sc.entered.push(face);
            if !hit {
                hit = true;
                st.rays_hit += 1;
            }
            let start = ((face >> 2) as usize, (face & 3) as usize, t_hit, s_hit, g_hit);
            match self.walk(o, d, start, &mut steps, &mut acc, &mut sc.fell, &mut sc.splits, st) {
                Some(t_exit) => t_done = t_exit,
                None => break,
            }
        }
        st.steps += steps as u64;
        acc
    }

    /// The nearest boundary face the ray enters at t ≥ `t_min` (not one it
    /// entered before): (t, face, scalar there). Faces up to [`REENTRY_SLACK`]
    /// (relative) before `t_min` count, their t clamped to `t_min`: a face
    /// coincident with the one just left (a seam with duplicated points) is
    /// entered at the exit t, which rounding may put a few ulps before it.
    #[inline(never)]
    #[allow(clippy::type_complexity)]
    fn next_entry(&self, o: DVec3, d: DVec3, t_min: f64, sc: &mut Scratch) -> Option<(f64, u32, (f64, f64), [f64; 3])> {
        let entered = &sc.entered;
        let t_lo = t_min - REENTRY_SLACK * t_min.abs();
        // Entries behind the origin count only for rays walked from behind the eye.
        let floor = if matches!(self.start, Start::Behind) { f64::NEG_INFINITY } else { 0.0 };
        let (t, item) = self.bvh.first_hit(o.to_array(), d.to_array(), t_lo, &mut sc.stack, |item| {
            let f = self.topo.boundary[item as usize];
            let v = self.mesh.tets.get((f >> 2) as usize);
            let [a, b, c] = FACES[(f & 3) as usize].map(|i| self.rel(v[i], o));
            let (wab, wbc, wca) = (side(d, a, b), side(d, b, c), side(d, c, a));
            // entering: the ray crosses the outward face against its normal
            let s = wab + wbc + wca;
            if wab <= 0.0 && wbc <= 0.0 && wca <= 0.0 && s < 0.0 && !entered.contains(&f) {
                Some((a * (wbc / s) + b * (wca / s) + c * (wab / s)).dot(d)).filter(|&t| t > floor)
            } else {
                None
            }
        })?;
        let f = self.topo.boundary[item as usize];
        let tet = (f >> 2) as usize;
        let v = self.mesh.tets.get(tet);
        let vs = FACES[(f & 3) as usize].map(|i| v[i]);
        let [a, b, c] = vs.map(|i| self.rel(i, o));
        let (wab, wbc, wca) = (side(d, a, b), side(d, b, c), side(d, c, a));
        let s = wab + wbc + wca;
        let l = [wbc / s, wca / s, wab / s];
        Some((t.max(t_min), f, self.scalar(tet, vs, l), self.gradient(tet, vs, l)))
    }

    /// Walks from tetrahedron `tet`, entered through its face `k_in` ([`NO_FACE`]: the walk starts
    /// inside it, at the eye) at distance `t_in` where the scalars are `s_in` (and the shading
    /// gradient `g_in`), to the boundary face
    /// where the ray leaves, compositing the parts beyond t = 0; returns the exit distance, or
    /// `None` when the ray is done (early termination or the step cap).
    ///
    /// Folded meshes (a tetrahedron on the same side of a shared face as its
    /// neighbour: inverted or overlapping cells) break the walk: the ray leaves
    /// the neighbour through the very face it came in by, no other face passes
    /// the exit test, and fallback exits would ping-pong between the cells up to
    /// the step cap. Such a walk stops at the fold (counted in `folds`) and the
    /// ray goes on at the next boundary entry; so does a walk that takes a
    /// fallback exit out of a tetrahedron it already left by one (a cycle).
    #[inline(never)]
    #[allow(clippy::too_many_arguments)]
    fn walk(
        &self,
        o: DVec3,
        d: DVec3,
        (mut tet, mut k_in, mut t_in, mut s_in, mut g_in): (usize, usize, f64, (f64, f64), [f64; 3]),
        steps: &mut usize,
        acc: &mut Accum,
        fell: &mut Vec<u32>,
        splits: &mut Vec<f64>,
        st: &mut RaycastStats,
    ) -> Option<f64> {
        st.entries += (k_in != NO_FACE) as u64;
        fell.clear();
        loop {
            *steps += 1;
            if *steps > self.step_cap {
                st.step_cap_hits += 1;
                return None;
            }
            let v = self.mesh.tets.get(tet);
            let p = v.map(|i| self.rel(i, o));
            let mut e = [[0.0f64; 4]; 4];
            for i in 0..4 {
                for j in i + 1..4 {
                    let x = side(d, p[i], p[j]);
                    e[i][j] = x;
                    e[j][i] = -x;
                }
            }
            let (mut best, mut best_score, mut found) = (usize::MAX, f64::NEG_INFINITY, false);
            for k in 0..4 {
                if k == k_in {
                    continue;
                }
                let [a, b, c] = FACES[k];
                let (x, y, z) = (e[a][b], e[b][c], e[c][a]);
                if x >= 0.0 && y >= 0.0 && z >= 0.0 && x + y + z > 0.0 {
                    best = k;
                    found = true;
                    break;
                }
                let score = x.min(y).min(z);
                if score > best_score {
                    best_score = score;
                    best = k;
                }
            }
            if !found {
                st.fallbacks += 1;
                // The entry face itself is an exit: this tetrahedron lies on the
                // same side of it as the one the ray came from (a fold).
                let folded = k_in != NO_FACE && {
                    let [a, b, c] = FACES[k_in];
                    let (x, y, z) = (e[a][b], e[b][c], e[c][a]);
                    x >= 0.0 && y >= 0.0 && z >= 0.0 && x + y + z > 0.0
                };
                if folded || fell.contains(&(tet as u32)) {
                    st.folds += 1;
                    return Some(t_in);
                }
                fell.push(tet as u32);
            }
            let [a, b, c] = FACES[best];
            let (x, y, z) = (e[b][c].max(0.0), e[c][a].max(0.0), e[a][b].max(0.0));
            let s = x + y + z;
            let l = if s > 0.0 { [x / s, y / s, z / s] } else { [1.0 / 3.0; 3] };
            let t_out = (p[a] * l[0] + p[b] * l[1] + p[c] * l[2]).dot(d).max(t_in);
            let s_out = self.scalar(tet, [v[a], v[b], v[c]], l);
            let g_out = self.gradient(tet, [v[a], v[b], v[c]], l);
            if t_out <= 0.0 {
                st.steps_behind += 1;
            } else if self.transparent.is_empty() || !self.transparent[tet] {
                let mut s0 = if self.cell { s_out.0 } else { s_in.0 };
                let mut c0 = match self.colors {
                    Some((_, true)) => s_out.1,
                    _ => s_in.1,
                };
                let mut g0 = g_in;
                if t_in < 0.0 {
                    // The image plane cuts this segment: composite from t = 0 (the scalars and
                    // the gradient are linear along it).
                    let f = -t_in / (t_out - t_in);
                    s0 += (s_out.0 - s0) * f;
                    c0 += (s_out.1 - c0) * f;
                    g0 = std::array::from_fn(|k| g0[k] + (g_out[k] - g0[k]) * f);
                    t_in = 0.0;
                }
                let len = t_out - t_in;
                st.pieces += self.segment((s0, c0), s_out, (g0, g_out), len, d, acc, splits) as u64;
                if acc.transmittance < EARLY_TERMINATION {
                    st.early_terminated += 1;
                    return None;
                }
            }
            let nb = self.topo.neighbor[tet * 4 + best];
            if nb == BOUNDARY {
                return Some(t_out);
            }
            tet = (nb >> 2) as usize;
            k_in = (nb & 3) as usize;
            t_in = t_out;
            s_in = s_out;
            g_in = g_out;
        }
    }
}

#[cfg(test)]
mod tests;

//! Per-frame preparation (before any particle exists): the subpixel view
//! ([`View`]), the scalar source ([`Scalars`]), and the per-cell plan
//! ([`Plan`]): which cells are sampled, how many candidates each draws in
//! expectation, and the factor its candidates are accepted with. Stochastic
//! rounding of the counts and their prefix sum are per ensemble ([`Plan::offsets`]).
//!
//! Densities (see docs/rendering.md):
//! - paper: p_cell = V_cell / V_grid · p_max (Eq. 1), accept with probability a(s);
//!   cells whose mean opacity over their scalar interval is below `skip_threshold` are skipped;
//! - physical: ρ = τ / A⊥ with A⊥ = s² (orthographic, s = 2·parallel_scale/(H·l)) or
//!   A⊥ = c² z³ / r (perspective, c = 2 tan(view_angle/2)/(H·l)); candidates at the cell's
//!   bound ρ_max, accepted with ρ(x)/ρ_max.

pub mod clip;
pub mod gradient;
pub mod lighting;
pub mod lut;
mod plan;
mod prepared;

use crate::error::{Error, Result};
use crate::mesh::{Field, Location, Mesh};
use crate::scene::camera::{Camera, Projection};
use crate::scene::tf::TransferFunction;
use crate::scene::Mode;
use glam::{DMat4, DVec3, DVec4};
use pbvr_kernels::hash::CELL_STREAM;
use rayon::prelude::*;

pub use clip::Piece;

pub use lut::{Lut, LUT_SIZE};
use plan::next_plan_id;
pub use plan::{Plan, ScreenRect, CHUNK, WHOLE};
pub use prepared::{Control, Prepared, Progress};

pub use crate::limits::MAX_CANDIDATES;

/// Fraction of the far depth below which the near plane is put when the mesh reaches the eye.
pub const NEAR_FRACTION: f64 = 1e-3;

/// Perspective constants in subpixel units.
#[derive(Clone, Copy, Debug)]
pub struct Perspective {
    /// Subpixel x of the view axis (W·l/2).
    pub cx: f64,
    /// Subpixel y of the view axis (H·l/2).
    pub cy: f64,
    /// c = 2 tan(view_angle/2)/(H·l): a subpixel's side at depth 1.
    pub c: f64,
    /// r/z at the image corners: the largest r/z of anything on screen.
    pub g_corner: f64,
}

/// The camera in subpixel units, as the sampler uses it.
#[derive(Clone, Copy, Debug)]
pub struct View {
    /// World → (X·w, Y·w, z, w) with X, Y subpixel coordinates and z the view depth (affine).
    pub m: DMat4,
    /// Subpixel level l.
    pub level: u32,
    /// Subpixels across (W·l).
    pub width: u32,
    /// Subpixels down (H·l).
    pub height: u32,
    /// Particles nearer than this view depth are clipped: max(fitted near, NEAR_FRACTION · far).
    pub z_near: f64,
    /// `Some` for a perspective camera.
    pub perspective: Option<Perspective>,
    /// Orthographic subpixel side s = 2·parallel_scale/(H·l) (unused for perspective).
    pub ortho_side: f64,
}

impl View {
    /// The view of a camera whose clipping range is already fitted to the mesh.
    pub fn new(camera: &Camera, level: u32) -> View {
        let p = camera.pixel_matrix();
        let l = level as f64;
        let f = camera.frame().forward;
        let zrow = DVec4::new(f.x, f.y, f.z, -f.dot(camera.position));
        let m = DMat4::from_cols(p.row(0) * l, p.row(1) * l, zrow, p.row(3)).transpose();
        let (w, h) = (camera.width as f64, camera.height as f64);
        let perspective = camera.tan_half_angle().map(|th| {
            let g_corner = (1.0 + th * th * (1.0 + camera.aspect() * camera.aspect())).sqrt();
            Perspective { cx: 0.5 * w * l, cy: 0.5 * h * l, c: 2.0 * th / (h * l), g_corner }
        });
        let ortho_side = match camera.projection {
            Projection::Orthographic { parallel_scale } => 2.0 * parallel_scale / (h * l),
            Projection::Perspective { .. } => 0.0,
        };
        let far = if camera.far.is_finite() { camera.far } else { 0.0 };
        View {
            m,
            level,
            width: camera.width * level,
            height: camera.height * level,
            z_near: camera.near.max(NEAR_FRACTION * far),
            perspective,
            ortho_side,
        }
    }

    /// (X, Y, z): subpixel coordinates and view depth of a world point (X, Y meaningless for z ≤ 0).
    pub fn project(&self, p: DVec3) -> (f64, f64, f64) {
        let h = self.m * p.extend(1.0);
        (h.x / h.w, h.y / h.w, h.z)
    }
}

/// The scalar the particles carry: point data (interpolated) or cell data (constant per cell).
#[derive(Clone, Copy, Debug)]
pub enum Scalars<'a> {
    /// One value per point.
    Point(&'a [f32]),
    /// One value per tetrahedron.
    Cell(&'a [f32]),
}

impl<'a> Scalars<'a> {
    /// The values' identity for caches keyed by what they were made from: their address,
    /// their count, and whether they are point data.
    pub fn identity(&self) -> (usize, usize, bool) {
        match self {
            Scalars::Point(v) => (v.as_ptr() as usize, v.len(), true),
            Scalars::Cell(v) => (v.as_ptr() as usize, v.len(), false),
        }
    }

    /// Checks that `field` is a scalar and finite (or that non-finite values may be transparent).
    pub fn of(field: &'a Field, nonfinite_transparent: bool) -> Result<Scalars<'a>> {
        if field.components != 1 {
            return Err(Error::Refused(format!(
                "field '{}' has {} components; draw '{}_magnitude' or '{}_0' instead",
                field.name, field.components, field.name, field.name
            )));
        }
        if field.nonfinite > 0 && !nonfinite_transparent {
            return Err(Error::Refused(format!(
                "field '{}' has {} non-finite values (set pbvr.nonfinite_transparent to draw them transparent)",
                field.name, field.nonfinite
            )));
        }
        Ok(match field.location {
            Location::Point => Scalars::Point(&field.values),
            Location::Cell => Scalars::Cell(&field.values),
        })
    }

    /// The scalar at the 4 vertices of tetrahedron `cell` (equal for cell data).
    #[inline]
    pub fn at(&self, mesh: &Mesh, cell: usize) -> [f32; 4] {
        match self {
            Scalars::Point(v) => mesh.tets.get(cell).map(|i| v[i as usize]),
            Scalars::Cell(v) => [v[cell]; 4],
        }
    }
}

/// Counts of cells by what preparation decided.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct PrepareStats {
    /// Tetrahedra in the mesh.
    pub cells_total: u64,
    /// Cells that draw candidates.
    pub cells_sampled: u64,
    /// Cells skipped as transparent (physical: τ_max = 0; paper: mean opacity below the threshold)
    /// or touching a non-finite value.
    pub cells_skipped: u64,
    /// Cells skipped because they lie off-screen or entirely before the near plane.
    pub cells_culled: u64,
    /// Cells crossing the near plane (their part before it is clipped).
    pub cells_near_clipped: u64,
    /// Cells split against the frustum (physical mode, [`clip`]): they straddle it or span a
    /// large ratio of depths and would draw many candidates.
    pub cells_split: u64,
    /// Pieces the split cells are sampled as.
    pub pieces: u64,
    /// Expected candidates per ensemble that the split cells' whole-cell bounds would have
    /// drawn beyond what their pieces draw: the work frustum clipping saves.
    pub candidates_clipped: f64,
    /// Volume of the cells that draw candidates (before splitting).
    pub volume_sampled: f64,
    /// Volume actually sampled: the unsplit cells' and the kept pieces' (pieces that still
    /// straddle the frustum count whole, so this bounds the visible volume from above).
    pub volume_visible: f64,
}

impl PrepareStats {
    /// Adds the counts of `o`.
    fn add(&mut self, o: &PrepareStats) {
        self.cells_sampled += o.cells_sampled;
        self.cells_skipped += o.cells_skipped;
        self.cells_culled += o.cells_culled;
        self.cells_near_clipped += o.cells_near_clipped;
        self.cells_split += o.cells_split;
        self.pieces += o.pieces;
        self.candidates_clipped += o.candidates_clipped;
        self.volume_sampled += o.volume_sampled;
        self.volume_visible += o.volume_visible;
    }
}

/// V_grid for paper mode: the summed volume of the cells whose mean opacity over their scalar
/// interval reaches `skip_threshold` (those empty-space skipping keeps), whatever the view.
/// Refused when it is 0 (nothing to draw).
pub fn visible_volume(mesh: &Mesh, scalars: Scalars, tf: &TransferFunction, skip_threshold: f64) -> Result<f64> {
    checked_volume(visible_volume_sum(mesh, scalars, tf, skip_threshold), skip_threshold)
}

/// Refuses a V_grid that is not positive.
fn checked_volume(v: f64, skip_threshold: f64) -> Result<f64> {
    if !(v > 0.0) {
        return Err(Error::Refused(format!(
            "the transfer function makes every cell transparent (mean opacity below skip_threshold \
             {skip_threshold}): nothing to draw in paper mode"
        )));
    }
    Ok(v)
}

/// [`visible_volume`] without the refusal: 0 when every cell is skipped (one piece of a
/// distributed mesh may be; V_grid is then the sum over the pieces).
pub fn visible_volume_sum(mesh: &Mesh, scalars: Scalars, tf: &TransferFunction, skip_threshold: f64) -> f64 {
    (0..mesh.tets.len())
        .into_par_iter()
        .map(|c| {
            let s = scalars.at(mesh, c);
            if s.iter().any(|v| !v.is_finite()) {
                return 0.0;
            }
            let lo = s.iter().copied().fold(f32::INFINITY, f32::min) as f64;
            let hi = s.iter().copied().fold(f32::NEG_INFINITY, f32::max) as f64;
            if tf.mean_opacity_in(lo, hi) < skip_threshold {
                0.0
            } else {
                mesh.volume(c) as f64
            }
        })
        .sum()
}

/// What identifies the inputs of a [`PlanCache`] (the mesh and scalars by address and length).
#[derive(Clone, Debug, PartialEq)]
struct CacheKey {
    tets: (usize, usize),
    scalars: (usize, usize, bool),
    opacity_points: Vec<(f64, f64)>,
    unit_distance: f64,
    mode: Mode,
    particles: u64,
    skip_threshold: f64,
    /// Bits of a given V_grid (paper mode), if any.
    v_grid: Option<u64>,
}

impl CacheKey {
    fn new(mesh: &Mesh, scalars: Scalars, tf: &TransferFunction, mode: Mode, particles: u64, skip: f64) -> CacheKey {
        let scalars = scalars.identity();
        CacheKey {
            tets: mesh.tets.key(),
            scalars,
            opacity_points: tf.opacity_points.clone(),
            unit_distance: tf.unit_distance,
            mode,
            particles: if mode == Mode::Paper { particles } else { 0 },
            skip_threshold: if mode == Mode::Paper { skip } else { 0.0 },
            v_grid: None,
        }
    }
}

#[derive(Clone, Debug)]
#[allow(clippy::large_enum_variant)] // one per plan cache: boxing would buy nothing
enum Base {
    /// Every kept cell with its Eq. 1 count (no culling): the same for every view.
    Paper(Plan),
    /// The cells with τ_max > 0 and their τ_max (the view only scales them).
    Physical { cells: Vec<u32>, tau: Vec<f64>, skipped: u64 },
}

/// The view-independent part of the per-cell plan, built once per (mesh, scalars, opacity
/// transfer function, mode, p_max, skip_threshold) and reused for every view (`pbvr bench`
/// turns the camera every frame): paper mode's skip decisions and Eq. 1 counts, physical
/// mode's per-cell τ_max over the scalar interval.
///
/// [`PlanCache::plan`] adds the view: culling (and, physical, the view-dependent density) and
/// equals what [`Plan::new`] gives. [`PlanCache::paper_plan`] is paper mode's plan without
/// any per-view work: it also samples off-screen cells (their particles are dropped at the
/// splat, so the picture is the same, bit for bit) and reports `cells_culled` and
/// `cells_near_clipped` as 0.
#[derive(Clone, Debug)]
pub struct PlanCache {
    /// Identity of this cache's inputs, unique in the process (a rescaled p_max is new).
    id: u64,
    key: CacheKey,
    cells_total: u64,
    base: Base,
    /// Paper mode's V_grid (0 in physical mode).
    v_grid: f64,
}

/// The view-independent plan of a [`PlanCache`] ([`PlanCache::view_free`]): what a backend
/// that plans views on its device needs besides the mesh and the view.
#[derive(Clone, Copy, Debug)]
pub enum ViewFree<'a> {
    /// Paper mode: every kept cell (`plan.cells`) with its Eq. 1 count `plan.expected[i]`
    /// = V_cell · `per_volume` (p_max / V_grid), acceptance factor 1, and hash words
    /// (`plan.words`, the global cell ids when the mesh has them).
    Paper {
        /// The plan of every view (no culling).
        plan: &'a Plan,
        /// p_max / V_grid.
        per_volume: f64,
    },
    /// Physical mode: the cells with τ_max > 0 and their τ_max; the view sets each cell's
    /// density bound ([`PlanCache::plan`]'s rule).
    Physical {
        /// Cells that may draw candidates.
        cells: &'a [u32],
        /// τ_max per cell over its scalar interval.
        tau: &'a [f64],
        /// Cells skipped as transparent.
        skipped: u64,
    },
}

/// A cell's 4 world vertices, their homogeneous subpixel coordinates and (X, Y, z), its smallest
/// z, and whether it crosses the near plane.
struct Projected {
    points: [[f64; 3]; 4],
    h: [DVec4; 4],
    proj: [(f64, f64, f64); 4],
    zmin: f64,
    clipped: bool,
}

/// A cell projected once ([`Projected`]); `None` when it lies off-screen or entirely before the
/// near plane.
#[inline]
fn project_cell(mesh: &Mesh, view: &View, c: usize) -> Option<Projected> {
    let points = mesh.tets.get(c).map(|i| mesh.point(i));
    let h = clip::homogeneous(view, &points);
    let proj = h.map(|h| (h.x / h.w, h.y / h.w, h.z));
    let zmin = proj.iter().map(|q| q.2).fold(f64::INFINITY, f64::min);
    let zmax = proj.iter().map(|q| q.2).fold(f64::NEG_INFINITY, f64::max);
    if zmax < view.z_near {
        return None;
    }
    let clipped = zmin < view.z_near;
    if !clipped {
        let (w, h) = (view.width as f64, view.height as f64);
        let off = proj.iter().all(|q| q.0 < 0.0)
            || proj.iter().all(|q| q.0 >= w)
            || proj.iter().all(|q| q.1 < 0.0)
            || proj.iter().all(|q| q.1 >= h);
        if off {
            return None;
        }
    }
    Some(Projected { points, h, proj, zmin, clipped })
}

/// The scalar interval of a cell, `None` if it touches a non-finite value.
#[inline]
fn interval(mesh: &Mesh, scalars: Scalars, c: usize) -> Option<(f64, f64)> {
    let s = scalars.at(mesh, c);
    if s.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let lo = s.iter().copied().fold(f32::INFINITY, f32::min) as f64;
    let hi = s.iter().copied().fold(f32::NEG_INFINITY, f32::max) as f64;
    Some((lo, hi))
}

/// Whether `e` expected candidates fit one cell's counter stream (NaN does not).
#[inline]
fn fits_cell_stream(e: f64) -> bool {
    e < (CELL_STREAM - 1) as f64
}

/// Refuses a paper-mode p_max outside `1..=MAX_CANDIDATES`.
fn check_p_max(particles: u64) -> Result<()> {
    if particles > 0 && (particles as f64) <= MAX_CANDIDATES {
        Ok(())
    } else {
        Err(Error::Refused(format!("particles must be in 1..={MAX_CANDIDATES:e}, got {particles}")))
    }
}

fn too_many(c: u32, e: f64) -> Error {
    Error::Refused(format!(
        "cell {c} would need {e:.3e} candidates (at most {} per cell); \
         the camera is too close or the opacity too high for this subpixel level",
        CELL_STREAM - 1
    ))
}

/// Cells per parallel chunk when building plans (each chunk's output is concatenated in order).
const CELL_CHUNK: usize = 1 << 16;

/// Per chunk of candidate cells: the entries it plans (in cell order), and their nearest depths
/// when the plan is ordered. `piece` and `accept` stay empty while every entry is whole with
/// acceptance 1 ([`Entries::push_whole`]: paper mode's 12 bytes an entry).
#[derive(Default)]
struct Entries {
    cells: Vec<u32>,
    piece: Vec<u32>,
    pieces: Vec<Piece>,
    expected: Vec<f64>,
    accept: Vec<f32>,
    zmin: Vec<f32>,
    rects: Vec<ScreenRect>,
    stats: PrepareStats,
}

impl Entries {
    /// A whole cell with acceptance 1 and no depth.
    fn push_whole(&mut self, cell: u32, e: f64) {
        debug_assert!(self.piece.is_empty() && self.accept.is_empty());
        self.cells.push(cell);
        self.expected.push(e);
    }

    fn push(&mut self, cell: u32, piece: Option<Piece>, e: f64, a: f32, zmin: Option<f64>, rect: Option<ScreenRect>) {
        if let Some(r) = rect {
            self.rects.push(r);
        }
        self.cells.push(cell);
        self.expected.push(e);
        self.accept.push(a);
        match piece {
            Some(p) => {
                self.piece.push(self.pieces.len() as u32);
                self.pieces.push(p);
            }
            None => self.piece.push(WHOLE),
        }
        if let Some(z) = zmin {
            self.zmin.push(z as f32);
        }
    }
}

type Part = Result<Entries>;

/// Depth bins of the front-to-back order (log-spaced between the nearest and farthest entry).
const DEPTH_BINS: usize = 4096;

/// Most depth buckets: a bucket holds at least 1/MAX_BUCKETS of the plan's candidates.
const MAX_BUCKETS: f64 = 1024.0;

/// Sampler chunks per worker a bucket holds at least: the workers meet at the end of every
/// bucket, and a bucket of a chunk or two each leaves one idle (on rfa_inside, 24 buckets of
/// 83 k candidates cost a third of the frame against 2 buckets).
const BUCKET_CHUNKS: usize = 4;

/// Candidates per subpixel a bucket holds at least: refreshing the tiles between buckets reads
/// each uncovered subpixel once, so this bounds that work by the bucket's own, while keeping
/// buckets thin in depth where the medium is dense (an opaque view covers its tiles within a
/// few candidates per subpixel, and culling can only start at a bucket's end).
const BUCKET_PER_SUBPIXEL: f64 = 2.0;

fn concat(parts: Vec<Part>, mode: Mode, subpixels: f64, mut stats: PrepareStats) -> Result<Plan> {
    let mut parts_ok = Vec::with_capacity(parts.len());
    for p in parts {
        parts_ok.push(p?);
    }
    let n: usize = parts_ok.iter().map(|p| p.cells.len()).sum();
    let ordered = parts_ok.iter().all(|p| p.zmin.len() == p.cells.len());
    // Whole cells only, acceptance 1 everywhere (paper mode): those arrays stay empty. (A part's
    // are empty when its entries came from `push_whole`, and then every part's are: one plan
    // builds all its parts one way.)
    let whole = parts_ok.iter().all(|p| p.pieces.is_empty());
    let unit = parts_ok.iter().all(|p| p.accept.iter().all(|&a| a == 1.0));
    debug_assert!(unit || parts_ok.iter().all(|p| p.accept.len() == p.cells.len()));
    let mut all = Entries {
        cells: Vec::with_capacity(n),
        piece: Vec::with_capacity(if whole { 0 } else { n }),
        expected: Vec::with_capacity(n),
        accept: Vec::with_capacity(if unit { 0 } else { n }),
        ..Default::default()
    };
    let mut total = 0.0;
    for p in parts_ok {
        all.cells.extend_from_slice(&p.cells);
        if !unit {
            all.accept.extend_from_slice(&p.accept);
        }
        // Σ expected in cell order, as one sequential sum (the same as before chunking).
        for &x in &p.expected {
            total += x;
        }
        all.expected.extend_from_slice(&p.expected);
        if !whole {
            let base = all.pieces.len() as u32;
            all.piece.extend(p.piece.iter().map(|&k| if k == WHOLE { WHOLE } else { k + base }));
            all.pieces.extend_from_slice(&p.pieces);
        }
        if ordered {
            all.zmin.extend_from_slice(&p.zmin);
            all.rects.extend_from_slice(&p.rects);
        }
        stats.add(&p.stats);
    }
    // Fewer candidates than BUCKET_PER_SUBPIXEL per subpixel cannot cover the view: one bucket,
    // no tile refreshes (the entries are still ordered, with their rectangles).
    let (buckets, bucket_depths) = match (ordered && n > 0).then(|| order_front_to_back(&mut all, total, subpixels)) {
        Some((b, d)) if total >= BUCKET_PER_SUBPIXEL * subpixels => (b, d),
        _ => (vec![0, n], vec![f32::INFINITY]),
    };
    Ok(Plan {
        id: next_plan_id(),
        mode,
        cells: all.cells,
        piece: all.piece,
        pieces: all.pieces,
        buckets,
        bucket_depths,
        rects: if ordered { all.rects } else { Vec::new() },
        expected: all.expected,
        accept: all.accept,
        stats,
        expected_total: total,
        words: None,
    })
}

/// Sorts the entries (stably, a counting sort) into [`DEPTH_BINS`] log-spaced bins of their
/// nearest depth and returns the bucket starts: consecutive bins merged until a bucket holds
/// [`BUCKET_PER_SUBPIXEL`] candidates per subpixel of the view (and at least `total /`
/// [`MAX_BUCKETS`] and [`BUCKET_CHUNKS`] chunks per worker) expected candidates, and the bucket
/// depths ([`Plan::bucket_depths`]).
fn order_front_to_back(all: &mut Entries, total: f64, subpixels: f64) -> (Vec<usize>, Vec<f32>) {
    let n = all.cells.len();
    let lo = all.zmin.iter().copied().fold(f32::INFINITY, f32::min).max(1e-30) as f64;
    let hi = all.zmin.iter().copied().fold(0.0f32, f32::max) as f64;
    let span = (hi / lo).ln();
    let bin = |z: f32| -> usize {
        if !(span > 0.0) {
            return 0;
        }
        let t = ((z as f64).max(lo) / lo).ln() / span;
        ((t * DEPTH_BINS as f64) as usize).min(DEPTH_BINS - 1)
    };
    let bins: Vec<u16> = all.zmin.par_iter().map(|&z| bin(z) as u16).collect();
    let mut count = vec![0usize; DEPTH_BINS + 1];
    let mut weight = vec![0.0f64; DEPTH_BINS];
    for (i, &b) in bins.iter().enumerate() {
        count[b as usize + 1] += 1;
        weight[b as usize] += all.expected[i];
    }
    for b in 0..DEPTH_BINS {
        count[b + 1] += count[b];
    }
    let starts = count.clone();
    let mut at = count;
    let mut order = vec![0usize; n];
    for (i, &b) in bins.iter().enumerate() {
        order[at[b as usize]] = i;
        at[b as usize] += 1;
    }
    /// (An empty array — every piece whole, every acceptance 1 — stays empty.)
    fn permute<T: Copy + Send + Sync>(v: &mut Vec<T>, order: &[usize]) {
        if !v.is_empty() {
            *v = order.par_iter().map(|&i| v[i]).collect();
        }
    }
    permute(&mut all.cells, &order);
    permute(&mut all.piece, &order);
    permute(&mut all.expected, &order);
    permute(&mut all.accept, &order);
    if all.rects.len() == n {
        permute(&mut all.rects, &order);
    }
    all.zmin.clear();
    let mut buckets = vec![0];
    let mut depths = Vec::new();
    let mut acc = 0.0;
    let least = (BUCKET_PER_SUBPIXEL * subpixels)
        .max(total / MAX_BUCKETS)
        .max((BUCKET_CHUNKS * CHUNK as usize * rayon::current_num_threads()) as f64);
    // Bin b holds the depths z with ln(z / lo) / span · DEPTH_BINS < b + 1.
    let bin_end = |b: usize| {
        if span > 0.0 {
            (lo * (span * (b + 1) as f64 / DEPTH_BINS as f64).exp()) as f32
        } else {
            f32::INFINITY
        }
    };
    for b in 0..DEPTH_BINS {
        acc += weight[b];
        if acc >= least && starts[b + 1] > *buckets.last().unwrap_or(&0) && starts[b + 1] < n {
            buckets.push(starts[b + 1]);
            depths.push(bin_end(b));
            acc = 0.0;
        }
    }
    buckets.push(n);
    depths.push(f32::INFINITY);
    (buckets, depths)
}

/// Physical mode's bound of a tetrahedron (a cell or a piece): (expected candidates, acceptance
/// factor) from its extinction bound `tau`, `volume`, vertex projections `proj`, smallest depth
/// `zmin`, and whether it crosses the near plane (`clipped`).
fn physical_bound(
    view: &View,
    tau: f64,
    volume: f64,
    proj: &[(f64, f64, f64); 4],
    zmin: f64,
    clipped: bool,
) -> (f64, f32) {
    match view.perspective {
        None => {
            let s2 = view.ortho_side * view.ortho_side;
            (volume * tau / s2, (1.0 / tau) as f32)
        }
        Some(p) => {
            let z0 = zmin.max(view.z_near);
            let g = if clipped {
                p.g_corner
            } else {
                proj.iter()
                    .map(|q| {
                        let (u, v) = ((q.0 - p.cx) * p.c, (q.1 - p.cy) * p.c);
                        (1.0 + u * u + v * v).sqrt()
                    })
                    .fold(1.0, f64::max)
                    .min(p.g_corner)
            };
            let rho = tau * g / (p.c * p.c * z0 * z0);
            (volume * rho, (z0 * z0 / (tau * g)) as f32)
        }
    }
}

impl PlanCache {
    /// Builds the view-independent part. `particles` is p_max for paper mode (ignored in physical mode).
    pub fn new(
        mesh: &Mesh,
        scalars: Scalars,
        tf: &TransferFunction,
        mode: Mode,
        particles: u64,
        skip_threshold: f64,
    ) -> Result<PlanCache> {
        PlanCache::with_visible_volume(mesh, scalars, tf, mode, particles, skip_threshold, None)
    }

    /// As [`PlanCache::new`], with paper mode's V_grid given (`Some`: the visible volume of the
    /// whole mesh when `mesh` is one piece of it, summed over the pieces) instead of computed
    /// from `mesh`.
    pub fn with_visible_volume(
        mesh: &Mesh,
        scalars: Scalars,
        tf: &TransferFunction,
        mode: Mode,
        particles: u64,
        skip_threshold: f64,
        v_grid: Option<f64>,
    ) -> Result<PlanCache> {
        if mode == Mode::Paper {
            check_p_max(particles)?;
        }
        let mut key = CacheKey::new(mesh, scalars, tf, mode, particles, skip_threshold);
        if mode == Mode::Paper {
            key.v_grid = v_grid.map(f64::to_bits);
        }
        let n = mesh.tets.len();
        let cells_total = n as u64;
        let mut paper_v_grid = 0.0;
        let base = match mode {
            Mode::Paper => {
                // V_grid of Eq. 1 is the volume the transfer function shows: the cells that
                // empty-space skipping keeps (view-independent), so p_max particles are spread over
                // what is drawn and a mostly transparent mesh does not starve the visible part
                // (docs/rendering.md).
                let v = match v_grid {
                    Some(v) => checked_volume(v, skip_threshold)?,
                    None => visible_volume(mesh, scalars, tf, skip_threshold)?,
                };
                paper_v_grid = v;
                let per_volume = particles as f64 / v;
                let parts: Vec<Part> = (0..n.div_ceil(CELL_CHUNK))
                    .into_par_iter()
                    .map(|k| {
                        let mut out = Entries::default();
                        for c in k * CELL_CHUNK..((k + 1) * CELL_CHUNK).min(n) {
                            let e = match interval(mesh, scalars, c) {
                                Some((lo, hi)) if tf.mean_opacity_in(lo, hi) >= skip_threshold => {
                                    mesh.volume(c) as f64 * per_volume
                                }
                                _ => 0.0,
                            };
                            if e > 0.0 {
                                if !fits_cell_stream(e) {
                                    return Err(too_many(c as u32, e));
                                }
                                out.stats.cells_sampled += 1;
                                out.stats.volume_sampled += mesh.volume(c) as f64;
                                out.stats.volume_visible += mesh.volume(c) as f64;
                                out.push_whole(c as u32, e);
                            } else {
                                out.stats.cells_skipped += 1;
                            }
                        }
                        Ok(out)
                    })
                    .collect();
                let stats = PrepareStats { cells_total, ..Default::default() };
                Base::Paper(concat(parts, Mode::Paper, 0.0, stats)?.with_words(mesh))
            }
            Mode::Physical => {
                let parts: Vec<(Vec<u32>, Vec<f64>, u64)> = (0..n.div_ceil(CELL_CHUNK))
                    .into_par_iter()
                    .map(|k| {
                        let (mut cells, mut tau, mut skipped) = (Vec::new(), Vec::new(), 0u64);
                        for c in k * CELL_CHUNK..((k + 1) * CELL_CHUNK).min(n) {
                            let t = match interval(mesh, scalars, c) {
                                Some((lo, hi)) => -(1.0 - tf.max_opacity_in(lo, hi)).ln() / tf.unit_distance,
                                None => 0.0,
                            };
                            if t > 0.0 {
                                cells.push(c as u32);
                                tau.push(t);
                            } else {
                                skipped += 1;
                            }
                        }
                        (cells, tau, skipped)
                    })
                    .collect();
                let m: usize = parts.iter().map(|p| p.0.len()).sum();
                let (mut cells, mut tau, mut skipped) = (Vec::with_capacity(m), Vec::with_capacity(m), 0);
                for (c, t, s) in parts {
                    cells.extend_from_slice(&c);
                    tau.extend_from_slice(&t);
                    skipped += s;
                }
                Base::Physical { cells, tau, skipped }
            }
        };
        Ok(PlanCache { id: next_plan_id(), key, cells_total, base, v_grid: paper_v_grid })
    }

    /// Identity of the cache's inputs, unique in the process: a backend may keep data derived
    /// from them on its device for as long as a frame hands it a cache of the same id.
    pub fn id(&self) -> u64 {
        self.id
    }

    /// Density model.
    pub fn mode(&self) -> Mode {
        self.key.mode
    }

    /// Tetrahedra of the mesh the cache was built for.
    pub fn cells_total(&self) -> u64 {
        self.cells_total
    }

    /// The view-independent plan, for a backend that plans each view itself (on its device).
    pub fn view_free(&self) -> ViewFree<'_> {
        match &self.base {
            Base::Paper(plan) => ViewFree::Paper { plan, per_volume: self.key.particles as f64 / self.v_grid },
            Base::Physical { cells, tau, skipped } => ViewFree::Physical { cells, tau, skipped: *skipped },
        }
    }

    /// p_max this cache was built for (0 in physical mode).
    pub fn particles(&self) -> u64 {
        self.key.particles
    }

    /// Paper mode: turns this cache into the one for p_max = `particles` without rebuilding it.
    /// Eq. 1's count V_cell · p_max / V_grid is the only input p_max touches (the skip
    /// decisions and V_grid do not depend on it), so each kept cell's expected count is
    /// recomputed with the fresh build's own expression and order of summation: the result
    /// equals [`PlanCache::with_visible_volume`] for `particles` bit for bit, at a fraction of
    /// its cost (what the viewer's frame-budget controller needs when it moves p_max every
    /// frame). The plan gets a new id. Returns false (and changes nothing) in physical mode.
    pub fn set_paper_particles(&mut self, mesh: &Mesh, particles: u64) -> Result<bool> {
        let Base::Paper(plan) = &mut self.base else { return Ok(false) };
        check_p_max(particles)?;
        if particles == self.key.particles {
            return Ok(true);
        }
        let per_volume = particles as f64 / self.v_grid;
        let expected: Vec<f64> = plan.cells.par_iter().map(|&c| mesh.volume(c as usize) as f64 * per_volume).collect();
        if let Some(i) = expected.iter().position(|e| !fits_cell_stream(*e)) {
            return Err(too_many(plan.cells[i], expected[i]));
        }
        // Σ expected in cell order, one sequential sum (as `concat` adds them).
        let mut total = 0.0;
        for &x in &expected {
            total += x;
        }
        plan.expected = expected;
        plan.expected_total = total;
        plan.id = next_plan_id();
        self.id = next_plan_id();
        self.key.particles = particles;
        Ok(true)
    }

    /// Whether this cache was built for these inputs (the mesh and scalars compared by address)
    /// and this given V_grid (`None`: computed from the mesh).
    #[allow(clippy::too_many_arguments)]
    pub fn matches_with(
        &self,
        mesh: &Mesh,
        scalars: Scalars,
        tf: &TransferFunction,
        mode: Mode,
        particles: u64,
        skip_threshold: f64,
        v_grid: Option<f64>,
    ) -> bool {
        let mut key = CacheKey::new(mesh, scalars, tf, mode, particles, skip_threshold);
        if mode == Mode::Paper {
            key.v_grid = v_grid.map(f64::to_bits);
        }
        self.key == key
    }

    /// Paper mode: the plan of every view, without culling (`None` in physical mode).
    pub fn paper_plan(&self) -> Option<&Plan> {
        match &self.base {
            Base::Paper(p) => Some(p),
            Base::Physical { .. } => None,
        }
    }

    /// The plan for `view` (culled; physical: the view's densities). Equal to [`Plan::new`] with
    /// the cache's inputs. Cells skipped as transparent count as skipped whether or not they are
    /// also off-screen (they are never projected); `cells_culled` counts the others off-screen.
    pub fn plan(&self, mesh: &Mesh, view: &View) -> Result<Plan> {
        let (mode, cells, skipped) = match &self.base {
            Base::Paper(p) => (Mode::Paper, &p.cells, p.stats.cells_skipped),
            Base::Physical { cells, skipped, .. } => (Mode::Physical, cells, *skipped),
        };
        let parts: Vec<Part> = cells
            .par_chunks(CELL_CHUNK)
            .enumerate()
            .map(|(k, chunk)| {
                let mut out = Entries::default();
                for (j, &c) in chunk.iter().enumerate() {
                    let i = k * CELL_CHUNK + j;
                    let Some(Projected { points, h, proj, zmin, clipped }) = project_cell(mesh, view, c as usize)
                    else {
                        out.stats.cells_culled += 1;
                        continue;
                    };
                    let volume = mesh.volume(c as usize) as f64;
                    let (e, a) = match &self.base {
                        Base::Paper(p) => (p.expected[i], p.accept_of(i)),
                        Base::Physical { tau, .. } => physical_bound(view, tau[i], volume, &proj, zmin, clipped),
                    };
                    if !(e > 0.0) {
                        out.stats.cells_skipped += 1;
                        continue;
                    }
                    let physical = matches!(self.base, Base::Physical { .. });
                    let decision =
                        if physical && e > clip::MIN_SPLIT { clip::decide(view, &h, e) } else { clip::Decision::Whole };
                    if decision == clip::Decision::Drop {
                        out.stats.cells_culled += 1;
                        continue;
                    }
                    out.stats.cells_sampled += 1;
                    out.stats.cells_near_clipped += clipped as u64;
                    out.stats.volume_sampled += volume;
                    if let Base::Physical { tau, .. } = &self.base {
                        if decision == clip::Decision::Split {
                            let tau = tau[i];
                            let bound = |_: &[[f64; 3]; 4], h: &[DVec4; 4], v: f64| {
                                let proj = h.map(|q| (q.x / q.w, q.y / q.w, q.z));
                                let zmin = proj.iter().map(|q| q.2).fold(f64::INFINITY, f64::min);
                                let (e, a) = physical_bound(view, tau, v, &proj, zmin, zmin < view.z_near);
                                (e, a, zmin)
                            };
                            let mut drawn = 0.0;
                            let mut failed = None;
                            let st = clip::split(view, c, points, volume, bound, |p, e, a, z| {
                                if !fits_cell_stream(e) {
                                    failed = Some(e);
                                }
                                drawn += e;
                                out.stats.pieces += 1;
                                out.push(
                                    c,
                                    Some(p),
                                    e,
                                    a,
                                    Some(z.max(view.z_near)),
                                    Some(ScreenRect::of_homogeneous(view, &clip::homogeneous(view, &p.points))),
                                );
                            });
                            if let Some(e) = failed {
                                return Err(too_many(c, e));
                            }
                            out.stats.cells_split += 1;
                            out.stats.candidates_clipped += e - drawn;
                            out.stats.volume_visible += st.kept_volume;
                            continue;
                        }
                    }
                    if !fits_cell_stream(e) {
                        return Err(too_many(c, e));
                    }
                    out.stats.volume_visible += volume;
                    out.push(c, None, e, a, Some(zmin.max(view.z_near)), Some(ScreenRect::of_homogeneous(view, &h)));
                }
                Ok(out)
            })
            .collect();
        let stats = PrepareStats { cells_total: self.cells_total, cells_skipped: skipped, ..Default::default() };
        Ok(concat(parts, mode, view.width as f64 * view.height as f64, stats)?.with_words(mesh))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::Block;

    /// Rescaling a paper cache to another p_max gives the fresh build's plan bit for bit (the
    /// same cells, counts and total), with a new id; physical caches are left alone.
    #[test]
    fn a_rescaled_paper_cache_equals_a_fresh_one() {
        let mesh = Block::with_cells(2000).unwrap().build(&["gaussians"]).unwrap();
        let field = mesh.fields.iter().find(|f| f.name == "gaussians").unwrap();
        let scalars = Scalars::of(field, false).unwrap();
        let tf = TransferFunction::new(
            [field.min, field.max],
            vec![(field.min, [0.0, 0.0, 1.0]), (field.max, [1.0, 0.0, 0.0])],
            vec![(field.min, 0.0), (0.5 * (field.min + field.max), 0.0), (field.max, 0.7)],
            0.1,
        )
        .unwrap();
        let mut cache = PlanCache::new(&mesh, scalars, &tf, Mode::Paper, 100_000, 1e-3).unwrap();
        let id0 = cache.paper_plan().unwrap().id;
        for p in [333_333u64, 7, 100_000] {
            assert!(cache.set_paper_particles(&mesh, p).unwrap());
            let fresh = PlanCache::new(&mesh, scalars, &tf, Mode::Paper, p, 1e-3).unwrap();
            let (a, b) = (cache.paper_plan().unwrap(), fresh.paper_plan().unwrap());
            assert_eq!(a.cells, b.cells, "p_max {p}");
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&a.expected), bits(&b.expected), "p_max {p}");
            assert_eq!(a.expected_total.to_bits(), b.expected_total.to_bits(), "p_max {p}");
            assert!(cache.matches_with(&mesh, scalars, &tf, Mode::Paper, p, 1e-3, None));
            assert!(!cache.matches_with(&mesh, scalars, &tf, Mode::Paper, p + 1, 1e-3, None));
        }
        assert_ne!(cache.paper_plan().unwrap().id, id0, "a rescaled plan is a new plan for the backends");
        assert!(cache.set_paper_particles(&mesh, 0).is_err(), "p_max 0 is refused");
        let mut phys = PlanCache::new(&mesh, scalars, &tf, Mode::Physical, 0, 1e-3).unwrap();
        assert!(!phys.set_paper_particles(&mesh, 5).unwrap());
    }
}

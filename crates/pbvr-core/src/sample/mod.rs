//! Particle generation (paper §3.1) streamed into the splat: for every
//! candidate of every sampled cell, four random words from the counter-based
//! hash give a uniform position by Rocchini's cube folding, the scalar by
//! barycentric interpolation, and the acceptance test (paper: a(s); physical:
//! ρ(x)/ρ_max). Accepted particles are projected by interpolating the cell's
//! four homogeneous subpixel coordinates (exact for perspective) and splatted.
//! Work is split into fixed-size chunks of the candidate prefix sum, so one
//! large cell is shared among threads; nothing is stored per particle, except
//! paper mode's accepted particles where a backend keeps them ([`kept`]).

use crate::mesh::Mesh;
use crate::prepare::gradient::Gradients;
use crate::prepare::{Lut, Plan, Scalars, ScreenRect, View, CHUNK, WHOLE};
use crate::scene::Mode;
use crate::splat::layers::SplatTarget;
use crate::splat::tiles::{Coverage, Tiles};
use crate::splat::{pack, Batch, Splat};
use glam::DVec3;
use pbvr_kernels::accept::Perspective;
use pbvr_kernels::fold::Linear;
use pbvr_kernels::particle::{candidate_unless, candidates_unless, CellConsts, Density, FrameConsts, Outcome, LANES};
use pbvr_kernels::shade::Normals;
use rayon::prelude::*;
use std::sync::atomic::{AtomicUsize, Ordering};

pub mod kept;
mod strata;

/// Where generated particles go: the splat batch, or (benchmarks) a checksum or a recorder.
pub trait Sink {
    /// Takes one accepted on-screen particle.
    fn put(&mut self, s: Splat);

    /// Whether a particle at `depth` on subpixel `index` can no longer enter what the sink
    /// splats into (it already holds nearer ones there): the early depth test of occlusion
    /// culling. `false` where unknown (the default).
    #[inline(always)]
    fn hides(&self, index: u32, depth: f32) -> bool {
        let _ = (index, depth);
        false
    }
}

/// A batch bound to its buffer.
pub struct BatchSink<'b, T: SplatTarget> {
    /// The pending splats.
    pub batch: Batch,
    /// Where they go.
    pub buffer: &'b T,
}

impl<T: SplatTarget> Sink for BatchSink<'_, T> {
    #[inline(always)]
    fn put(&mut self, s: Splat) {
        self.batch.push(s, self.buffer);
    }

    #[inline(always)]
    fn hides(&self, index: u32, depth: f32) -> bool {
        self.buffer.hides(index, depth)
    }
}

/// Particle counts of one pass.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct SampleStats {
    /// Candidates generated.
    pub candidates: u64,
    /// Candidates kept by the rejection test (and not clipped by the near plane).
    pub accepted: u64,
    /// Accepted particles that landed on the screen and were splatted.
    pub drawn: u64,
    /// Candidates not generated because their cell or piece was hidden (occlusion culling).
    pub culled: u64,
    /// Candidates not generated because their part of a deep entry lay off screen.
    pub off_screen: u64,
    /// Kept particles placed instead of generating their candidates (paper mode, [`kept`]): the
    /// other counts are then those the candidates would have given.
    pub kept: u64,
}

impl std::ops::Add for SampleStats {
    type Output = SampleStats;
    fn add(self, o: SampleStats) -> SampleStats {
        SampleStats {
            candidates: self.candidates + o.candidates,
            accepted: self.accepted + o.accepted,
            drawn: self.drawn + o.drawn,
            culled: self.culled + o.culled,
            off_screen: self.off_screen + o.off_screen,
            kept: self.kept + o.kept,
        }
    }
}

/// What the sampler needs besides the plan.
pub struct Sampler<'a> {
    /// The mesh.
    pub mesh: &'a Mesh,
    /// Its scalar (the opacity field).
    pub scalars: Scalars<'a>,
    /// The colour field, when it is not `scalars` (drawn particles carry it).
    pub color_scalars: Option<Scalars<'a>>,
    /// Subpixel view.
    pub view: &'a View,
    /// Paper: opacity a(s); physical: extinction τ(s).
    pub weight: &'a Lut<1>,
    /// Seed of the random streams.
    pub seed: u32,
    /// The frame's hooks: chunks are skipped once it is cancelled, and each chunk's candidates
    /// are reported to its progress.
    pub hooks: Option<&'a crate::prepare::Prepared<'a>>,
    /// Physical mode: draw deep entries as their stratified bisection trees ([`strata`]); off,
    /// every entry is drawn whole, as the GPU backend does.
    pub strata: bool,
    /// The mesh's points in this view ([`project_vertices`]), when the caller made them: whole
    /// cells then read their vertices' coordinates instead of projecting them.
    pub vertices: Option<&'a [[f32; 4]]>,
    /// Shading: the opacity field's gradients and the frame's normal rule; drawn particles then
    /// carry their colour index and normal code (`pbvr_kernels::shade`).
    pub normals: Option<(&'a Gradients, Normals)>,
}

/// Three-component vertex values (gradients) through a map of four-vertex scalars (a piece's
/// or a node's weights), component by component.
#[inline]
pub(crate) fn map3(g: [[f32; 3]; 4], f: impl Fn([f32; 4]) -> [f32; 4]) -> [[f32; 3]; 4] {
    let c = [0, 1, 2].map(|k| f(g.map(|v| v[k])));
    std::array::from_fn(|v| [c[0][v], c[1][v], c[2][v]])
}

/// The mesh's points projected to homogeneous subpixel coordinates (X·w, Y·w, z, w) of `view`
/// in f64 and rounded to f32: what the sampler computes for each vertex of a cell, once per
/// point of the view instead of once per cell and ensemble (the same bits).
pub fn project_vertices(mesh: &Mesh, view: &View, out: &mut Vec<[f32; 4]>) {
    out.clear();
    out.par_extend(mesh.points.par_iter().map(|&p| project_point(view, p)));
}

/// One point projected as [`project_vertices`] projects each.
#[inline]
pub fn project_point(view: &View, p: [f32; 3]) -> [f32; 4] {
    (view.m * DVec3::from(p.map(|c| c as f64)).extend(1.0)).to_array().map(|c| c as f32)
}

/// Whether a backend keeps the mesh's points projected per view ([`project_vertices`], 16 bytes
/// a point): a list's points are a sixth of its tetrahedra, so the array saves a cell's four
/// projections for 2.7 bytes a tetrahedron; a grid's tetrahedra take no memory, and the array
/// would double its size.
pub fn keeps_projected_vertices(mesh: &Mesh) -> bool {
    mesh.tets.is_listed()
}

const PAPER: u8 = 0;
const ORTHO: u8 = 1;
const PERSP: u8 = 2;

impl Sampler<'_> {
    /// Point `v` in the view's homogeneous subpixel coordinates: read from
    /// [`Sampler::vertices`], or projected now (the same bits).
    #[inline]
    pub(crate) fn vertex(&self, v: u32) -> [f32; 4] {
        match self.vertices {
            Some(vs) => vs[v as usize],
            None => project_point(self.view, self.mesh.points[v as usize]),
        }
    }

    /// The per-candidate constants of plan entry `i` (a cell or a piece of one; acceptance factor
    /// `k`): its scalar and its homogeneous subpixel coordinates, projected in f64 and rounded to
    /// f32, which are also returned per vertex.
    fn geom(&self, plan: &Plan, i: usize, k: f32) -> (CellConsts, [[f32; 4]; 4]) {
        let cell = plan.cells[i];
        let piece = plan.piece_of(i);
        if piece == WHOLE {
            let h = self.mesh.tets.get(cell as usize).map(|v| self.vertex(v));
            let scalar = self.scalars.at(self.mesh, cell as usize);
            let g = CellConsts {
                cell: plan.word(i),
                scalar: Linear::<f32>::new(scalar),
                position: Linear::<[f32; 4]>::new(h),
                k,
                color: self.color_of(cell).map(Linear::<f32>::new),
                normal: self.normal_of(cell, |g| g),
            };
            return (g, h);
        }
        let p = &plan.pieces[piece as usize];
        let normal = self.normal_of(cell, |g| map3(g, |v| p.scalars(v)));
        let (points, scalar, color) =
            (p.points, p.scalars(self.scalars.at(self.mesh, cell as usize)), self.color_of(cell).map(|c| p.scalars(c)));
        // The hash's cell word: the global cell id when the mesh carries one (MPI pieces).
        self.consts(plan.word(i), &points, scalar, color, normal, k)
    }

    /// Shading's gradient over cell `cell` (its vertex gradients through `map`: a piece's or a
    /// node's weights) with the frame's normal rule, when the frame is shaded.
    #[inline(always)]
    pub(crate) fn normal_of(
        &self,
        cell: u32,
        map: impl Fn([[f32; 3]; 4]) -> [[f32; 3]; 4],
    ) -> Option<(Linear<[f32; 3]>, Normals)> {
        self.normals.map(|(g, n)| (Linear::<[f32; 3]>::new(map(g.at(self.mesh, cell as usize))), n))
    }

    /// The colour field at cell `cell`'s vertices, when it is not the scalar.
    #[inline(always)]
    pub(crate) fn color_of(&self, cell: u32) -> Option<[f32; 4]> {
        self.color_scalars.map(|c| c.at(self.mesh, cell as usize))
    }

    /// The per-candidate constants of a tetrahedron (world vertices `points`, vertex scalars
    /// `scalar`) whose candidates are keyed by cell word `word` and accepted with factor `k`,
    /// and its homogeneous subpixel vertices (projected in f64, rounded to f32).
    fn consts(
        &self,
        word: u32,
        points: &[[f64; 3]; 4],
        scalar: [f32; 4],
        color: Option<[f32; 4]>,
        normal: Option<(Linear<[f32; 3]>, Normals)>,
        k: f32,
    ) -> (CellConsts, [[f32; 4]; 4]) {
        let h = points.map(|p| (self.view.m * DVec3::from(p).extend(1.0)).to_array());
        self.consts_of(word, &h, scalar, color, normal, k)
    }

    /// [`Sampler::consts`] from the f64 homogeneous subpixel vertices `h`.
    #[inline]
    fn consts_of(
        &self,
        word: u32,
        h: &[[f64; 4]; 4],
        scalar: [f32; 4],
        color: Option<[f32; 4]>,
        normal: Option<(Linear<[f32; 3]>, Normals)>,
        k: f32,
    ) -> (CellConsts, [[f32; 4]; 4]) {
        let h = h.map(|v| v.map(|c| c as f32));
        let g = CellConsts {
            cell: word,
            scalar: Linear::<f32>::new(scalar),
            position: Linear::<[f32; 4]>::new(h),
            k,
            color: color.map(Linear::<f32>::new),
            normal,
        };
        (g, h)
    }

    /// The frame's constants for acceptance rule `KIND`.
    #[inline(always)]
    fn frame<const KIND: u8>(&self, ensemble: u32) -> FrameConsts {
        let density = match (KIND, self.view.perspective) {
            (PAPER, _) => Density::Paper,
            (PERSP, Some(p)) => Density::Perspective(Perspective { cx: p.cx as f32, cy: p.cy as f32, c: p.c as f32 }),
            _ => Density::Orthographic,
        };
        FrameConsts {
            seed: self.seed,
            ensemble,
            width: self.view.width,
            height: self.view.height,
            z_near: self.view.z_near as f32,
            density,
        }
    }

    /// Candidates `range` of the entry with constants `g` into `sink`; with `early`, each is
    /// first tested against what the sink already holds ([`candidate_unless`]): a hidden one is
    /// counted culled, not generated (exact: it would have lost its depth test).
    /// On x86-64 CPUs with AVX2 the loop is compiled for it too (8 lanes a vector instead of
    /// 4): the same operations, so the same bits (no fused multiply-add is enabled).
    #[inline(always)]
    fn run_cell<const KIND: u8, S: Sink>(
        &self,
        ensemble: u32,
        g: &CellConsts,
        range: std::ops::Range<u32>,
        early: bool,
        sink: &mut S,
        st: &mut SampleStats,
    ) {
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU has AVX2, the only feature `run_cell_avx2` is compiled for.
            return unsafe { self.run_cell_avx2::<KIND, S>(ensemble, g, range, early, sink, st) };
        }
        self.run_cell_in::<KIND, S>(ensemble, g, range, early, sink, st)
    }

    /// [`Sampler::run_cell`] compiled with AVX2.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    fn run_cell_avx2<const KIND: u8, S: Sink>(
        &self,
        ensemble: u32,
        g: &CellConsts,
        range: std::ops::Range<u32>,
        early: bool,
        sink: &mut S,
        st: &mut SampleStats,
    ) {
        self.run_cell_in::<KIND, S>(ensemble, g, range, early, sink, st)
    }

    #[inline(always)]
    fn run_cell_in<const KIND: u8, S: Sink>(
        &self,
        ensemble: u32,
        g: &CellConsts,
        range: std::ops::Range<u32>,
        early: bool,
        sink: &mut S,
        st: &mut SampleStats,
    ) {
        if early {
            return self.run_cell_as::<KIND, true, S>(ensemble, g, range, sink, st);
        }
        self.run_cell_as::<KIND, false, S>(ensemble, g, range, sink, st)
    }

    #[inline(always)]
    fn run_cell_as<const KIND: u8, const EARLY: bool, S: Sink>(
        &self,
        ensemble: u32,
        g: &CellConsts,
        range: std::ops::Range<u32>,
        sink: &mut S,
        st: &mut SampleStats,
    ) {
        let f = self.frame::<KIND>(ensemble);
        let weight = |s: f32| self.weight.eval(s)[0];
        st.candidates += (range.end - range.start) as u64;
        // Whole blocks of LANES side by side, the rest one by one: the same outcomes.
        let blocks = (range.end - range.start) / LANES as u32;
        let tail = range.start + blocks * LANES as u32;
        for j0 in (range.start..tail).step_by(LANES) {
            let o = candidates_unless::<EARLY>(&f, g, j0, weight, |i, z| sink.hides(i, z));
            let hidden = o.hidden.count_ones() as u64;
            st.candidates -= hidden;
            st.culled += hidden;
            st.accepted += o.accepted.count_ones() as u64;
            st.drawn += o.drawn.count_ones() as u64;
            let mut drawn = o.drawn;
            while drawn != 0 {
                let l = drawn.trailing_zeros() as usize;
                drawn &= drawn - 1;
                sink.put(Splat { index: o.index[l], key: pack(o.depth[l], o.scalar[l]) });
            }
        }
        for j in tail..range.end {
            match candidate_unless::<EARLY>(&f, g, j, weight, |i, z| sink.hides(i, z)) {
                Outcome::Hidden => {
                    st.candidates -= 1;
                    st.culled += 1;
                }
                Outcome::Rejected => {}
                Outcome::OffScreen => st.accepted += 1,
                Outcome::Drawn { index, depth, scalar } => {
                    st.accepted += 1;
                    st.drawn += 1;
                    sink.put(Splat { index, key: pack(depth, scalar) });
                }
            }
        }
    }

    /// Generates every candidate of `plan` for `ensemble` (prefix sum `offsets`), in parallel over
    /// chunks of [`CHUNK`] candidates, the accepted on-screen particles of each chunk going to a
    /// fresh sink from `make`, handed to `done` at the end of the chunk.
    pub fn sample_into<S: Sink>(
        &self,
        plan: &Plan,
        offsets: &[u64],
        ensemble: u32,
        make: &(impl Fn() -> S + Sync),
        done: &(impl Fn(S) + Sync),
    ) -> SampleStats {
        self.sample_culled(plan, offsets, ensemble, make, done, None)
    }

    /// As [`Sampler::sample_into`], drawing the plan's depth buckets front to back; with
    /// `occlusion` (the tiles, reset by the caller, and the buffer the sinks splat into), the
    /// tiles are refreshed from the buffer after each bucket and the cells and pieces they hide
    /// are skipped (see [`crate::splat::tiles`]: the buffer ends the same bit for bit).
    pub fn sample_culled<S: Sink>(
        &self,
        plan: &Plan,
        offsets: &[u64],
        ensemble: u32,
        make: &(impl Fn() -> S + Sync),
        done: &(impl Fn(S) + Sync),
        mut occlusion: Option<(&mut Tiles, &dyn Coverage)>,
    ) -> SampleStats {
        let kind = match (plan.mode, self.view.perspective) {
            (Mode::Paper, _) => PAPER,
            (Mode::Physical, None) => ORTHO,
            (Mode::Physical, Some(_)) => PERSP,
        };
        let n = plan.cells.len();
        let single = [0, n];
        let buckets: &[usize] = if plan.buckets.len() >= 2 { &plan.buckets } else { &single };
        let mut st = SampleStats::default();
        let dense = strata::dense(plan, self.view.width as f64 * self.view.height as f64);
        // Parts of deep entries beyond their bucket wait for theirs (only worth it when culling).
        let later = (occlusion.is_some() && self.strata && buckets.len() > 2 && kind != PAPER).then(|| strata::Later {
            lists: (0..buckets.len() - 1).map(|_| std::sync::Mutex::new(Vec::new())).collect(),
        });
        // Once every tile is covered: the farthest depth they are covered at (fixed from then on).
        let mut covered: Option<f32> = None;
        for b in 0..buckets.len() - 1 {
            let range = offsets[buckets[b]]..offsets[buckets[b + 1]];
            let cull = occlusion.as_ref().map(|(t, buffer)| Cull { tiles: (b > 0).then_some(&**t), buffer: *buffer });
            let bucket = Bucket { index: b, later: later.as_ref() };
            let pass = Pass { plan, offsets, ensemble, kind, cull, bucket, dense };
            if let Some(l) = &later {
                let waiting = std::mem::take(&mut *l.lists[b].lock().unwrap_or_else(|e| e.into_inner()));
                st = st + self.sample_deferred(pass, &waiting, make, done);
            }
            if covered.is_some_and(|far| plan.rects.len() == n && behind(&plan.rects[buckets[b]..buckets[b + 1]], far))
            {
                // Every entry would be culled one by one: skip them together.
                st.culled += range.end - range.start;
                if let Some(h) = self.hooks {
                    h.advance(range.end - range.start);
                }
            } else {
                st = st + self.sample_range(pass, range, make, done);
            }
            if b + 2 < buckets.len() && covered.is_none() {
                if let Some((t, buffer)) = occlusion.as_mut() {
                    t.update(*buffer);
                    covered = t.farthest();
                }
            }
        }
        st
    }

    /// Candidates `range` of the prefix sum, in parallel chunks of [`CHUNK`]; in a dense plan taken
    /// in order (front to back: every worker claims the next chunk, so culling sees the nearer
    /// ones).
    fn sample_range<S: Sink>(
        &self,
        pass: Pass<'_>,
        range: std::ops::Range<u64>,
        make: &(impl Fn() -> S + Sync),
        done: &(impl Fn(S) + Sync),
    ) -> SampleStats {
        let chunks = (range.end - range.start).div_ceil(CHUNK) as usize;
        let chunk = |k: usize| {
            let start = range.start + k as u64 * CHUNK;
            start..(start + CHUNK).min(range.end)
        };
        if !pass.dense {
            // Nothing much to cull: rayon's halving keeps each worker on its own stretch of the
            // plan (and of the buffer), which splats faster than interleaved chunks.
            return (0..chunks)
                .into_par_iter()
                .map(|k| self.sample_chunk(pass, chunk(k), make, done))
                .reduce(SampleStats::default, |a, b| a + b);
        }
        let next = AtomicUsize::new(0);
        let workers = rayon::current_num_threads().clamp(1, chunks.max(1));
        (0..workers)
            .into_par_iter()
            .map(|_| {
                let mut st = SampleStats::default();
                loop {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    if k >= chunks {
                        break st;
                    }
                    st = st + self.sample_chunk(pass, chunk(k), make, done);
                }
            })
            .reduce(SampleStats::default, |a, b| a + b)
    }

    /// The parts of deep entries deferred to this bucket, in parallel groups, each into a sink.
    fn sample_deferred<S: Sink>(
        &self,
        pass: Pass<'_>,
        waiting: &[strata::Deferred],
        make: &(impl Fn() -> S + Sync),
        done: &(impl Fn(S) + Sync),
    ) -> SampleStats {
        const GROUP: usize = 16;
        waiting
            .par_chunks(GROUP)
            .map(|group| {
                let mut st = SampleStats::default();
                if self.hooks.is_some_and(|h| h.control.cancelled()) {
                    return st;
                }
                let mut sink = make();
                for d in group {
                    let i = d.entry as usize;
                    match pass.kind {
                        ORTHO => self.run_deep::<ORTHO, S>(pass, i, d.node, d.n, &mut sink, &mut st),
                        _ => self.run_deep::<PERSP, S>(pass, i, d.node, d.n, &mut sink, &mut st),
                    }
                }
                done(sink);
                st
            })
            .reduce(SampleStats::default, |a, b| a + b)
    }

    /// Candidates `chunk` of the prefix sum into one sink.
    fn sample_chunk<S: Sink>(
        &self,
        pass: Pass<'_>,
        chunk: std::ops::Range<u64>,
        make: &(impl Fn() -> S + Sync),
        done: &(impl Fn(S) + Sync),
    ) -> SampleStats {
        let Pass { plan, offsets, ensemble, kind, cull, .. } = pass;
        let (start, end) = (chunk.start, chunk.end);
        if self.hooks.is_some_and(|h| h.control.cancelled()) {
            return SampleStats::default();
        }
        let z_near = self.view.z_near as f32;
        let early = pass.early();
        let mut i = offsets.partition_point(|&o| o <= start) - 1;
        let mut sink = make();
        let mut st = SampleStats::default();
        let mut at = start;
        while at < end {
            let cell_end = offsets[i + 1].min(end);
            if cell_end > at {
                let range = (at - offsets[i]) as u32..(cell_end - offsets[i]) as u32;
                let tiles = cull.and_then(|c| c.tiles);
                if let (Some(t), Some(r)) = (tiles, plan.rects.get(i)) {
                    if hidden(t, r) {
                        st.culled += (range.end - range.start) as u64;
                        at = cell_end;
                        i += 1;
                        continue;
                    }
                }
                let (g, h) = self.geom(plan, i, plan.accept_of(i));
                let n = (offsets[i + 1] - offsets[i]) as u32;
                let piece = plan.piece_of(i);
                let e = plan.stream(piece, ensemble);
                if kind != PAPER
                    && self.strata
                    && strata::deep(n, &h, z_near, self.view.width, self.view.height, pass.dense)
                {
                    // A deep entry is drawn whole by the chunk holding its first candidate.
                    if at == offsets[i] {
                        let root = self.root(plan, i, e);
                        match kind {
                            ORTHO => self.run_deep::<ORTHO, S>(pass, i, root, n, &mut sink, &mut st),
                            _ => self.run_deep::<PERSP, S>(pass, i, root, n, &mut sink, &mut st),
                        }
                    }
                } else {
                    match kind {
                        PAPER => self.run_cell::<PAPER, S>(e, &g, range, early, &mut sink, &mut st),
                        ORTHO => self.run_cell::<ORTHO, S>(e, &g, range, early, &mut sink, &mut st),
                        _ => self.run_cell::<PERSP, S>(e, &g, range, early, &mut sink, &mut st),
                    }
                }
                at = cell_end;
            }
            i += 1;
        }
        done(sink);
        if let Some(h) = self.hooks {
            h.advance(end - start);
        }
        st
    }
}

/// One bucket's draw: the plan, its prefix sum, the ensemble, the acceptance rule, what
/// culling reads, and the bucket.
#[derive(Clone, Copy)]
struct Pass<'p> {
    plan: &'p Plan,
    offsets: &'p [u64],
    ensemble: u32,
    kind: u8,
    cull: Option<Cull<'p>>,
    bucket: Bucket<'p>,
    /// Whether the plan is dense (`strata::dense`): deep and wide entries are drawn as trees.
    dense: bool,
}

impl Pass<'_> {
    /// Whether candidates take the early depth test: it pays where much is hidden, with culling
    /// in dense plans.
    fn early(&self) -> bool {
        self.cull.is_some() && self.dense
    }
}

/// The bucket being drawn and where deferred parts of deep entries go.
#[derive(Clone, Copy)]
struct Bucket<'a> {
    index: usize,
    later: Option<&'a strata::Later>,
}

/// What occlusion culling reads during a bucket: the tiles as refreshed before it (none in the
/// first bucket) and the live buffer the sinks splat into.
#[derive(Clone, Copy)]
struct Cull<'a> {
    tiles: Option<&'a Tiles>,
    buffer: &'a dyn Coverage,
}

/// The depth every particle of a tetrahedron with rectangle `r` is at least: particle depths are
/// f32 interpolations of the vertex depths, so less a margin for their rounding.
#[inline]
fn near_limit(r: &ScreenRect) -> f32 {
    r.zmin - 1e-5 * r.zmax
}

/// Whether every tetrahedron of screen rectangles `rects` is hidden by tiles all covered at
/// most `far` deep (as [`hidden`] finds each: a bounded rectangle, its particles all beyond).
fn behind(rects: &[ScreenRect], far: f32) -> bool {
    rects.iter().all(|r| far < near_limit(r) && [r.x0, r.y0, r.x1, r.y1].iter().all(|v| v.is_finite()))
}

/// Whether a tetrahedron with screen rectangle `r` is hidden by covered `tiles`.
#[inline]
fn hidden(tiles: &Tiles, r: &ScreenRect) -> bool {
    // NaN (unbounded) rectangles are never occluded.
    tiles.occludes(r.x0, r.y0, r.x1, r.y1, near_limit(r))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::{analytic, Block};
    use crate::scene::camera::{Camera, Projection};
    use glam::{Mat4, Vec3};
    use pbvr_kernels::fold::fold;
    use pbvr_kernels::hash::unit;

    /// χ² of `n` folded points over the subdivision of the tetrahedron into the pieces
    /// {0 ≤ x1 ≤ x2 ≤ x3 ≤ 1} ∩ (cubes of side 1/4), with x1 = b3, x2 = b3 + b2, x3 = b3 + b2 + b1
    /// (a volume-preserving linear map of the barycentric simplex onto that simplex).
    fn chi2(points: impl Iterator<Item = [f32; 3]>, n: usize) -> (f64, usize) {
        const K: usize = 4;
        let mut hist = vec![0u64; K * K * K];
        for b in points.take(n) {
            let x = [b[2], b[2] + b[1], b[2] + b[1] + b[0]];
            let i = x.map(|v| ((v * K as f32) as usize).min(K - 1));
            hist[i[0] + K * (i[1] + K * i[2])] += 1;
        }
        let (mut chi2, mut bins) = (0.0, 0);
        for i in 0..K {
            for j in i..K {
                for k in j..K {
                    // Volume of the piece relative to the simplex (1/6): full cube 6/K³, halves, sixths.
                    let frac = match (i == j, j == k) {
                        (false, false) => 6.0,
                        (true, true) => 1.0,
                        _ => 3.0,
                    } / (K * K * K) as f64;
                    let e = frac * n as f64;
                    let o = hist[i + K * (j + K * k)] as f64;
                    chi2 += (o - e) * (o - e) / e;
                    bins += 1;
                }
            }
        }
        assert_eq!(hist.iter().sum::<u64>(), n as u64, "every point inside");
        (chi2, bins)
    }

    #[test]
    fn fold_is_uniform_and_a_wrong_fold_is_rejected() {
        let n = 200_000;
        let words = (0..n as u32).map(|j| pbvr_kernels::hash::particle_words(9, 4, 0, j));
        let (c, bins) = chi2(words.clone().map(|r| fold(unit(r[0]), unit(r[1]), unit(r[2]))), n);
        assert_eq!(bins, 20);
        // 19 degrees of freedom: P(χ² > 45) ≈ 7e-4.
        assert!(c < 45.0, "Rocchini fold: chi2 {c}");
        // Wrong: four uniforms normalised to sum 1 (clusters towards the centre).
        let wrong = words.map(|r| {
            let u = r.map(pbvr_kernels::hash::unit);
            let s = u[0] + u[1] + u[2] + u[3];
            [u[1] / s, u[2] / s, u[3] / s]
        });
        let (c, _) = chi2(wrong, n);
        assert!(c > 200.0, "normalised barycentrics must fail: chi2 {c}");
    }

    fn camera(level: u32) -> (Camera, View) {
        let mut cam = Camera::new(
            DVec3::new(2.5, -3.0, 1.7),
            DVec3::new(0.1, 0.0, -0.2),
            DVec3::Z,
            Projection::Perspective { view_angle: 50.0 },
            120,
            80,
        )
        .unwrap();
        cam.fit_clipping(&crate::mesh::Aabb { min: [-1.0; 3], max: [1.0; 3] });
        let v = View::new(&cam, level);
        (cam, v)
    }

    #[test]
    fn interpolation_exact_for_linear_fields_and_projection_matches_glam() {
        let mesh = Block { dims: [3, 2, 2], lo: [-1.0; 3], hi: [1.0; 3] }.build(&["linear"]).unwrap();
        let field = mesh.field("linear").unwrap();
        let (cam, view) = camera(3);
        let lut = Lut::new(0.0, 1.0, |_| [1.0]);
        let sampler = Sampler {
            mesh: &mesh,
            scalars: Scalars::of(&field, false).unwrap(),
            color_scalars: None,
            view: &view,
            weight: &lut,
            seed: 3,
            hooks: None,
            strata: true,
            vertices: None,
            normals: None,
        };
        // Independent projection: glam's right-handed look-at and OpenGL perspective, NDC to subpixels.
        let (w, h, l) = (cam.width as f32, cam.height as f32, 3.0f32);
        let viewm = Mat4::look_at_rh(cam.position.as_vec3(), cam.focal_point.as_vec3(), Vec3::Z);
        let proj = Mat4::perspective_rh_gl(50f32.to_radians(), w / h, cam.near as f32, cam.far as f32);
        let mut worst = (0.0f64, 0.0f32);
        for cell in 0..mesh.tets.len() as u32 {
            let plan = Plan {
                id: 0,
                mode: Mode::Physical,
                cells: vec![cell],
                piece: vec![WHOLE],
                pieces: Vec::new(),
                buckets: vec![0, 1],
                bucket_depths: vec![f32::INFINITY],
                rects: Vec::new(),
                expected: vec![1.0],
                accept: vec![1.0],
                stats: Default::default(),
                expected_total: 1.0,
                words: None,
            };
            let (g, _) = sampler.geom(&plan, 0, 1.0);
            let (gs, gh) = (g.scalar, g.position);
            let v = mesh.tets.get(cell as usize).map(|i| mesh.point(i));
            for j in 0..50 {
                let r = pbvr_kernels::hash::particle_words(1, cell, 0, j);
                let b = fold(unit(r[0]), unit(r[1]), unit(r[2]));
                let b0 = 1.0 - (b[0] + b[1] + b[2]) as f64;
                let p: [f64; 3] = std::array::from_fn(|k| {
                    b0 * v[0][k] + b[0] as f64 * v[1][k] + b[1] as f64 * v[2][k] + b[2] as f64 * v[3][k]
                });
                let ds = (gs.at(b) as f64 - analytic("linear", p)).abs();
                worst.0 = worst.0.max(ds);
                let hh = gh.at(b);
                let (x, y, z) = (hh[0] / hh[3], hh[1] / hh[3], hh[2]);
                let pv = Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32);
                let clip = proj * viewm * pv.extend(1.0);
                let ndc = clip / clip.w;
                let gx = (ndc.x + 1.0) * 0.5 * w * l;
                let gy = (1.0 - ndc.y) * 0.5 * h * l;
                let gz = -(viewm * pv.extend(1.0)).z;
                let e = (x - gx).abs().max((y - gy).abs()).max((z - gz).abs() * 100.0);
                worst.1 = worst.1.max(e);
            }
        }
        // |linear| ≤ 6 on the block: f32 rounding only.
        assert!(worst.0 < 1e-5 * 6.0, "interpolation error {}", worst.0);
        assert!(worst.1 < 2e-3, "projection differs from glam by {} subpixels", worst.1);
    }

    /// Skipping a bucket once every tile is covered is the per-entry tile test taken together:
    /// over random rectangles and depths, `behind` holds only where `hidden` holds for each, and
    /// it does hold for rectangles wholly behind the farthest tile.
    #[test]
    fn a_bucket_behind_covered_tiles_is_hidden_entry_by_entry() {
        let (w, h) = (100u32, 70u32);
        let buf = crate::splat::SplatBuffer::new(w, h).unwrap();
        let depth = |i: u32| 1.0 + ((i * 7919) % 1000) as f32 / 1000.0;
        let all: Vec<Splat> = (0..w * h).map(|i| Splat { index: i, key: pack(depth(i), 0.0) }).collect();
        buf.splat(&all);
        let mut tiles = Tiles::new(w, h);
        tiles.update(&buf);
        let far = tiles.farthest().expect("every tile covered");
        let (mut both, mut neither) = (0, 0);
        for k in 0..4000u32 {
            let u = |m: u32| pbvr_kernels::hash::unit(pbvr_kernels::hash::particle_words(3, k, m, 0)[0]);
            let (x0, y0) = (u(0) * 120.0 - 10.0, u(1) * 90.0 - 10.0);
            let zmin = 1.9 + u(2) * 0.2;
            let mut r = ScreenRect { x0, y0, x1: x0 + u(3) * 30.0, y1: y0 + u(4) * 30.0, zmin, zmax: zmin + u(5) };
            if k % 10 == 0 {
                r.x1 = f32::NAN; // unbounded: never hidden
            }
            let one = behind(&[r], far);
            assert!(!one || hidden(&tiles, &r), "{r:?} behind {far} but not hidden");
            if one {
                both += 1;
            } else {
                neither += 1;
            }
            // A set is behind exactly when each member is.
            let pair = [r, ScreenRect { zmin: 5.0, zmax: 6.0, ..r }];
            assert_eq!(behind(&pair, far), one && behind(&pair[1..], far));
        }
        assert!(both > 500 && neither > 500, "both cases occur: {both} {neither}");
    }
}

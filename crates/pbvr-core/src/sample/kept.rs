//! Paper mode's kept particles: the paper generates particles once per transfer function and
//! re-projects them per frame (§3.2). In paper mode a candidate's acceptance — hash, fold,
//! scalar, a(s) — depends on no view (`pbvr_kernels::particle::paper_accepted`), so the accepted
//! particles of one (plan, seed, ensemble) are recorded once ([`Kept::record`]: barycentric
//! weights and scalar, 16 bytes each, in runs per cell) and every later frame only places them
//! in its view ([`Kept::draw`]: `pbvr_kernels::particle::place` from the cell's homogeneous
//! vertices, read from the view's projected vertices): the same splats as generating the
//! candidates, bit for bit, at the cost of the drawn particles instead of the candidates, with
//! no per-cell work for cells that accepted nothing.
//!
//! Memory: the record grows with the accepted particles, so the backend keeps records only
//! within a budget that grows with the mesh ([`budget`]); a record that would not fit is not
//! made and that (plan, seed, ensemble) is generated every frame as before.

use super::{SampleStats, Sampler, Sink, PAPER};
use crate::prepare::{Plan, CHUNK, WHOLE};
use crate::splat::{pack, Splat};
use pbvr_kernels::fold::Linear;
use pbvr_kernels::particle::{carried, paper_accepted, place, Placed};
use rayon::prelude::*;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

/// Bytes of records a backend keeps per tetrahedron of the mesh, on top of [`BUDGET_BASE`].
pub const BUDGET_PER_CELL: u64 = 64;

/// Bytes of records a backend keeps whatever the mesh (so small meshes keep their particles).
pub const BUDGET_BASE: u64 = 64 << 20;

/// The most bytes of records a backend keeps for `mesh`: [`BUDGET_PER_CELL`] a listed
/// tetrahedron, or the mesh's own bytes for a grid's (whose tetrahedra take no memory).
pub fn budget(mesh: &crate::Mesh) -> u64 {
    BUDGET_BASE
        + match mesh.tets.is_listed() {
            true => BUDGET_PER_CELL * mesh.tets.len() as u64,
            false => mesh.memory_bytes() as u64,
        }
}

/// Bytes per kept particle (weights and scalar).
const PARTICLE_BYTES: u64 = 16;
/// Bytes per run of one cell's particles (its cell and first particle).
const RUN_BYTES: u64 = 8;

/// The accepted particles of one (paper-mode plan, seed, ensemble).
#[derive(Debug, Default)]
pub struct Kept {
    /// Per run: the tetrahedron whose particles it holds (runs in plan order).
    cells: Vec<u32>,
    /// Per run its first particle, and the particle count last.
    starts: Vec<u32>,
    /// Per particle: its barycentric weights (of vertices 1..3) in its cell.
    bary: Vec<[f32; 3]>,
    /// Per particle: what it carries into the key (the colour field's value where the scene
    /// colours by another field than its opacity; with shading its word, as f32 bits).
    scalar: Vec<f32>,
    /// Candidates the particles were accepted from.
    candidates: u64,
}

/// One chunk's share of a record.
#[derive(Default)]
struct Part {
    cells: Vec<u32>,
    counts: Vec<u32>,
    bary: Vec<[f32; 3]>,
    scalar: Vec<f32>,
}

impl Kept {
    /// Bytes held.
    pub fn bytes(&self) -> u64 {
        self.bary.len() as u64 * PARTICLE_BYTES + self.cells.len() as u64 * RUN_BYTES
    }

    /// Records the accepted particles of `plan`'s `ensemble` (prefix sum `offsets`) with the
    /// sampler's seed and table, in parallel chunks of [`CHUNK`] candidates; `None` when the
    /// record would take more than `budget` bytes, when the plan is not a paper-mode plan of
    /// whole cells, or when the frame is cancelled meanwhile.
    pub fn record(sampler: &Sampler, plan: &Plan, offsets: &[u64], ensemble: u32, budget: u64) -> Option<Kept> {
        if plan.mode != crate::scene::Mode::Paper || plan.piece.iter().any(|&p| p != WHOLE) {
            return None;
        }
        let total = *offsets.last()?;
        let used = AtomicU64::new(0);
        let over = AtomicBool::new(false);
        let weight = |s: f32| sampler.weight.eval(s)[0];
        let parts: Vec<Part> = (0..total.div_ceil(CHUNK))
            .into_par_iter()
            .map(|k| {
                let mut part = Part::default();
                let cancelled = sampler.hooks.is_some_and(|h| h.control.cancelled());
                if cancelled || over.load(Ordering::Relaxed) {
                    over.store(true, Ordering::Relaxed);
                    return part;
                }
                let (start, end) = (k * CHUNK, ((k + 1) * CHUNK).min(total));
                let mut i = offsets.partition_point(|&o| o <= start) - 1;
                let mut at = start;
                while at < end {
                    let cell_end = offsets[i + 1].min(end);
                    if cell_end > at {
                        let cell = plan.cells[i];
                        let scalar = Linear::<f32>::new(sampler.scalars.at(sampler.mesh, cell as usize));
                        let color = sampler.color_of(cell).map(Linear::<f32>::new);
                        let normal = sampler.normal_of(cell, |g| g);
                        let (word, k) = (plan.word(i), plan.accept_of(i));
                        let before = part.bary.len();
                        for j in (at - offsets[i]) as u32..(cell_end - offsets[i]) as u32 {
                            if let Some((b, s)) = paper_accepted(sampler.seed, ensemble, word, &scalar, k, j, weight) {
                                part.bary.push(b);
                                // What a drawn particle carries (CellConsts::carried).
                                part.scalar.push(carried(color.as_ref(), normal.as_ref(), b, s));
                            }
                        }
                        let n = (part.bary.len() - before) as u32;
                        if n > 0 {
                            part.cells.push(cell);
                            part.counts.push(n);
                        }
                        at = cell_end;
                    }
                    i += 1;
                }
                let bytes = part.bary.len() as u64 * PARTICLE_BYTES + part.cells.len() as u64 * RUN_BYTES;
                if used.fetch_add(bytes, Ordering::Relaxed) + bytes > budget {
                    over.store(true, Ordering::Relaxed);
                }
                part
            })
            .collect();
        let particles: usize = parts.iter().map(|p| p.bary.len()).sum();
        if over.load(Ordering::Relaxed) || particles >= u32::MAX as usize {
            return None;
        }
        let runs: usize = parts.iter().map(|p| p.cells.len()).sum();
        let mut kept = Kept {
            cells: Vec::with_capacity(runs),
            starts: Vec::with_capacity(runs + 1),
            bary: Vec::with_capacity(particles),
            scalar: Vec::with_capacity(particles),
            candidates: total,
        };
        let mut at = 0u32;
        for p in parts {
            kept.cells.extend_from_slice(&p.cells);
            for n in p.counts {
                kept.starts.push(at);
                at += n;
            }
            kept.bary.extend_from_slice(&p.bary);
            kept.scalar.extend_from_slice(&p.scalar);
        }
        kept.starts.push(at);
        Some(kept)
    }

    /// Places the kept particles in the sampler's view and hands the on-screen ones to sinks
    /// from `make` (one per chunk of about [`CHUNK`] particles, given to `done` at its end).
    /// Each cell's vertices are the mesh's points projected to homogeneous subpixel coordinates
    /// in this view and rounded to f32 ([`Sampler::vertex`]), as the sampler projects a cell.
    /// The statistics are those of generating the candidates: as many candidates, the kept
    /// particles beyond the near plane accepted, the on-screen ones drawn.
    pub fn draw<S: Sink>(
        &self,
        sampler: &Sampler,
        make: &(impl Fn() -> S + Sync),
        done: &(impl Fn(S) + Sync),
    ) -> SampleStats {
        let n = self.bary.len() as u64;
        let f = sampler.frame::<PAPER>(0);
        let tets = &sampler.mesh.tets;
        let chunks = n.div_ceil(CHUNK);
        let mut st = (0..chunks)
            .into_par_iter()
            .map(|k| {
                let mut st = SampleStats::default();
                if sampler.hooks.is_some_and(|h| h.control.cancelled()) {
                    return st;
                }
                let (start, end) = ((k * CHUNK) as u32, ((k + 1) * CHUNK).min(n) as u32);
                let mut r = self.starts.partition_point(|&s| s <= start) - 1;
                let mut sink = make();
                let mut at = start;
                while at < end {
                    let run_end = self.starts[r + 1].min(end);
                    let h = tets.get(self.cells[r] as usize).map(|v| sampler.vertex(v));
                    let position = Linear::<[f32; 4]>::new(h);
                    for p in at as usize..run_end as usize {
                        match place(&f, &position, self.bary[p]) {
                            Placed::Near => {}
                            Placed::Off => st.accepted += 1,
                            Placed::On { index, depth } => {
                                st.accepted += 1;
                                st.drawn += 1;
                                sink.put(Splat { index, key: pack(depth, self.scalar[p]) });
                            }
                        }
                    }
                    at = run_end;
                    r += 1;
                }
                done(sink);
                if let Some(h) = sampler.hooks {
                    h.advance(self.candidates * (end - start) as u64 / n.max(1));
                }
                st.kept = (end - start) as u64;
                st
            })
            .reduce(SampleStats::default, |a, b| a + b);
        st.candidates = self.candidates;
        st
    }
}

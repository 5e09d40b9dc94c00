//! The plan's types, which the planner (this module's parent) makes and the sampler reads: the
//! per-entry plan ([`Plan`]) with its prefix sums per ensemble, the screen rectangle of an entry
//! ([`ScreenRect`]), and the size of the sampler's work chunks ([`CHUNK`]: the plan's depth
//! buckets are sized in them).

use super::{clip::Piece, PlanCache, PrepareStats, Scalars, View};
use crate::error::Result;
use crate::mesh::Mesh;
use crate::scene::tf::TransferFunction;
use crate::scene::Mode;
use glam::DVec4;
use pbvr_kernels::count::{cell_count, Expected};
use rayon::prelude::*;

/// Candidates per sampler work chunk (a chunk is one task of the parallel draw; a depth bucket
/// holds at least a few per worker).
pub const CHUNK: u64 = 1 << 16;

/// A tetrahedron's subpixel rectangle and view-depth range (from its f64 projection): what
/// occlusion culling tests against the tiles. All NaN when a vertex is nearer than the near
/// plane (its projection is unbounded: never culled).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScreenRect {
    /// Smallest subpixel x.
    pub x0: f32,
    /// Smallest subpixel y.
    pub y0: f32,
    /// Largest subpixel x.
    pub x1: f32,
    /// Largest subpixel y.
    pub y1: f32,
    /// Nearest view depth.
    pub zmin: f32,
    /// Farthest view depth.
    pub zmax: f32,
}

impl ScreenRect {
    /// The rectangle of a tetrahedron with f32 homogeneous subpixel vertices `h` (X·w, Y·w, z,
    /// w), `None` when a vertex is nearer than `z_near` (its projection is not bounded then).
    #[inline]
    pub fn of(h: &[[f32; 4]; 4], z_near: f32) -> Option<ScreenRect> {
        let mut r = ScreenRect {
            x0: f32::INFINITY,
            y0: f32::INFINITY,
            x1: f32::NEG_INFINITY,
            y1: f32::NEG_INFINITY,
            zmin: f32::INFINITY,
            zmax: 0.0,
        };
        for v in h {
            if !(v[2] >= z_near && v[3] > 0.0) {
                return None;
            }
            let (x, y) = (v[0] / v[3], v[1] / v[3]);
            r.x0 = r.x0.min(x);
            r.x1 = r.x1.max(x);
            r.y0 = r.y0.min(y);
            r.y1 = r.y1.max(y);
            r.zmin = r.zmin.min(v[2]);
            r.zmax = r.zmax.max(v[2]);
        }
        Some(r)
    }

    /// Area in subpixels, at least one.
    #[inline]
    pub fn area(&self) -> f32 {
        ((self.x1 - self.x0) * (self.y1 - self.y0)).max(1.0)
    }

    /// The plan's entry: from the f64 homogeneous subpixel vertices, rounded to f32 as the
    /// sampler rounds them; all NaN when unbounded.
    pub(super) fn of_homogeneous(view: &View, h: &[DVec4; 4]) -> ScreenRect {
        let h = h.map(|v| v.as_vec4().to_array());
        ScreenRect::of(&h, view.z_near as f32).unwrap_or(ScreenRect {
            x0: f32::NAN,
            y0: f32::NAN,
            x1: f32::NAN,
            y1: f32::NAN,
            zmin: f32::NAN,
            zmax: f32::NAN,
        })
    }
}

/// A fresh plan identity (see [`Plan::id`]).
pub(super) fn next_plan_id() -> u64 {
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
    NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

/// Plan entries with `piece[i] == WHOLE` sample their whole cell.
pub const WHOLE: u32 = u32::MAX;

/// Which cells to sample and how.
#[derive(Clone, Debug)]
pub struct Plan {
    /// Identity of this plan, unique in the process: a backend may keep data derived from it
    /// (uploaded cells, prefix sums) for as long as a frame hands it the same id. A cached
    /// plan keeps its id across frames.
    pub id: u64,
    /// Mode the densities follow.
    pub mode: Mode,
    /// Per entry: the sampled tetrahedron (the cell of a piece).
    pub cells: Vec<u32>,
    /// Per entry: [`WHOLE`] for a whole cell, else the index of its piece in `pieces`; empty
    /// when every entry is whole. Read it with [`Plan::piece_of`].
    pub piece: Vec<u32>,
    /// Pieces of the cells split against the frustum (physical mode).
    pub pieces: Vec<Piece>,
    /// Entry indices where each depth bucket starts, front to back, and the entry count last
    /// (`[0, n]`: one bucket, no order). Entries of a bucket have their nearest depth in one
    /// range, nearer buckets first (the order occlusion culling needs; the picture does not
    /// depend on the order).
    pub buckets: Vec<usize>,
    /// Per bucket: a depth every entry of the bucket is nearer than at its nearest (the last is
    /// +∞), so a part of an entry lying wholly beyond it can wait for a later bucket.
    pub bucket_depths: Vec<f32>,
    /// Per entry of an ordered plan (empty otherwise): its screen rectangle and depth range, for
    /// occlusion culling without projecting it again.
    pub rects: Vec<ScreenRect>,
    /// Expected candidates per entry (before stochastic rounding).
    pub expected: Vec<f64>,
    /// Per entry: paper 1; physical orthographic 1/τ_max; perspective z_min²/(τ_max·g_max)
    /// (the acceptance is then τ(s)·k, resp. τ(s)·k·(r/z)/z²); empty when every entry's is 1
    /// (paper mode). Read it with [`Plan::accept_of`].
    pub accept: Vec<f32>,
    /// What happened to the cells.
    pub stats: PrepareStats,
    /// Σ expected.
    pub expected_total: f64,
    /// The hash's cell word per sampled cell when the mesh carries global ids
    /// ([`Mesh::cell_ids`]); `None`: the cell's index in `cells`. Read it with [`Plan::word`].
    pub words: Option<Vec<u32>>,
}

impl Plan {
    /// Fills [`Plan::words`] from the mesh's global cell ids (left `None` without them).
    pub(super) fn with_words(mut self, mesh: &Mesh) -> Plan {
        if let Some(ids) = &mesh.cell_ids {
            self.words = Some(self.cells.par_iter().map(|&c| ids[c as usize]).collect());
        }
        self
    }

    /// The hash's cell word of sampled cell `i`: its global id, or its index in the mesh.
    #[inline]
    pub fn word(&self, i: usize) -> u32 {
        match &self.words {
            Some(w) => w[i],
            None => self.cells[i],
        }
    }

    /// Entry `i`'s piece index ([`WHOLE`] for a whole cell).
    #[inline]
    pub fn piece_of(&self, i: usize) -> u32 {
        self.piece.get(i).copied().unwrap_or(WHOLE)
    }

    /// Entry `i`'s acceptance factor ([`Plan::accept`]).
    #[inline]
    pub fn accept_of(&self, i: usize) -> f32 {
        self.accept.get(i).copied().unwrap_or(1.0)
    }

    /// Plans one frame. `particles` is p_max for paper mode (ignored in physical mode).
    /// The same as [`PlanCache::new`] then [`PlanCache::plan`]: keep the cache to plan other views.
    pub fn new(
        mesh: &Mesh,
        scalars: Scalars,
        tf: &TransferFunction,
        view: &View,
        mode: Mode,
        particles: u64,
        skip_threshold: f64,
    ) -> Result<Plan> {
        PlanCache::new(mesh, scalars, tf, mode, particles, skip_threshold)?.plan(mesh, view)
    }

    /// The hash's ensemble word of an entry with piece index `piece` (see [`Plan::piece`]).
    #[inline]
    pub fn stream(&self, piece: u32, ensemble: u32) -> u32 {
        if piece == WHOLE {
            ensemble
        } else {
            pbvr_kernels::hash::piece_stream(ensemble, self.pieces[piece as usize].id)
        }
    }

    /// Prefix sum of the stochastically rounded counts for `ensemble`: `offsets[i]..offsets[i+1]`
    /// are the candidates of sampled cell `i` (one hash per cell decides the fractional part).
    pub fn offsets(&self, seed: u32, ensemble: u32) -> Vec<u64> {
        // The counts written in place, then summed in place (no second array).
        let mut offsets = vec![0u64; self.cells.len() + 1];
        offsets[1..].par_iter_mut().enumerate().for_each(|(i, o)| {
            let stream = self.stream(self.piece_of(i), ensemble);
            *o = cell_count(Expected::of(self.expected[i]), seed, self.word(i), stream) as u64;
        });
        let mut acc = 0u64;
        for o in &mut offsets[1..] {
            acc += *o;
            *o = acc;
        }
        offsets
    }
}

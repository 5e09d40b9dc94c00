//! What a frame reports ([`RenderStats`]): counts of cells and candidates, the
//! milliseconds of each stage ([`StageTimes`]) and the allocations of each
//! ([`FrameAllocs`]). The frame loop (`frame.rs`) fills them; the CLI, the bench,
//! the viewer and Python read them.

use crate::scene::Mode;

/// Milliseconds per stage, summed over ensembles.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct StageTimes {
    /// View, plan (per-cell bounds and counts), lookup tables.
    pub prepare: f64,
    /// Prefix sums, buffer clears, particle generation and splatting (count_prefix + generate_splat).
    pub sample_splat: f64,
    /// Subpixels to pixels.
    pub resolve: f64,
    /// Stochastic rounding of the counts and their prefix sum.
    pub count_prefix: f64,
    /// Buffer clears, particle generation and splatting.
    pub generate_splat: f64,
}

/// Heap allocations of one frame per stage (when the frame has an allocation probe).
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct FrameAllocs {
    /// In prepare.
    pub prepare: u64,
    /// In count/prefix.
    pub count: u64,
    /// In generate+splat.
    pub generate_splat: u64,
    /// In resolve.
    pub resolve: u64,
}

/// What a render did.
#[derive(Clone, Debug, serde::Serialize)]
pub struct RenderStats {
    /// Backend that drew it (`cpu`, `gpu`).
    pub backend: String,
    /// Density model used.
    pub mode: Mode,
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// l.
    pub subpixel_level: u32,
    /// Passes averaged.
    pub ensembles: u32,
    /// Depth layers per subpixel (3D superimposing; 1 = nearest only).
    pub layers: u32,
    /// Seed.
    pub seed: u32,
    /// p_max (paper mode only).
    pub particles: Option<u64>,
    /// Tetrahedra in the mesh.
    pub cells_total: u64,
    /// Cells that drew candidates.
    pub cells_sampled: u64,
    /// Cells skipped as transparent (or non-finite).
    pub cells_skipped: u64,
    /// Cells off-screen or before the near plane.
    pub cells_culled: u64,
    /// Cells crossing the near plane.
    pub cells_near_clipped: u64,
    /// Expected candidates per ensemble (Σ of per-cell expectations: the count the density chose).
    pub candidates_expected: f64,
    /// Cells split against the view frustum (physical mode: straddling it, or spanning a large
    /// ratio of depths) and sampled as pieces.
    pub cells_split: u64,
    /// Pieces the split cells were sampled as.
    pub pieces: u64,
    /// Expected candidates per ensemble that frustum clipping saved: the split cells'
    /// whole-cell bounds less their pieces' bounds.
    pub candidates_clipped: f64,
    /// Sampled volume after clipping over sampled volume before (1 when nothing is clipped;
    /// pieces still straddling the frustum count whole).
    pub visible_volume_fraction: f64,
    /// Candidates generated, all ensembles.
    pub candidates: u64,
    /// Candidates skipped by occlusion culling, all ensembles: of cells, pieces, tree nodes and
    /// buckets found hidden (never generated), and those the early depth test dropped once
    /// projected (never weighed).
    pub candidates_culled: u64,
    /// Candidates not generated because their part of a deep entry lay off screen (the
    /// sampler's lazy frustum clipping, see `sample::strata`), all ensembles.
    pub candidates_off_screen: u64,
    /// Candidates accepted, all ensembles.
    pub accepted: u64,
    /// Accepted particles splatted on screen, all ensembles.
    pub drawn: u64,
    /// Time per stage.
    pub stages_ms: StageTimes,
    /// Whole frame, wall clock.
    pub frame_ms: f64,
    /// Candidates per second of the whole frame.
    pub candidates_per_s: f64,
    /// Threads used.
    pub threads: usize,
    /// Host and bus work of the frame: submissions, waits, bytes up and down, host time
    /// (zeros but `host_ms` on the CPU).
    pub device: crate::backend::DeviceCounters,
    /// The counts (candidates, accepted, drawn, the plan's) are those of an earlier frame: a
    /// device leaving the picture resident reads them back one frame late.
    pub counts_late: bool,
    /// Allocations per stage (0 without a probe; not in the JSON).
    #[serde(skip)]
    pub allocations: FrameAllocs,
}

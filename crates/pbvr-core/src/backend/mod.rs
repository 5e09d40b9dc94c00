//! Where a backend plugs in: the [`Backend`] trait, the [`Capabilities`] a
//! backend reports, and everything a backend gets to draw with — the prepared
//! frame ([`Prepared`]: view, per-cell plan, scalars, lookup tables, settings)
//! and the types inside it — and what a draw is ([`Draw`]: which ensembles,
//! weighted how) and where its picture goes ([`Output`]). The frame loop
//! ([`crate::Frame`]) prepares a frame once (plan cache, tables, and the view's
//! plan unless the backend plans views itself) and asks its backend to draw all
//! its ensembles into the running picture in one call; the CPU backend
//! ([`CpuBackend`]) lives here, the GPU backend in the `pbvr-gpu` crate.
//!
//! A backend must follow the rules of `pbvr-kernels` (hash, counts, fold,
//! acceptance, keys, resolve), so every backend draws the same particles for
//! the same seed.

mod cpu;

pub use crate::prepare::gradient::Gradients;
pub use crate::prepare::lighting::{Eye, FrameShading};
pub use crate::prepare::{Control, Prepared, Progress};
pub use crate::prepare::{Lut, Perspective, Plan, PlanCache, PrepareStats, Scalars, View, ViewFree, LUT_SIZE};
pub use crate::sample::SampleStats;
pub use cpu::{CpuBackend, SplatKind};

use crate::error::Result;

/// How a backend packs a subpixel's nearest particle (see `pbvr_kernels::key`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum KeyPacking {
    /// `depth bits << 32 | scalar bits` with 64-bit atomic min: exact.
    U64,
    /// 20-bit quantised depth | 12-bit table index with 32-bit atomic min (portable; errors in
    /// `pbvr_kernels::key`).
    U32,
}

/// What a backend is and what it can do.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Capabilities {
    /// Short name: `cpu`, `gpu`.
    pub name: String,
    /// The device: CPU threads, or the adapter's name, driver and API.
    pub device: String,
    /// Worker threads (CPU) or 0.
    pub threads: usize,
    /// Subpixel key packing.
    pub key_packing: KeyPacking,
    /// Largest subpixel buffer, bytes.
    pub max_buffer_bytes: u64,
    /// Largest layer count of 3D superimposing.
    pub max_layers: u32,
    /// Free-form facts (tier, limits that bind) for `pbvr info --gpu` and the bench.
    pub notes: Vec<String>,
}

/// What one draw did: particle counts, milliseconds per stage, and its device traffic.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct DrawStats {
    /// Candidates, accepted, drawn (all ensembles of the draw). For a [`Output::Resident`]
    /// draw on a device these may be the counts of an earlier draw ([`DrawStats::late`]).
    pub sample: SampleStats,
    /// Stochastic rounding of the counts and their prefix sum.
    pub count_ms: f64,
    /// Buffer clear, generation and splatting.
    pub generate_splat_ms: f64,
    /// Subpixels to pixels (and a read-back, for a device).
    pub resolve_ms: f64,
    /// Heap allocations per stage, when the frame has an allocation probe.
    pub allocs: StageAllocs,
    /// The plan as the backend made it, for a backend that plans views itself
    /// ([`Backend::plans_views`]): the frame reports these instead of the host's.
    pub plan: Option<DevicePlan>,
    /// What the draw cost the host and the bus.
    pub device: DeviceCounters,
    /// The counts in `sample` (and `plan`) are those of an earlier draw: a device that leaves
    /// the picture resident reads its counters back without waiting, one frame later.
    pub late: bool,
}

impl DrawStats {
    /// Adds the counts, times and traffic of `o` (a later ensemble of the same draw).
    pub fn add(&mut self, o: &DrawStats) {
        self.sample = self.sample + o.sample;
        self.count_ms += o.count_ms;
        self.generate_splat_ms += o.generate_splat_ms;
        self.resolve_ms += o.resolve_ms;
        self.allocs.count += o.allocs.count;
        self.allocs.generate_splat += o.allocs.generate_splat;
        self.allocs.resolve += o.allocs.resolve;
        self.device += o.device;
        self.late |= o.late;
        if o.plan.is_some() {
            self.plan = o.plan;
        }
    }
}

/// The plan of a view as a backend that plans on its device counted it.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct DevicePlan {
    /// Cell counts (as [`PrepareStats`]; volumes are not summed on the device and stay 0).
    pub stats: PrepareStats,
    /// Σ expected candidates per ensemble.
    pub expected_total: f64,
}

/// Host and bus work of one draw: what keeps a device frame from being resident. All zero on
/// the CPU but `host_ms` (the whole draw runs on the host there).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct DeviceCounters {
    /// Queue submissions.
    pub submits: u32,
    /// Times the host waited for the device.
    pub host_waits: u32,
    /// Bytes written to the device (uploads, uniforms).
    pub upload_bytes: u64,
    /// Bytes read back from the device.
    pub readback_bytes: u64,
    /// Host milliseconds in the draw, waits excluded.
    pub host_ms: f64,
    /// Host milliseconds waiting for the device: the frame's one read-back (the device
    /// finishing its work, the copy and the map), 0 where nothing is read back.
    pub wait_ms: f64,
}

impl std::ops::AddAssign for DeviceCounters {
    fn add_assign(&mut self, o: DeviceCounters) {
        self.submits += o.submits;
        self.host_waits += o.host_waits;
        self.upload_bytes += o.upload_bytes;
        self.readback_bytes += o.readback_bytes;
        self.host_ms += o.host_ms;
        self.wait_ms += o.wait_ms;
    }
}

/// Which ensembles a draw adds to the backend's running picture, and how.
#[derive(Clone, Debug, PartialEq)]
pub struct Draw {
    /// Ensembles drawn, each with its own random streams (`0..n` for a whole frame of n).
    pub ensembles: std::ops::Range<u32>,
    /// Weight of each ensemble's picture (1/n for a whole frame).
    pub weight: f32,
    /// Add to the running picture (progressive refinement) instead of starting it anew.
    pub accumulate: bool,
}

impl Draw {
    /// A whole frame of `n` ensembles (at least one), each weighted 1/n, from a fresh picture.
    pub fn frame(n: u32) -> Draw {
        let n = n.max(1);
        Draw { ensembles: 0..n, weight: 1.0 / n as f32, accumulate: false }
    }

    /// Ensemble `e` alone with `weight`, added to the running picture.
    pub fn add(e: u32, weight: f32) -> Draw {
        Draw { ensembles: e..e + 1, weight, accumulate: true }
    }
}

/// Where the running picture is after a draw.
#[derive(Debug)]
pub enum Output<'a> {
    /// In host memory (W × H, row-major), as the CLI, Python and MPI use it. The CPU keeps its
    /// running picture there (pass the same pixels to each accumulating draw); a device reads
    /// its picture back into it once per draw.
    Host(&'a mut [[f32; 3]]),
    /// With the backend: a window shows it from the device ([`Backend::as_any_mut`]), and
    /// [`Backend::read_picture`] reads it when asked. No read-back, no wait.
    Resident,
}

/// Heap allocations of one draw per stage (counted by a probe the caller provides).
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct StageAllocs {
    /// In the count/prefix stage.
    pub count: u64,
    /// In generate+splat.
    pub generate_splat: u64,
    /// In resolve.
    pub resolve: u64,
}

/// A renderer of prepared frames: samples, splats and resolves whole frames (all their
/// ensembles and layers) into a running picture it keeps until a caller asks for it.
pub trait Backend: Send {
    /// What this backend is and can do.
    fn capabilities(&self) -> Capabilities;

    /// Whether the backend plans each view itself from the view-independent plan cache
    /// ([`Prepared::cache`]; the GPU, on its device): the frame loop then hands it no host plan
    /// ([`Prepared::plan`] is `None`). False by default: the frame loop plans the view.
    fn plans_views(&self) -> bool {
        false
    }

    /// Draws the ensembles of `draw` of `frame`, each weighted `draw.weight`, into the running
    /// picture (started anew unless `draw.accumulate`), which ends in `out`. Buffers are the
    /// backend's and are reused across calls; resident data may be keyed by [`Plan::id`] and
    /// the cache's identity.
    fn draw(&mut self, frame: &Prepared<'_>, draw: &Draw, out: Output<'_>) -> Result<DrawStats>;

    /// Resolves the subpixels of the last draw's last ensemble again with `frame`'s colour
    /// table, background and depth enhancement: the running picture becomes `weight` × that
    /// picture (a colour-only change of the transfer function without new particles), in `out`.
    /// Returns the milliseconds it took; refused when nothing of that size and layer count was
    /// drawn.
    fn resolve_last(&mut self, frame: &Prepared<'_>, weight: f32, out: Output<'_>) -> Result<f64>;

    /// Reads the running picture of the last [`Output::Resident`] draw, times `scale`, into
    /// `out` (W × H). Refused when there is none of that size.
    fn read_picture(&mut self, scale: f32, out: &mut [[f32; 3]]) -> Result<()>;

    /// Starts reading the running picture of the last [`Output::Resident`] draw, times
    /// `scale`, without waiting for the device (the browser, where nothing may block on it);
    /// [`Backend::poll_picture`] gives it. By default nothing: the poll reads it at once.
    fn request_picture(&mut self, scale: f32) -> Result<()> {
        let _ = scale;
        Ok(())
    }

    /// The picture [`Backend::request_picture`] asked for, into `out` (W × H), once it has
    /// come back: true then, false while it is on its way. By default a [`Backend::read_picture`].
    fn poll_picture(&mut self, scale: f32, out: &mut [[f32; 3]]) -> Result<bool> {
        self.read_picture(scale, out).map(|()| true)
    }

    /// The backend as `Any`, for a front end that uses what only one backend has (a window
    /// showing the GPU's resident picture as a texture).
    fn as_any_mut(&mut self) -> &mut dyn std::any::Any;

    /// After `error` from [`Backend::draw`]: whether the backend switched to another device
    /// that can draw the frame (`--backend auto` after a GPU refusal); the frame loop then
    /// prepares the frame again and draws it once more. False by default.
    fn fall_back(&mut self, error: &crate::Error) -> bool {
        let _ = error;
        false
    }
}

impl<B: Backend + ?Sized> Backend for Box<B> {
    fn capabilities(&self) -> Capabilities {
        (**self).capabilities()
    }

    fn plans_views(&self) -> bool {
        (**self).plans_views()
    }

    fn draw(&mut self, frame: &Prepared<'_>, draw: &Draw, out: Output<'_>) -> Result<DrawStats> {
        (**self).draw(frame, draw, out)
    }

    fn resolve_last(&mut self, frame: &Prepared<'_>, weight: f32, out: Output<'_>) -> Result<f64> {
        (**self).resolve_last(frame, weight, out)
    }

    fn read_picture(&mut self, scale: f32, out: &mut [[f32; 3]]) -> Result<()> {
        (**self).read_picture(scale, out)
    }

    fn request_picture(&mut self, scale: f32) -> Result<()> {
        (**self).request_picture(scale)
    }

    fn poll_picture(&mut self, scale: f32, out: &mut [[f32; 3]]) -> Result<bool> {
        (**self).poll_picture(scale, out)
    }

    fn as_any_mut(&mut self) -> &mut dyn std::any::Any {
        (**self).as_any_mut()
    }

    fn fall_back(&mut self, error: &crate::Error) -> bool {
        (**self).fall_back(error)
    }
}

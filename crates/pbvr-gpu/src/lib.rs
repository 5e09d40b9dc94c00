//! pbvr-gpu: the GPU backend of pbvr. The same particles as the CPU pipeline
//! — generated, rejected, projected and splatted by wgpu compute shaders that
//! port `pbvr-kernels` line by line (same hash, counts, fold, acceptance, key
//! packing, resolve) — in paper and physical mode, with layers. A frame stays on
//! the device: the mesh, field, plan cache and tables go up once, the device
//! plans each view itself (projection, culling, bounds, the frustum split), and
//! the whole frame is one submission; the picture is read back once or shown
//! from the device. docs/gpu.md has the tiers, the limits and what differs from
//! the CPU and why.
//!
//! - [`auto`]: `--backend auto`, the GPU until it refuses a frame, then the CPU;
//! - [`device_caps`]: adapter, backend, limits and the key tier ([`Tier`]);
//! - [`passes`]: one WGSL file per pass beside the Rust that dispatches it (projection, plan,
//!   split, counts, prefix sum, generate + splat, resolve, present) and the kernel probe;
//! - [`resident`]: what stays on the device between frames;
//! - [`frame`]: the frame driver ([`GpuBackend`]): layout, uniforms, one submission, read-back;
//! - [`pool`]: buffers reused across frames; [`timing`]: per-pass GPU timestamps;
//! - the `pbvr_core::backend::Backend` implementation, and [`render_scene`]: a scene to a
//!   picture through `pbvr_core::Frame`, like `pbvr_core::render`.

#![deny(missing_docs)]

pub mod auto;
pub mod device_caps;
pub mod error;
pub mod frame;
pub mod passes;
pub mod pool;
pub mod resident;
pub mod timing;

pub use auto::AutoBackend;
pub use device_caps::{DeviceCaps, Gpu, GpuOptions, ParamSpace, Tier};
pub use error::{GpuError, Result};
pub use frame::{GpuBackend, GpuStats, Waker};
/// The wgpu this crate is built on (a caller sharing the device, like the viewer, names its types).
pub use wgpu;

use pbvr_core::backend::{Backend, Capabilities, Draw, DrawStats, KeyPacking, Output, Prepared};
use pbvr_core::{Frame, Mesh, Picture, RenderStats, Scene};

/// A GPU error as the frame loop's error (`pbvr_core::Error::Backend` naming the GPU; an
/// error of the scene or mesh as it was).
pub fn to_core(e: GpuError) -> pbvr_core::Error {
    match e {
        GpuError::Core(e) => e,
        e => pbvr_core::Error::Backend { backend: "gpu".into(), message: e.to_string() },
    }
}

impl Backend for GpuBackend {
    fn capabilities(&self) -> Capabilities {
        let c = &self.gpu.caps;
        Capabilities {
            name: "gpu".into(),
            device: format!("{} ({}, {}, {})", c.adapter, c.device_type, c.backend, c.driver),
            threads: 0,
            key_packing: match c.tier {
                Tier::Key64 => KeyPacking::U64,
                Tier::Key32 => KeyPacking::U32,
            },
            // Bands lift the binding limit; the subpixel count stays within u32 indices.
            max_buffer_bytes: pbvr_core::limits::MAX_BUFFER_BYTES.min(c.max_buffer.max(self.gpu.binding_limit())),
            max_layers: if self.gpu.caps.tier == Tier::Key32 || self.gpu.caps.layers64 {
                pbvr_core::limits::MAX_LAYERS
            } else {
                1
            },
            notes: vec![
                format!("tier {}", c.tier.name()),
                format!("storage binding {:.0} MiB", self.gpu.binding_limit() as f64 / (1u64 << 20) as f64),
                format!("timestamps {}", if c.timestamps { "yes" } else { "no" }),
            ],
        }
    }

    /// The GPU plans every view on its device from the plan cache.
    fn plans_views(&self) -> bool {
        true
    }

    /// Stages: count = GPU plan + counts + prefix sum, generate_splat = GPU splat, resolve =
    /// GPU resolve (timestamps; without them the host's time of the frame goes to
    /// generate_splat).
    fn draw(&mut self, frame: &Prepared<'_>, draw: &Draw, out: Output<'_>) -> pbvr_core::Result<DrawStats> {
        match out {
            Output::Host(acc) => self.draw_host(frame, draw, acc),
            Output::Resident => self.draw_resident(frame, draw),
        }
        .map_err(to_core)
    }

    fn resolve_last(&mut self, frame: &Prepared<'_>, weight: f32, out: Output<'_>) -> pbvr_core::Result<f64> {
        match out {
            Output::Host(acc) => self.resolve_again(frame, weight, Some(acc)),
            Output::Resident => self.resolve_again(frame, weight, None),
        }
        .map_err(to_core)
    }

    fn read_picture(&mut self, scale: f32, out: &mut [[f32; 3]]) -> pbvr_core::Result<()> {
        self.read_resident(scale, out).map_err(to_core)
    }

    fn request_picture(&mut self, scale: f32) -> pbvr_core::Result<()> {
        self.request_resident(scale).map_err(to_core)
    }

    fn poll_picture(&mut self, _scale: f32, out: &mut [[f32; 3]]) -> pbvr_core::Result<bool> {
        self.poll_resident(out).map_err(to_core)
    }

    fn as_any_mut(&mut self) -> &mut dyn std::any::Any {
        self
    }
}

/// Renders `scene` of `mesh` on the GPU through the frame loop (`pbvr_core::Frame`), like
/// `pbvr_core::render` on the CPU: the picture, the statistics, and the GPU's record of the
/// last ensemble.
pub fn render_scene(
    frame: &mut Frame<GpuBackend>,
    mesh: &Mesh,
    scene: &Scene,
) -> Result<(Picture, RenderStats, GpuStats)> {
    let (pic, stats) = frame.render(mesh, scene)?;
    let st = frame.backend().last_stats.clone().unwrap_or_default();
    Ok((pic, stats, st))
}

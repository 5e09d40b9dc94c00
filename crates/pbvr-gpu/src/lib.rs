//! pbvr-gpu: the GPU backend of pbvr. The same particles as the CPU pipeline
//! — generated, rejected, projected and splatted by wgpu compute shaders that
//! port `pbvr-kernels` line by line (same hash, counts, fold, acceptance, key
//! packing, resolve) — in paper and physical mode. docs/gpu.md has the tiers,
//! the limits and what differs from the CPU and why.
//!
//! - [`device_caps`]: adapter, backend, limits and the key tier ([`Tier`]);
//! - [`passes`]: one WGSL file per pass beside the Rust that dispatches it (counts,
//!   prefix sum, generate + splat, resolve) and the kernel probe for the golden test;
//! - [`frame`]: the frame driver ([`GpuBackend`]): upload, chunking, ensembles, read-back;
//! - [`pool`]: buffers reused across frames; [`timing`]: per-pass GPU timestamps;
//! - the `pbvr_core::backend::Backend` implementation, and [`render_scene`]: a scene to a
//!   picture through `pbvr_core::Frame`, like `pbvr_core::render`.

#![deny(missing_docs)]

pub mod device_caps;
pub mod error;
pub mod frame;
pub mod passes;
pub mod pool;
pub mod timing;

pub use device_caps::{DeviceCaps, Gpu, GpuOptions, Tier};
pub use error::{GpuError, Result};
pub use frame::{GpuBackend, GpuStats};
/// The wgpu this crate is built on (a caller sharing the device, like the viewer, names its types).
pub use wgpu;

use pbvr_core::backend::{Backend, Capabilities, Draw, DrawStats, KeyPacking, Output, Prepared};
use pbvr_core::{Frame, Mesh, Picture, RenderStats, Scene};

fn to_core(e: GpuError) -> pbvr_core::Error {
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
            max_layers: 1,
            notes: vec![
                format!("tier {}", c.tier.name()),
                format!("storage binding {:.0} MiB", self.gpu.binding_limit() as f64 / (1u64 << 20) as f64),
                format!("timestamps {}", if c.timestamps { "yes" } else { "no" }),
            ],
        }
    }

    /// Stages: count = upload + GPU count and prefix sum, generate_splat = GPU splat, resolve =
    /// GPU resolve + read-back (GPU times from timestamps; without them the host's wall time
    /// of the passes goes to generate_splat).
    fn draw(&mut self, frame: &Prepared<'_>, draw: &Draw, out: Output<'_>) -> pbvr_core::Result<DrawStats> {
        let Output::Host(acc) = out else {
            return Err(pbvr_core::Error::Refused("resident pictures are not implemented yet".into()));
        };
        if !draw.accumulate {
            acc.fill([0.0; 3]);
        }
        let st = self.draw_range(frame, draw.ensembles.clone(), draw.weight, acc).map_err(to_core)?;
        frame.advance(st.sample.candidates);
        let (count, splat, resolve) = match st.gpu_ms {
            Some(t) => (t.count + t.scan, t.splat, t.resolve),
            None => (0.0, (st.draw_ms - st.readback_ms).max(0.0), 0.0),
        };
        self.last_stats = Some(st.clone());
        Ok(DrawStats {
            sample: st.sample.into(),
            count_ms: st.upload_ms + count,
            generate_splat_ms: splat,
            resolve_ms: resolve + st.readback_ms,
            ..Default::default()
        })
    }

    fn resolve_last(&mut self, frame: &Prepared<'_>, weight: f32, out: Output<'_>) -> pbvr_core::Result<f64> {
        let Output::Host(acc) = out else {
            return Err(pbvr_core::Error::Refused("resident pictures are not implemented yet".into()));
        };
        acc.fill([0.0; 3]);
        self.resolve_again(frame, weight, acc).map_err(to_core)
    }

    fn read_picture(&mut self, _scale: f32, _out: &mut [[f32; 3]]) -> pbvr_core::Result<()> {
        Err(pbvr_core::Error::Refused("resident pictures are not implemented yet".into()))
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

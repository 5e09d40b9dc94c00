//! The GPU frame driver: a whole frame — every ensemble and layer — in one
//! submission, planned on the device, its picture kept there. The host's work
//! per frame does not grow with the mesh: what the mesh, the field, the plan
//! cache and the transfer function give goes up once ([`crate::resident`]), a
//! camera move writes one uniform (a few hundred bytes), and the device
//! projects the points, plans the view (culling, bounds, the frustum split of
//! physical mode) and then, per ensemble, counts, scans, splats and resolves
//! into a running picture. A frame read into host memory ends with one copy of
//! its 8-bit picture, counters and timestamps to a staging buffer and one wait;
//! a resident frame (a window) waits for nothing: its counters come back
//! asynchronously and are reported by a later frame.
//!
//! Chunking (device limits, docs/gpu.md): the base cells are split into
//! dispatch groups whose entries, pieces and offsets fit one storage binding
//! (and, in paper mode, whose candidates stay below 2³¹); the subpixel buffer
//! into bands of whole pixel rows that fit one binding, each band splatting
//! every group and keeping its rows. A pixel row that exceeds a binding, or a
//! whole-mesh array that does, is a [`GpuError::TooLarge`].
//!
//! Here: the backend, its frame (uniforms, encoding, the one submission) and the colour-only
//! resolve again; `layout` cuts a frame to the device (groups, bands, buffers, bind groups);
//! `readback` brings counters and pictures back, waiting or not; `keys` reads one
//! ensemble's subpixel keys for compositing on the host (MPI).

mod keys;
mod layout;
mod readback;

use crate::device_caps::{Gpu, GpuOptions, ParamSpace, Scope, Tier};
use crate::error::{bytes, GpuError, Result};
use crate::passes::count::CountPass;
use crate::passes::plan::PlanPass;
use crate::passes::present::{PresentPass, TEXTURE_FORMAT};
use crate::passes::project::ProjectPass;
use crate::passes::resolve::ResolvePass;
use crate::passes::scan::{ScanBinding, ScanParams, ScanPass, BLOCK};
use crate::passes::splat::{SplatPass, PER_GROUP};
use crate::passes::split::SplitPass;
use crate::passes::*;
use crate::pool::Pool;
use crate::resident::Resident;
use crate::timing::{PassKind, PassTimes, Timer};
use glam::{DMat4, DVec3};
use pbvr_core::backend::{Draw, DrawStats, PrepareStats, Prepared, SampleStats, ViewFree};
use pbvr_core::Mode;
use pbvr_kernels::resolve::subpixel_weight;
use std::collections::VecDeque;
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::Arc;
use web_time::Instant;
use wgpu::BufferUsages as U;

use layout::{Binds, Layout};
pub use readback::Waker;
use readback::{counters_at, map_wait, overflow_error, Counted, Inflight, PictureRead};

/// Most candidates of one dispatch group in one ensemble (u32 offsets with room to spare).
pub const GROUP_CANDIDATES: u64 = 1 << 31;

/// Base cells per group boundary (so group slices start 256-byte aligned).
const CELL_ALIGN: u32 = 64;

/// Room for pieces per group at first; it grows (×4) when a view splits into more.
const FIRST_PIECES: u32 = 1 << 14;

/// Bytes of an entry (two vec4<u32>) and of a piece's geometry (five vec4).
const ENTRY_BYTES: u64 = 32;
/// Bytes per piece in the plan buffer: 4 homogeneous vertices, the vertex scalars and the
/// vertex colour values and its vertex gradients' three components (`PIECE_VEC4S` in frame.wgsl).
const GEOM_BYTES: u64 = 144;

/// Statistics read-backs of resident frames in flight at most (more waits for the oldest).
const IN_FLIGHT: usize = 4;

/// What a GPU frame did, beside the particle counts.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct GpuStats {
    /// Particle counts, all ensembles drawn.
    pub sample: SampleCounts,
    /// Milliseconds on the host: uploads of what changed.
    pub upload_ms: f64,
    /// Milliseconds on the host: encode and submit, the wait included.
    pub draw_ms: f64,
    /// Milliseconds of the one wait (the device finishing the frame) and the read-back.
    pub readback_ms: f64,
    /// GPU time per pass kind in ms, when the device has timestamps.
    pub gpu_ms: Option<PassTimes>,
    /// Dispatch groups of the plan.
    pub groups: u32,
    /// Bands of the subpixel buffer.
    pub bands: u32,
    /// Key tier used.
    pub tier: Option<Tier>,
    /// Device bytes held by the buffer pool.
    pub device_bytes: u64,
    /// Room for frustum pieces per group.
    pub piece_capacity: u32,
}

/// Candidates, accepted and drawn particles.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct SampleCounts {
    /// Candidates generated.
    pub candidates: u64,
    /// Accepted.
    pub accepted: u64,
    /// Splatted on screen.
    pub drawn: u64,
}

impl From<SampleCounts> for SampleStats {
    fn from(c: SampleCounts) -> SampleStats {
        SampleStats {
            candidates: c.candidates,
            accepted: c.accepted,
            drawn: c.drawn,
            culled: 0,
            off_screen: 0,
            kept: 0,
        }
    }
}

/// A window's texture that resident frames present into.
struct Target {
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    size: (u32, u32),
    bind: Option<(u64, wgpu::BindGroup)>,
}

/// The GPU backend: an open device, its compiled passes, and what stays on it across
/// frames (the resident data, the buffers, the running picture).
pub struct GpuBackend {
    /// The device.
    pub gpu: Gpu,
    project: ProjectPass,
    plan: PlanPass,
    split: SplitPass,
    count: CountPass,
    scan: ScanPass,
    splat: SplatPass,
    resolve: ResolvePass,
    present: PresentPass,
    pool: Pool,
    resident: Resident,
    layout: Option<Layout>,
    binds: Option<Binds>,
    /// The static uniform slots as last written.
    statics: Vec<u8>,
    timer: Option<Timer>,
    /// (width, height, level, layers) of the last draw when its last ensemble's keys are kept.
    kept: Option<(u32, u32, u32, u32)>,
    /// Keys may be non-zero (kept after a frame): cleared before the next.
    keys_dirty: bool,
    /// Size of the running picture on the device.
    running: Option<(u32, u32)>,
    piece_cap: u32,
    inflight: VecDeque<Inflight>,
    /// Staging buffers of resident frames' counters, free for reuse.
    spare: Vec<wgpu::Buffer>,
    /// The picture read-back in flight, if one was requested.
    reading: Option<PictureRead>,
    late: Counted,
    exact: bool,
    target: Option<Target>,
    /// Told when a picture read without waiting has come back ([`GpuBackend::set_waker`]).
    waker: Option<Waker>,
    texture_scale: f32,
    /// What the last draw did.
    pub last_stats: Option<GpuStats>,
}

/// Milliseconds since `t`.
fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

fn pool_ref<'a>(pool: &'a Pool, name: &'static str) -> &'a wgpu::Buffer {
    pool.peek(name).expect("every buffer is allocated by Pool::get before it is bound")
}

/// A binding of `size` bytes at `offset` of `buffer`.
fn slice(buffer: &wgpu::Buffer, offset: u64, size: u64) -> wgpu::BufferBinding<'_> {
    wgpu::BufferBinding { buffer, offset, size: std::num::NonZeroU64::new(size.max(16).next_multiple_of(16)) }
}

impl GpuBackend {
    /// Opens the device and compiles the passes (a shader the device rejects is an error).
    pub fn new(options: GpuOptions) -> Result<GpuBackend> {
        GpuBackend::on(Gpu::new(options)?)
    }

    /// The backend on a device opened elsewhere (a window that shares it: [`Gpu::from_device`]);
    /// compiles the passes.
    pub fn on(gpu: Gpu) -> Result<GpuBackend> {
        let limits = gpu.device.limits();
        let params = gpu.caps.params;
        let (have, need) = (limits.max_storage_buffers_per_shader_stage, params.storage_per_stage());
        let uniforms = limits.max_uniform_buffers_per_shader_stage;
        if have < need || (params == ParamSpace::Uniform && uniforms < 3) {
            return Err(GpuError::Unsupported {
                what: format!(
                    "a device with {have} storage and {uniforms} uniform buffers per shader stage (the splat pass \
                     binds {need} storage buffers, and 3 uniforms when its parameters are uniforms)"
                ),
                advice: "open the device with the adapter's limits (Gpu::device_descriptor), or use --backend cpu",
            });
        }
        let tier = gpu.caps.tier;
        let layers64 = gpu.caps.layers64;
        let passes = gpu.scoped("compiling the passes", || {
            let d = &gpu.device;
            Ok((
                ProjectPass::new(d, params),
                PlanPass::new(d, params),
                SplitPass::new(d, params),
                CountPass::new(d, params),
                ScanPass::new(d),
                SplatPass::new(d, params, tier, layers64),
                ResolvePass::new(d, params),
                PresentPass::new(d, params),
            ))
        })?;
        let (project, plan, split, count, scan, splat, resolve, present) = passes;
        let timer = gpu.caps.timestamps.then(|| Timer::new(&gpu));
        Ok(GpuBackend {
            gpu,
            project,
            plan,
            split,
            count,
            scan,
            splat,
            resolve,
            present,
            pool: Pool::default(),
            resident: Resident::default(),
            layout: None,
            binds: None,
            statics: Vec::new(),
            timer,
            kept: None,
            keys_dirty: false,
            running: None,
            piece_cap: FIRST_PIECES,
            inflight: VecDeque::new(),
            spare: Vec::new(),
            reading: None,
            waker: None,
            late: Counted::default(),
            exact: false,
            target: None,
            texture_scale: 1.0,
            last_stats: None,
        })
    }

    /// Reads pictures back exactly (f32, 12 bytes a pixel) instead of as the 8-bit RGBA they
    /// are shown and saved as (4 bytes a pixel, the default): for callers that compute with
    /// the values (progressive sums on the host, comparisons below one 8-bit level).
    pub fn exact_readback(mut self, on: bool) -> GpuBackend {
        self.exact = on;
        self
    }

    /// Device bytes held by the buffers.
    pub fn device_bytes(&self) -> u64 {
        self.pool.bytes()
    }

    /// The texture resident frames present into (`width` × `height`, [`TEXTURE_FORMAT`],
    /// sampled by a window), made or remade here at that size; each resident draw writes
    /// its running picture times [`GpuBackend::set_texture_scale`] into it. Returns the view
    /// and whether the texture is new (a window registers it again).
    pub fn texture(&mut self, width: u32, height: u32) -> (&wgpu::TextureView, bool) {
        let fresh = self.target.as_ref().is_none_or(|t| t.size != (width, height));
        if fresh {
            let texture = self.gpu.device.create_texture(&wgpu::TextureDescriptor {
                label: Some("pbvr picture"),
                size: wgpu::Extent3d { width: width.max(1), height: height.max(1), depth_or_array_layers: 1 },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: TEXTURE_FORMAT,
                usage: wgpu::TextureUsages::STORAGE_BINDING | wgpu::TextureUsages::TEXTURE_BINDING,
                view_formats: &[],
            });
            let view = texture.create_view(&Default::default());
            self.target = Some(Target { texture, view, size: (width, height), bind: None });
        }
        let t = self.target.as_ref().map(|t| &t.view).expect("made above");
        (t, fresh)
    }

    /// The factor the running picture is multiplied by when a resident draw presents it into
    /// the texture (1/n for a sum of n ensembles of weight 1).
    pub fn set_texture_scale(&mut self, scale: f32) {
        self.texture_scale = scale;
    }

    /// The frame's uniform.
    fn frame_params(&self, r: &Prepared<'_>, draw: &Draw, scale: f32) -> FrameParams {
        let v = &r.view;
        let c = self.resident.centre;
        let m = v.m * DMat4::from_translation(DVec3::from(c));
        let density = match (r.mode(), v.perspective) {
            (Mode::Paper, _) => 0,
            (Mode::Physical, None) => 1,
            (Mode::Physical, Some(_)) => 2,
        };
        let per_volume = match r.cache.view_free() {
            ViewFree::Paper { per_volume, .. } => per_volume as f32,
            ViewFree::Physical { .. } => 0.0,
        };
        let p = v.perspective;
        let bg = r.background;
        let sh = r.shading.as_ref();
        FrameParams {
            m: m.as_mat4().to_cols_array(),
            width: v.width,
            height: v.height,
            level: v.level,
            density,
            seed: r.seed,
            ensemble0: draw.ensembles.start,
            ensemble_last: draw.ensembles.end.saturating_sub(1).max(draw.ensembles.start),
            layers: r.layers.max(1),
            z_near: v.z_near as f32,
            cx: p.map_or(0.0, |p| p.cx as f32),
            cy: p.map_or(0.0, |p| p.cy as f32),
            c: p.map_or(0.0, |p| p.c as f32),
            g_corner: p.map_or(1.0, |p| p.g_corner as f32),
            ortho_s2: (v.ortho_side * v.ortho_side) as f32,
            per_volume,
            beta: r.beta,
            w_lo: r.weight.table().lo,
            w_scale: r.weight.table().scale,
            c_lo: r.colors.table().lo,
            c_scale: r.colors.table().scale,
            background: [bg[0], bg[1], bg[2], 0.0],
            depth_enhancement: r.depth_enhancement as u32,
            cell_scalars: self.resident.cell_scalars as u32,
            scal_stride: self.resident.scal_stride,
            grad_off: self.resident.grad_off,
            colored: self.resident.colored as u32,
            g_min2: sh.map_or(0.0, |s| s.normals.g_min2),
            shade_k: sh.map_or([0.0; 4], |s| {
                let k = s.lighting;
                [k.ambient, k.diffuse, k.specular, k.specular_power]
            }),
            light: sh.map_or([0.0; 4], |s| [s.light[0], s.light[1], s.light[2], s.lighting.two_sided as u32 as f32]),
            eye_d0: sh.map_or([0.0; 4], |s| [s.eye.d0[0], s.eye.d0[1], s.eye.d0[2], 0.0]),
            eye_dx: sh.map_or([0.0; 4], |s| [s.eye.dx[0], s.eye.dx[1], s.eye.dx[2], 0.0]),
            eye_dy: sh.map_or([0.0; 4], |s| [s.eye.dy[0], s.eye.dy[1], s.eye.dy[2], 0.0]),
            key32: (self.gpu.caps.tier == Tier::Key32) as u32,
            pix_width: r.width,
            norm: subpixel_weight(draw.weight, v.level),
            scale,
            n_points: self.resident.n_points,
            n_cells: self.resident.n_cells,
        }
    }

    /// Writes the frame's uniform, and the static slots when they changed; returns the bytes.
    fn write_params(&mut self, lay: &Layout, fp: &FrameParams) -> u64 {
        let mut statics = vec![0u8; (lay.slots() - FRAME_SLOTS as usize) * SLOT as usize];
        let max_dim = self.gpu.caps.max_workgroups_per_dim;
        for (gi, g) in lay.groups.iter().enumerate() {
            let gp = GroupParams {
                len: g.len,
                cap: lay.key.cap,
                slot: gi as u32,
                max_dim,
                c0: g.c0,
                start: g.start,
                pad: [0; 2],
            };
            let at = (lay.group_slot(gi) - FRAME_SLOTS * SLOT) as usize;
            statics[at..at + 32].copy_from_slice(bytemuck::bytes_of(&gp));
            let sp = ScanParams::new(g.len + lay.key.cap, PER_GROUP, max_dim, gi as u32);
            let at = (lay.scan_slot(gi) - FRAME_SLOTS * SLOT) as usize;
            statics[at..at + std::mem::size_of::<ScanParams>()].copy_from_slice(bytemuck::bytes_of(&sp));
        }
        for b in 0..lay.bands {
            let bp = lay.band(b, lay.key.height, lay.key.level);
            let at = (lay.band_slot(b) - FRAME_SLOTS * SLOT) as usize;
            statics[at..at + 16].copy_from_slice(bytemuck::bytes_of(&bp));
        }
        let params = pool_ref(&self.pool, "params");
        let q = &self.gpu.queue;
        let mut written = std::mem::size_of::<FrameParams>() as u64;
        q.write_buffer(params, 0, bytemuck::bytes_of(fp));
        if statics != self.statics {
            q.write_buffer(params, FRAME_SLOTS * SLOT, &statics);
            written += statics.len() as u64;
            self.statics = statics;
        }
        written
    }

    /// Records the frame: the view's plan, then every ensemble (counts, scan, per band splat
    /// and resolve), into the running picture.
    fn encode(&mut self, enc: &mut wgpu::CommandEncoder, lay: &Layout, draw: &Draw, pixels: u64, restore: bool) {
        let max_dim = self.gpu.caps.max_workgroups_per_dim;
        // The shading variants of the splat, split and resolve when the scalars carry gradients.
        let shaded = self.resident.grad_off != 0;
        let pool = &self.pool;
        let buf = |n: &'static str| pool_ref(pool, n);
        let b = self.binds.as_ref().expect("ensure() made the bind groups");
        if self.keys_dirty {
            enc.clear_buffer(buf("keys"), 0, None);
        }
        enc.clear_buffer(buf("counters"), 0, None);
        if restore {
            enc.copy_buffer_to_buffer(buf("acc backup"), 0, buf("acc"), 0, pixels * 12);
        } else if draw.accumulate {
            enc.copy_buffer_to_buffer(buf("acc"), 0, buf("acc backup"), 0, pixels * 12);
        } else {
            enc.clear_buffer(buf("acc"), 0, Some(pixels * 12));
        }
        let mut timer = self.timer.as_mut();
        if let Some(t) = timer.as_mut() {
            t.begin();
        }
        let mut pass = |enc: &mut wgpu::CommandEncoder,
                        kind: PassKind,
                        label: &str,
                        f: &mut dyn FnMut(&mut wgpu::ComputePass<'_>)| {
            let tw = timer.as_mut().and_then(|t| t.writes(kind));
            let mut p =
                enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some(label), timestamp_writes: tw });
            f(&mut p);
        };
        let n_points = self.resident.n_points;
        pass(enc, PassKind::Plan, "plan", &mut |p| {
            self.project.project.dispatch(p, &b.project, n_points.div_ceil(WG), max_dim);
            self.project.start.dispatch(p, &b.start, 1, max_dim);
            for (gi, g) in lay.groups.iter().enumerate() {
                self.plan.plan.dispatch(p, &b.plan[gi], g.len.div_ceil(WG), max_dim);
                self.plan.split_args.dispatch(p, &b.split_args[gi], 1, max_dim);
            }
            for (gi, g) in lay.groups.iter().enumerate() {
                self.split.split.dispatch_indirect_as(p, &b.split[gi], buf("indirect"), g.indirect + 16, shaded);
            }
        });
        let n = draw.ensembles.len();
        let pw = lay.key.width / lay.key.level;
        let splat = match (lay.key.layers > 1, &self.splat.layered) {
            (true, Some(k)) => k,
            _ => &self.splat.one,
        };
        for k in 0..n {
            pass(enc, PassKind::Count, "count", &mut |p| {
                for (gi, g) in lay.groups.iter().enumerate() {
                    self.count.count.dispatch(p, &b.count[gi], (g.len + lay.key.cap).div_ceil(WG), max_dim);
                }
            });
            pass(enc, PassKind::Scan, "scan", &mut |p| {
                for (gi, g) in lay.groups.iter().enumerate() {
                    self.scan.encode(p, &b.scan[gi], g.len + lay.key.cap, max_dim);
                }
            });
            for band in 0..lay.bands {
                pass(enc, PassKind::Splat, "splat", &mut |p| {
                    for (gi, g) in lay.groups.iter().enumerate() {
                        let bg = &b.splat[band as usize][gi];
                        splat.dispatch_indirect_as(p, bg, buf("indirect"), g.indirect, shaded);
                    }
                });
                let rows = lay.band(band, lay.key.height, lay.key.level).rows;
                pass(enc, PassKind::Resolve, "resolve", &mut |p| {
                    let groups = (pw * rows).div_ceil(64);
                    self.resolve.resolve.dispatch_as(p, &b.resolve[band as usize], groups, max_dim, shaded);
                    if band + 1 == lay.bands && k + 1 < n {
                        self.project.next.dispatch(p, &b.next, 1, max_dim);
                    }
                });
            }
        }
    }

    /// Checks what a frame asks for against what this device does.
    fn check(&self, r: &Prepared<'_>) -> Result<()> {
        if r.layers > 1 && self.splat.layered.is_none() {
            return Err(GpuError::Unsupported {
                what: format!(
                    "3D superimposing ({} layers) with 64-bit keys on '{}' (its 64-bit atomics cannot return their old value)",
                    r.layers, self.gpu.caps.adapter
                ),
                advice: "use --backend cpu for layers, or the key32 tier",
            });
        }
        if r.plan.is_some() {
            return Err(GpuError::Core(pbvr_core::Error::Internal(
                "the GPU plans views itself but was handed a host plan".into(),
            )));
        }
        let cell = |s: &pbvr_core::backend::Scalars<'_>| matches!(s, pbvr_core::backend::Scalars::Cell(_));
        if r.color_scalars.as_ref().is_some_and(|c| cell(c) != cell(&r.scalars)) {
            return Err(GpuError::Unsupported {
                what: "a colour field and an opacity field of which one is point data and the other cell data".into(),
                advice: "use --backend cpu for that pair (or average the cell field to the points)",
            });
        }
        if let Some(sh) = &r.shading {
            if matches!(r.scalars, pbvr_core::backend::Scalars::Point(_))
                && matches!(sh.gradients, pbvr_core::backend::Gradients::Cell(_))
            {
                return Err(GpuError::Unsupported {
                    what: "flat normals of a point field".into(),
                    advice: "use smooth normals on the GPU (shading.normals), or --backend cpu",
                });
            }
            if r.layers > 1 && self.gpu.caps.tier == Tier::Key32 {
                return Err(GpuError::Unsupported {
                    what: format!("shading with 3D superimposing ({} layers) on the key32 tier", r.layers),
                    advice: "use --backend cpu to shade layers on this device (its keys have no room for normals)",
                });
            }
        }
        Ok(())
    }

    /// Uploads, lays out and encodes a frame of `r`; returns the layout and the upload bytes.
    fn prepare(&mut self, r: &Prepared<'_>) -> Result<(Layout, u64)> {
        self.check(r)?;
        let scope = Scope::push(&self.gpu);
        let up = self.resident.upload(&self.gpu, &mut self.pool, r);
        scope.pop(&self.gpu, "uploading the mesh, field, plan or tables")?;
        let uploaded = up?;
        let lay = match &self.layout {
            Some(l) if self.layout_fits(l, r) => l.clone(),
            _ => self.layout(r)?,
        };
        let scope = Scope::push(&self.gpu);
        self.ensure(&lay, r.width, r.height);
        let made = scope.pop(&self.gpu, "making the frame's buffers and bind groups");
        if made.is_err() {
            self.binds = None;
        }
        made?;
        self.layout = Some(lay.clone());
        Ok((lay, uploaded))
    }

    /// Draws `draw` of `r` into the running picture and reads it into `out` (8-bit RGBA, or
    /// f32 with [`GpuBackend::exact_readback`]): one submission, one wait.
    pub fn draw_host(&mut self, r: &Prepared<'_>, draw: &Draw, out: &mut [[f32; 3]]) -> Result<DrawStats> {
        let t0 = Instant::now();
        let (pw, ph) = (r.width, r.height);
        let pixels = pw as u64 * ph as u64;
        if out.len() as u64 != pixels {
            return Err(GpuError::Unsupported {
                what: format!("a picture of {} pixels for a {pw}x{ph} frame", out.len()),
                advice: "pass a W x H picture",
            });
        }
        if draw.accumulate && self.running != Some((pw, ph)) {
            return Err(GpuError::Unsupported {
                what: "accumulating onto a running picture of another size".into(),
                advice: "draw the frame anew",
            });
        }
        let mut st = DrawStats::default();
        let mut restore = false;
        let mut wait_ms = 0.0;
        let base = GpuBackend::frame_base(r);
        loop {
            let (lay, uploaded) = self.prepare(r)?;
            st.device.upload_bytes += uploaded;
            let fp = self.frame_params(r, draw, 1.0);
            st.device.upload_bytes += self.write_params(&lay, &fp);
            let words = counter_words(lay.groups.len());
            let scope = Scope::push(&self.gpu);
            let d = self.gpu.device.clone();
            let mut enc = d.create_command_encoder(&Default::default());
            self.encode(&mut enc, &lay, draw, pixels, restore);
            let picture_bytes = pixels * self.pixel_bytes();
            let src = self.encode_present(&mut enc, pixels)?;
            let stamps = self.timer.as_ref().and_then(|t| t.finish(&mut enc)).map(|(b, n)| (b.clone(), n));
            let stamp_bytes = stamps.as_ref().map_or(0, |s| s.1);
            let total = picture_bytes + words as u64 * 4 + stamp_bytes;
            let staging = self.pool.get(&d, "staging", total, U::MAP_READ | U::COPY_DST).clone();
            enc.copy_buffer_to_buffer(pool_ref(&self.pool, src), 0, &staging, 0, picture_bytes);
            enc.copy_buffer_to_buffer(pool_ref(&self.pool, "counters"), 0, &staging, picture_bytes, words as u64 * 4);
            if let Some((b, n)) = &stamps {
                enc.copy_buffer_to_buffer(b, 0, &staging, picture_bytes + words as u64 * 4, *n);
            }
            let data = self.submit_and_wait(enc, scope, &staging, total, "drawing the frame", &mut st, &mut wait_ms)?;
            self.keys_dirty = true;
            self.running = Some((pw, ph));
            let counted = counters_at(&data, picture_bytes as usize, words, base);
            if counted.overflow & OVER_PIECES != 0 && self.grow_pieces() {
                restore = draw.accumulate;
                continue;
            }
            overflow_error(counted.overflow, self.piece_cap)?;
            self.unpack(&data[..picture_bytes as usize], out);
            let times = stamps.as_ref().and(self.timer.as_ref()).map(|t| {
                let at = (picture_bytes + words as u64 * 4) as usize;
                let ticks: Vec<u64> = bytemuck::pod_collect_to_vec(&data[at..at + stamp_bytes as usize]);
                t.times(&ticks)
            });
            self.kept = (lay.bands == 1).then_some((pw, ph, r.view.level, r.layers.max(1)));
            st.sample = counted.sample.into();
            st.plan = Some(pbvr_core::backend::DevicePlan { stats: counted.plan, expected_total: counted.expected });
            fill_times(&mut st, times, ms(t0) - wait_ms);
            st.device.host_ms = ms(t0) - wait_ms;
            st.device.wait_ms = wait_ms;
            self.last_stats = Some(GpuStats {
                sample: counted.sample,
                upload_ms: 0.0,
                draw_ms: ms(t0),
                readback_ms: wait_ms,
                gpu_ms: times,
                groups: lay.groups.len() as u32,
                bands: lay.bands,
                tier: Some(self.gpu.caps.tier),
                device_bytes: self.pool.bytes(),
                piece_capacity: lay.key.cap,
            });
            r.advance(counted.sample.candidates);
            return Ok(st);
        }
    }

    /// Grows the room for pieces (×4, as far as a binding allows); false when it cannot.
    fn grow_pieces(&mut self) -> bool {
        let most = ((self.gpu.binding_limit() / 4) / (ENTRY_BYTES + GEOM_BYTES)) as u32;
        if self.piece_cap >= most {
            return false;
        }
        self.piece_cap = (self.piece_cap.saturating_mul(4)).min(most);
        self.layout = None;
        true
    }

    /// Draws `draw` of `r` and leaves the picture on the device (and in the texture, when a
    /// window made one): one submission, no wait. The counts returned are those of the
    /// latest earlier frame whose counters have come back.
    pub fn draw_resident(&mut self, r: &Prepared<'_>, draw: &Draw) -> Result<DrawStats> {
        let t0 = Instant::now();
        let (pw, ph) = (r.width, r.height);
        let pixels = pw as u64 * ph as u64;
        if draw.accumulate && self.running != Some((pw, ph)) {
            return Err(GpuError::Unsupported {
                what: "accumulating onto a running picture of another size".into(),
                advice: "draw the frame anew",
            });
        }
        let mut st = DrawStats::default();
        self.harvest(&mut st)?;
        let (lay, uploaded) = self.prepare(r)?;
        st.device.upload_bytes += uploaded;
        let fp = self.frame_params(r, draw, self.texture_scale);
        st.device.upload_bytes += self.write_params(&lay, &fp);
        let words = counter_words(lay.groups.len());
        let scope = Scope::push(&self.gpu);
        let d = self.gpu.device.clone();
        let mut enc = d.create_command_encoder(&Default::default());
        self.encode(&mut enc, &lay, draw, pixels, false);
        self.encode_texture(&mut enc, pw, ph);
        let total = words as u64 * 4;
        let staging = match self.spare.iter().position(|b| b.size() >= total) {
            Some(i) => self.spare.swap_remove(i),
            None => crate::pool::plain(&d, "counters read-back", total, U::MAP_READ | U::COPY_DST),
        };
        enc.copy_buffer_to_buffer(pool_ref(&self.pool, "counters"), 0, &staging, 0, total);
        self.gpu.queue.submit([enc.finish()]);
        st.device.submits += 1;
        scope.pop(&self.gpu, "drawing the frame")?;
        let state = Arc::new(AtomicU8::new(0));
        {
            let state = state.clone();
            staging.slice(0..total.next_multiple_of(4)).map_async(wgpu::MapMode::Read, move |res| {
                state.store(if res.is_ok() { 1 } else { 2 }, Ordering::SeqCst);
            });
        }
        self.inflight.push_back(Inflight { buffer: staging, state, words, base: GpuBackend::frame_base(r) });
        self.keys_dirty = true;
        self.running = Some((pw, ph));
        self.kept = (lay.bands == 1).then_some((pw, ph, r.view.level, r.layers.max(1)));
        st.sample = self.late.sample.into();
        st.plan = Some(pbvr_core::backend::DevicePlan { stats: self.late.plan, expected_total: self.late.expected });
        st.late = true;
        st.device.host_ms = ms(t0);
        st.generate_splat_ms = ms(t0);
        Ok(st)
    }

    /// Presents the running picture into the window's texture, if there is one.
    fn encode_texture(&mut self, enc: &mut wgpu::CommandEncoder, pw: u32, ph: u32) {
        let gen = self.pool.generation();
        let Some(t) = self.target.as_mut() else { return };
        if t.size != (pw, ph) {
            return;
        }
        let fresh = t.bind.as_ref().is_none_or(|(g, _)| *g != gen);
        if fresh {
            let params = pool_ref(&self.pool, "params");
            let acc = pool_ref(&self.pool, "acc");
            let bg = self.present.texture.bind_resources(
                &self.gpu.device,
                &[
                    (0, wgpu::BindingResource::Buffer(slice(params, 0, std::mem::size_of::<FrameParams>() as u64))),
                    (1, wgpu::BindingResource::Buffer(slice(acc, 0, pw as u64 * ph as u64 * 12))),
                    (2, wgpu::BindingResource::TextureView(&t.view)),
                ],
            );
            t.bind = Some((gen, bg));
        }
        let Some((_, bg)) = &t.bind else { return };
        let mut p = enc.begin_compute_pass(&Default::default());
        self.present.texture.dispatch_2d(&mut p, bg, pw.div_ceil(8), ph.div_ceil(8));
        let _ = &t.texture;
    }

    /// Resolves the kept keys of the last draw again with `r`'s colours, background and depth
    /// enhancement: the running picture becomes `weight` × that picture (a colour-only edit),
    /// read into `out` or left resident. Refused when the last draw had another size, layer
    /// count, or several bands (their keys are gone).
    pub fn resolve_again(&mut self, r: &Prepared<'_>, weight: f32, out: Option<&mut [[f32; 3]]>) -> Result<f64> {
        let t0 = Instant::now();
        if self.kept != Some((r.width, r.height, r.view.level, r.layers.max(1))) {
            return Err(GpuError::Unsupported {
                what: "resolving again after a draw of another size or in several bands".into(),
                advice: "draw the frame anew",
            });
        }
        let (pw, ph) = (r.width, r.height);
        let pixels = pw as u64 * ph as u64;
        // The tables may have changed (the colours); nothing else is drawn.
        let scope = Scope::push(&self.gpu);
        let up = self.resident.upload(&self.gpu, &mut self.pool, r);
        scope.pop(&self.gpu, "uploading the tables")?;
        up?;
        let lay = self.layout.clone().ok_or_else(|| GpuError::Unsupported {
            what: "resolving again before any draw".into(),
            advice: "draw the frame first",
        })?;
        let draw = Draw { ensembles: 0..1, weight, accumulate: false };
        let fp = self.frame_params(r, &draw, self.texture_scale);
        self.write_params(&lay, &fp);
        self.ensure(&lay, pw, ph);
        let d = self.gpu.device.clone();
        let scope = Scope::push(&self.gpu);
        let mut enc = d.create_command_encoder(&Default::default());
        enc.clear_buffer(pool_ref(&self.pool, "acc"), 0, Some(pixels * 12));
        {
            let b = self.binds.as_ref().expect("made by ensure");
            let mut p = enc.begin_compute_pass(&Default::default());
            self.resolve.again.dispatch_as(
                &mut p,
                &b.again[0],
                (pixels as u32).div_ceil(64),
                self.gpu.caps.max_workgroups_per_dim,
                self.resident.grad_off != 0,
            );
        }
        let done = match out {
            Some(out) => {
                let picture = self.read_running(&mut enc, pixels, None)?;
                self.gpu.queue.submit([enc.finish()]);
                scope.pop(&self.gpu, "resolving again")?;
                let data = map_wait(&self.gpu, &picture.0, picture.1)?;
                self.unpack(&data, out);
                Ok(())
            }
            None => {
                self.encode_texture(&mut enc, pw, ph);
                self.gpu.queue.submit([enc.finish()]);
                scope.pop(&self.gpu, "resolving again")
            }
        };
        done?;
        Ok(ms(t0))
    }
}

/// The stage times of a host draw: GPU timestamps where there are some, else the host's time.
fn fill_times(st: &mut DrawStats, t: Option<PassTimes>, host_ms: f64) {
    match t {
        Some(t) => {
            st.count_ms = t.plan + t.count + t.scan;
            st.generate_splat_ms = t.splat;
            st.resolve_ms = t.resolve;
        }
        None => st.generate_splat_ms = host_ms,
    }
}

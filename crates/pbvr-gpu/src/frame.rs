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

/// Most candidates of one dispatch group in one ensemble (u32 offsets with room to spare).
pub const GROUP_CANDIDATES: u64 = 1 << 31;

/// Base cells per group boundary (so group slices start 256-byte aligned).
const CELL_ALIGN: u32 = 64;

/// Room for pieces per group at first; it grows (×4) when a view splits into more.
const FIRST_PIECES: u32 = 1 << 14;

/// Bytes of an entry (two vec4<u32>) and of a piece's geometry (five vec4).
const ENTRY_BYTES: u64 = 32;
const GEOM_BYTES: u64 = 80;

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

/// One dispatch group of base cells and where its per-group arrays sit.
#[derive(Clone, Copy, Debug)]
struct Group {
    /// First base cell.
    start: u32,
    /// Base cells.
    len: u32,
    /// First mesh cell of its per-cell slices (a multiple of 64), and the cells they span.
    c0: u32,
    span: u32,
    /// Byte offsets and sizes of its slices.
    plan: (u64, u64),
    split: (u64, u64),
    counts: (u64, u64),
    offsets: (u64, u64),
    sums: (u64, u64),
    indirect: u64,
}

/// What a layout was made for.
#[derive(Clone, Copy, Debug, PartialEq)]
struct LayoutKey {
    base: u64,
    n_base: u32,
    n_points: u32,
    n_cells: u32,
    width: u32,
    height: u32,
    level: u32,
    layers: u32,
    cap: u32,
}

/// How a frame is cut to fit the device.
#[derive(Clone, Debug)]
struct Layout {
    key: LayoutKey,
    groups: Vec<Group>,
    /// Subpixel rows per band (a multiple of l).
    band_rows: u32,
    bands: u32,
    /// Total bytes of the per-group buffers.
    totals: [u64; 5],
    /// Bytes of one band of keys.
    keys: u64,
}

impl Layout {
    fn slots(&self) -> usize {
        1 + 2 * self.groups.len() + self.bands as usize
    }
    fn group_slot(&self, g: usize) -> u64 {
        (1 + g) as u64 * SLOT
    }
    fn scan_slot(&self, g: usize) -> u64 {
        (1 + self.groups.len() + g) as u64 * SLOT
    }
    fn band_slot(&self, b: u32) -> u64 {
        (1 + 2 * self.groups.len() + b as usize) as u64 * SLOT
    }
    fn band(&self, b: u32, height: u32, level: u32) -> BandParams {
        let y0 = b * self.band_rows;
        let y1 = (y0 + self.band_rows).min(height);
        BandParams { y0, y1, row0: y0 / level, rows: (y1 - y0) / level }
    }
}

/// Bind groups of a layout, valid while the pool's generation is.
struct Binds {
    generation: u64,
    key: LayoutKey,
    project: wgpu::BindGroup,
    start: wgpu::BindGroup,
    next: wgpu::BindGroup,
    plan: Vec<wgpu::BindGroup>,
    split_args: Vec<wgpu::BindGroup>,
    split: Vec<wgpu::BindGroup>,
    count: Vec<wgpu::BindGroup>,
    scan: Vec<ScanBinding>,
    /// Per band, per group.
    splat: Vec<Vec<wgpu::BindGroup>>,
    resolve: Vec<wgpu::BindGroup>,
    again: Vec<wgpu::BindGroup>,
    present: wgpu::BindGroup,
}

/// A window's texture that resident frames present into.
struct Target {
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    size: (u32, u32),
    bind: Option<(u64, wgpu::BindGroup)>,
}

/// A statistics read-back of a resident frame: its staging buffer and state (0 pending,
/// 1 mapped, 2 failed).
struct Inflight {
    buffer: wgpu::Buffer,
    state: Arc<AtomicU8>,
    words: usize,
    base: FrameBase,
}

/// A picture read-back that does not wait ([`GpuBackend::request_resident`]): its staging
/// buffer, bytes, scale and map state (0 pending, 1 mapped, 2 failed).
struct PictureRead {
    staging: wgpu::Buffer,
    bytes: u64,
    scale: f32,
    state: Arc<AtomicU8>,
}

/// What a frame's counters are read against.
#[derive(Clone, Copy, Debug)]
struct FrameBase {
    cells_total: u64,
    skipped: u64,
}

/// What a frame's counters said.
#[derive(Clone, Copy, Debug, Default)]
struct Counted {
    sample: SampleCounts,
    plan: PrepareStats,
    expected: f64,
    overflow: u32,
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

    /// The cut of a frame of `r` into dispatch groups and bands.
    fn layout(&self, r: &Prepared<'_>) -> Result<Layout> {
        let limit = self.gpu.binding_limit();
        let v = &r.view;
        let res = &self.resident;
        let key_bytes = self.gpu.caps.tier.key_bytes() * r.layers.max(1) as u64;
        let row_bytes = v.width as u64 * key_bytes * v.level as u64;
        if row_bytes > limit {
            return Err(GpuError::TooLarge {
                what: format!("one pixel row of subpixels ({} x {} keys x {} layers)", v.width, v.level, r.layers),
                needed: bytes(row_bytes),
                limit: "max_storage_buffer_binding_size",
                available: bytes(limit),
                factor: row_bytes as f64 / limit as f64,
                advice: "lower the image width, the subpixel level or the layers",
            });
        }
        let pixel_rows = (limit / row_bytes).min((v.height / v.level) as u64) as u32;
        let band_rows = pixel_rows.max(1) * v.level;
        let bands = v.height.div_ceil(band_rows);
        // Pieces take a quarter of a binding at most; entries the rest.
        let cap = self.piece_cap.min(((limit / 4) / (ENTRY_BYTES + GEOM_BYTES)) as u32).max(64);
        let most = ((limit - cap as u64 * (ENTRY_BYTES + GEOM_BYTES)) / ENTRY_BYTES) as u32;
        let max_cells = (most / CELL_ALIGN * CELL_ALIGN).max(CELL_ALIGN);
        let n = res.n_base;
        let (paper, cells): (Option<&pbvr_core::backend::Plan>, &[u32]) = match r.cache.view_free() {
            ViewFree::Paper { plan, .. } => (Some(plan), &plan.cells),
            ViewFree::Physical { cells, .. } => (None, cells),
        };
        // Mesh cells a group's per-cell slices may span (16 bytes a cell for the tetrahedra).
        let max_span = (limit / 16) as u32;
        let first_cell = |i: u32| cells.get(i as usize).map_or(0, |&c| c / 64 * 64);
        let mut spans = Vec::new();
        let (mut start, mut cands) = (0u32, 0u64);
        for i in 0..n {
            let most = paper.map_or(0, |p| p.expected[i as usize] as u64 + 1);
            let span = cells[i as usize] - first_cell(start) + 1;
            let full = i - start >= max_cells || cands + most > GROUP_CANDIDATES || span > max_span;
            if full && i > start {
                spans.push((start, i - start));
                start = i;
                cands = 0;
            }
            cands += most;
        }
        if n > start || spans.is_empty() {
            spans.push((start, n - start));
        }
        let align = |x: u64| x.next_multiple_of(256);
        let mut totals = [0u64; 5];
        let mut groups = Vec::with_capacity(spans.len());
        for (g, &(start, len)) in spans.iter().enumerate() {
            let entries = (len + cap) as u64;
            let take = |t: &mut u64, size: u64| {
                let at = *t;
                *t += align(size);
                (at, size)
            };
            let c0 = first_cell(start);
            let span = if len == 0 { 1 } else { cells[(start + len - 1) as usize] - c0 + 1 };
            groups.push(Group {
                start,
                len,
                c0,
                span,
                plan: take(&mut totals[0], entries * ENTRY_BYTES + cap as u64 * GEOM_BYTES),
                split: take(&mut totals[1], len as u64 * 4),
                counts: take(&mut totals[2], entries * 4),
                offsets: take(&mut totals[3], (entries + 1) * 4),
                sums: take(&mut totals[4], entries.div_ceil(BLOCK as u64) * 4 + 4),
                indirect: g as u64 * 256,
            });
        }
        let key = LayoutKey {
            base: r.cache.id(),
            n_base: n,
            n_points: res.n_points,
            n_cells: res.n_cells,
            width: v.width,
            height: v.height,
            level: v.level,
            layers: r.layers.max(1),
            cap,
        };
        let keys = band_rows as u64 * v.width as u64 * key_bytes;
        Ok(Layout { key, groups, band_rows, bands, totals, keys })
    }

    /// Makes the buffers of `lay` and the bind groups against them (when stale).
    fn ensure(&mut self, lay: &Layout, pw: u32, ph: u32) {
        let d = &self.gpu.device;
        let s = U::STORAGE | U::COPY_DST | U::COPY_SRC;
        let res = &self.resident;
        let pool = &mut self.pool;
        pool.get(d, "params", lay.slots() as u64 * SLOT, U::UNIFORM | U::STORAGE | U::COPY_DST);
        pool.get(d, "hpoints", res.n_points as u64 * 16, s);
        pool.get(d, "plan", lay.totals[0], s);
        pool.get(d, "split", lay.totals[1], s);
        pool.get(d, "counts", lay.totals[2], s);
        pool.get(d, "offsets", lay.totals[3], s);
        pool.get(d, "block sums", lay.totals[4], s);
        pool.get(d, "indirect", lay.groups.len() as u64 * 256, s | U::INDIRECT);
        pool.get(d, "counters", counter_words(lay.groups.len()) as u64 * 4, s);
        pool.get(d, "keys", lay.keys, s);
        pool.get(d, "acc", pw as u64 * ph as u64 * 12, s);
        pool.get(d, "acc backup", pw as u64 * ph as u64 * 12, s);
        pool.get(d, "rgba", pw as u64 * ph as u64 * 4, s);
        let gen = pool.generation();
        if self.binds.as_ref().is_some_and(|b| b.generation == gen && b.key == lay.key) {
            return;
        }
        let pool: &Pool = pool;
        let buf = |n: &'static str| pool_ref(pool, n);
        let whole = |n: &'static str| buf(n).as_entire_buffer_binding();
        let fp = slice(buf("params"), 0, std::mem::size_of::<FrameParams>() as u64);
        let gp = |g: usize| slice(buf("params"), lay.group_slot(g), 32);
        let sp = |g: usize| slice(buf("params"), lay.scan_slot(g), std::mem::size_of::<ScanParams>() as u64);
        let bp = |b: u32| slice(buf("params"), lay.band_slot(b), 16);
        let counters = whole("counters");
        let part = |n: &'static str, (off, size): (u64, u64)| slice(buf(n), off, size);
        let base = |_: &Group| whole("base");
        let tets = |g: &Group| slice(buf("tets"), g.c0 as u64 * 16, g.span as u64 * 16);
        let info = |g: &Group| slice(buf("cellinfo"), g.c0 as u64 * 8, g.span as u64 * 8);
        let cell_scalars = res.cell_scalars;
        let scalars = |g: &Group| match cell_scalars {
            true => slice(buf("scalars"), g.c0 as u64 * 4, g.span as u64 * 4),
            false => whole("scalars"),
        };
        let p = &self.project;
        let project =
            p.project.bind(d, &[(0, fp.clone()), (1, whole("points")), (2, whole("hpoints")), (3, counters.clone())]);
        let start = p.start.bind(d, &[(0, fp.clone()), (3, counters.clone())]);
        let next = p.next.bind(d, &[(3, counters.clone())]);
        let mut b = Binds {
            generation: gen,
            key: lay.key,
            project,
            start,
            next,
            plan: Vec::new(),
            split_args: Vec::new(),
            split: Vec::new(),
            count: Vec::new(),
            scan: Vec::new(),
            splat: Vec::new(),
            resolve: Vec::new(),
            again: Vec::new(),
            present: self.present.rgba.bind(d, &[(0, fp.clone()), (1, whole("acc")), (2, whole("rgba"))]),
        };
        for (gi, g) in lay.groups.iter().enumerate() {
            b.plan.push(self.plan.plan.bind(
                d,
                &[
                    (0, fp.clone()),
                    (1, gp(gi)),
                    (2, base(g)),
                    (3, tets(g)),
                    (4, info(g)),
                    (5, whole("hpoints")),
                    (6, part("plan", g.plan)),
                    (7, part("split", g.split)),
                    (8, counters.clone()),
                ],
            ));
            b.split_args.push(
                self.plan
                    .split_args
                    .bind(d, &[(1, gp(gi)), (8, counters.clone()), (9, slice(buf("indirect"), g.indirect, 32))]),
            );
            b.split.push(self.split.split.bind(
                d,
                &[
                    (0, fp.clone()),
                    (1, gp(gi)),
                    (2, base(g)),
                    (3, tets(g)),
                    (4, info(g)),
                    (5, whole("points")),
                    (6, scalars(g)),
                    (7, part("plan", g.plan)),
                    (8, part("split", g.split)),
                    (9, counters.clone()),
                ],
            ));
            b.count.push(self.count.count.bind(
                d,
                &[
                    (0, fp.clone()),
                    (1, gp(gi)),
                    (2, part("plan", g.plan)),
                    (3, part("counts", g.counts)),
                    (4, counters.clone()),
                ],
            ));
            b.scan.push(self.scan.bind(
                d,
                sp(gi),
                part("counts", g.counts),
                part("block sums", g.sums),
                part("offsets", g.offsets),
                slice(buf("indirect"), g.indirect, 16),
                counters.clone(),
            ));
        }
        let splat = match (lay.key.layers > 1, &self.splat.layered) {
            (true, Some(k)) => k,
            _ => &self.splat.one,
        };
        for band in 0..lay.bands {
            let bpar = lay.band(band, lay.key.height, lay.key.level);
            let kb = (bpar.y1 - bpar.y0) as u64
                * lay.key.width as u64
                * self.gpu.caps.tier.key_bytes()
                * lay.key.layers as u64;
            let keys = slice(buf("keys"), 0, kb);
            b.splat.push(
                lay.groups
                    .iter()
                    .enumerate()
                    .map(|(gi, g)| {
                        splat.bind(
                            d,
                            &[
                                (0, fp.clone()),
                                (1, gp(gi)),
                                (2, bp(band)),
                                (3, whole("tables")),
                                (4, part("offsets", g.offsets)),
                                (5, part("plan", g.plan)),
                                (6, tets(g)),
                                (7, scalars(g)),
                                (8, whole("hpoints")),
                                (9, counters.clone()),
                                (10, keys.clone()),
                            ],
                        )
                    })
                    .collect(),
            );
            let rb = |k: &Kernel| {
                k.bind(
                    d,
                    &[
                        (0, fp.clone()),
                        (1, bp(band)),
                        (2, whole("tables")),
                        (3, keys.clone()),
                        (4, slice(buf("acc"), 0, pw as u64 * ph as u64 * 12)),
                        (5, counters.clone()),
                    ],
                )
            };
            b.resolve.push(rb(&self.resolve.resolve));
            b.again.push(rb(&self.resolve.again));
        }
        self.binds = Some(b);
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
        let mut statics = vec![0u8; (lay.slots() - 1) * SLOT as usize];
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
            let at = (lay.group_slot(gi) - SLOT) as usize;
            statics[at..at + 32].copy_from_slice(bytemuck::bytes_of(&gp));
            let sp = ScanParams::new(g.len + lay.key.cap, PER_GROUP, max_dim, gi as u32);
            let at = (lay.scan_slot(gi) - SLOT) as usize;
            statics[at..at + std::mem::size_of::<ScanParams>()].copy_from_slice(bytemuck::bytes_of(&sp));
        }
        for b in 0..lay.bands {
            let bp = lay.band(b, lay.key.height, lay.key.level);
            let at = (lay.band_slot(b) - SLOT) as usize;
            statics[at..at + 16].copy_from_slice(bytemuck::bytes_of(&bp));
        }
        let params = pool_ref(&self.pool, "params");
        let q = &self.gpu.queue;
        let mut written = std::mem::size_of::<FrameParams>() as u64;
        q.write_buffer(params, 0, bytemuck::bytes_of(fp));
        if statics != self.statics {
            q.write_buffer(params, SLOT, &statics);
            written += statics.len() as u64;
            self.statics = statics;
        }
        written
    }

    /// Records the frame: the view's plan, then every ensemble (counts, scan, per band splat
    /// and resolve), into the running picture.
    fn encode(&mut self, enc: &mut wgpu::CommandEncoder, lay: &Layout, draw: &Draw, pixels: u64, restore: bool) {
        let max_dim = self.gpu.caps.max_workgroups_per_dim;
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
                self.split.split.dispatch_indirect(p, &b.split[gi], buf("indirect"), g.indirect + 16);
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
                        splat.dispatch_indirect(p, &b.splat[band as usize][gi], buf("indirect"), g.indirect);
                    }
                });
                let rows = lay.band(band, lay.key.height, lay.key.level).rows;
                pass(enc, PassKind::Resolve, "resolve", &mut |p| {
                    self.resolve.resolve.dispatch(p, &b.resolve[band as usize], (pw * rows).div_ceil(64), max_dim);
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

    /// Whether layout `l` is the one for `r` (cheap: before recomputing the groups).
    fn layout_fits(&self, l: &Layout, r: &Prepared<'_>) -> bool {
        let (v, res, k) = (&r.view, &self.resident, &l.key);
        (k.base, k.n_base, k.n_points, k.n_cells) == (r.cache.id(), res.n_base, res.n_points, res.n_cells)
            && (k.width, k.height, k.level, k.layers) == (v.width, v.height, v.level, r.layers.max(1))
    }

    /// What the frame of `r` counts against (for reading its counters).
    fn frame_base(r: &Prepared<'_>) -> FrameBase {
        let skipped = match r.cache.view_free() {
            ViewFree::Paper { plan, .. } => plan.stats.cells_skipped,
            ViewFree::Physical { skipped, .. } => skipped,
        };
        FrameBase { cells_total: r.cache.cells_total(), skipped }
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
            let picture_bytes = if self.exact { pixels * 12 } else { pixels * 4 };
            if !self.exact {
                let binds = self.binds.as_ref().expect("made by prepare");
                let mut p = enc.begin_compute_pass(&Default::default());
                self.present.rgba.dispatch(
                    &mut p,
                    &binds.present,
                    pixels.div_ceil(64) as u32,
                    self.gpu.caps.max_workgroups_per_dim,
                );
            }
            let stamps = self.timer.as_ref().and_then(|t| t.finish(&mut enc)).map(|(b, n)| (b.clone(), n));
            let stamp_bytes = stamps.as_ref().map_or(0, |s| s.1);
            let total = picture_bytes + words as u64 * 4 + stamp_bytes;
            let staging = self.pool.get(&d, "staging", total, U::MAP_READ | U::COPY_DST).clone();
            let src = if self.exact { "acc" } else { "rgba" };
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
            let picture = &data[..picture_bytes as usize];
            if self.exact {
                let px: &[f32] = bytemuck::cast_slice(picture);
                for (o, p) in out.iter_mut().zip(px.chunks_exact(3)) {
                    *o = [p[0], p[1], p[2]];
                }
            } else {
                for (o, p) in out.iter_mut().zip(picture.chunks_exact(4)) {
                    *o = [p[0] as f32 / 255.0, p[1] as f32 / 255.0, p[2] as f32 / 255.0];
                }
            }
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

    /// Resident frames submitted whose counters have not come back yet (the device is still
    /// drawing them): a host that must not wait (the browser) draws the next one when this
    /// is low, so that the queue never runs ahead of the device.
    pub fn frames_in_flight(&mut self) -> usize {
        let _ = self.gpu.device.poll(wgpu::PollType::Poll);
        self.inflight.iter().filter(|f| f.state.load(Ordering::SeqCst) == 0).count()
    }

    /// Takes the counters of resident frames that have come back (without waiting, unless
    /// too many are in flight), and reports their overflows.
    fn harvest(&mut self, st: &mut DrawStats) -> Result<()> {
        let _ = self.gpu.device.poll(wgpu::PollType::Poll);
        if self.inflight.len() >= IN_FLIGHT {
            self.gpu.wait("reading a frame's counters back")?;
            st.device.host_waits += 1;
        }
        while let Some(f) = self.inflight.front() {
            match f.state.load(Ordering::SeqCst) {
                0 => break,
                1 => {
                    let f = self.inflight.pop_front().expect("front exists");
                    let bytes = f.words as u64 * 4;
                    let data = f
                        .buffer
                        .slice(0..bytes)
                        .get_mapped_range()
                        .map_err(|e| GpuError::Readback { what: "a frame's counters", message: format!("{e:?}") })?
                        .to_vec();
                    f.buffer.unmap();
                    self.spare.push(f.buffer);
                    st.device.readback_bytes += bytes;
                    let counted = counters_at(&data, 0, f.words, f.base);
                    if counted.overflow & OVER_PIECES != 0 {
                        // Some pieces of that frame were not drawn: the next frames get room.
                        self.grow_pieces();
                    } else {
                        overflow_error(counted.overflow, self.piece_cap)?;
                    }
                    self.late = counted;
                }
                _ => {
                    self.inflight.pop_front();
                    return Err(GpuError::Readback { what: "a frame's counters", message: "mapping failed".into() });
                }
            }
        }
        Ok(())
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
            self.resolve.again.dispatch(
                &mut p,
                &b.again[0],
                (pixels as u32).div_ceil(64),
                self.gpu.caps.max_workgroups_per_dim,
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

    /// Copies the running picture (as presented: RGBA, or f32 when exact; times `scale` when
    /// given) into a staging buffer; returns it and its bytes.
    fn read_running(
        &mut self,
        enc: &mut wgpu::CommandEncoder,
        pixels: u64,
        scale: Option<f32>,
    ) -> Result<(wgpu::Buffer, u64)> {
        let d = self.gpu.device.clone();
        if let Some(s) = scale {
            // Only the present pass reads `scale`: write it into the frame's uniform.
            let at = std::mem::offset_of!(FrameParams, scale) as u64;
            self.gpu.queue.write_buffer(pool_ref(&self.pool, "params"), at, bytemuck::bytes_of(&s));
        }
        let bytes = if self.exact { pixels * 12 } else { pixels * 4 };
        let staging = self.pool.get(&d, "staging", bytes, U::MAP_READ | U::COPY_DST).clone();
        if self.exact {
            enc.copy_buffer_to_buffer(pool_ref(&self.pool, "acc"), 0, &staging, 0, bytes);
        } else {
            let b = self.binds.as_ref().ok_or_else(|| GpuError::Unsupported {
                what: "reading a picture before any draw".into(),
                advice: "draw the frame first",
            })?;
            let mut p = enc.begin_compute_pass(&Default::default());
            self.present.rgba.dispatch(
                &mut p,
                &b.present,
                pixels.div_ceil(64) as u32,
                self.gpu.caps.max_workgroups_per_dim,
            );
            drop(p);
            enc.copy_buffer_to_buffer(pool_ref(&self.pool, "rgba"), 0, &staging, 0, bytes);
        }
        Ok((staging, bytes))
    }

    fn unpack(&self, data: &[u8], out: &mut [[f32; 3]]) {
        if self.exact {
            let px: &[f32] = bytemuck::cast_slice(data);
            for (o, p) in out.iter_mut().zip(px.chunks_exact(3)) {
                *o = [p[0], p[1], p[2]];
            }
        } else {
            for (o, p) in out.iter_mut().zip(data.chunks_exact(4)) {
                *o = [p[0] as f32 / 255.0, p[1] as f32 / 255.0, p[2] as f32 / 255.0];
            }
        }
    }

    /// Reads the running picture of the last draw, times `scale`, into `out` (W × H).
    pub fn read_resident(&mut self, scale: f32, out: &mut [[f32; 3]]) -> Result<()> {
        let (staging, bytes) = self.start_read(scale, out.len())?;
        let data = map_wait(&self.gpu, &staging, bytes)?;
        self.finish_read(&data, scale, out);
        Ok(())
    }

    /// Starts reading the running picture of the last draw, times `scale`, without waiting
    /// (the browser, where nothing may block on the device); [`GpuBackend::poll_resident`]
    /// gives it once the device has copied it. Refused while a read is on its way (its
    /// staging buffer is being mapped).
    pub fn request_resident(&mut self, scale: f32) -> Result<()> {
        if self.reading.is_some() {
            return Err(GpuError::Unsupported {
                what: "a second picture read-back while one is on its way".into(),
                advice: "poll the first (poll_resident) until it has come",
            });
        }
        let pixels = self.running.map_or(0, |(w, h)| w as usize * h as usize);
        let (staging, bytes) = self.start_read(scale, pixels)?;
        let state = Arc::new(AtomicU8::new(0));
        {
            let state = state.clone();
            staging.slice(0..bytes.next_multiple_of(4).max(4)).map_async(wgpu::MapMode::Read, move |res| {
                state.store(if res.is_ok() { 1 } else { 2 }, Ordering::SeqCst);
            });
        }
        self.reading = Some(PictureRead { staging, bytes, scale, state });
        Ok(())
    }

    /// The picture [`GpuBackend::request_resident`] asked for, into `out` (the running
    /// picture's W × H) once it has come back: true then, false while it is on its way.
    pub fn poll_resident(&mut self, out: &mut [[f32; 3]]) -> Result<bool> {
        let _ = self.gpu.device.poll(wgpu::PollType::Poll);
        self.gpu.check_lost()?;
        let Some(r) = &self.reading else {
            return Err(GpuError::Unsupported {
                what: "polling a picture never asked for".into(),
                advice: "request it first",
            });
        };
        match r.state.load(Ordering::SeqCst) {
            0 => Ok(false),
            1 => {
                let r = self.reading.take().expect("checked above");
                let size = r.bytes.next_multiple_of(4).max(4);
                let mut data = r
                    .staging
                    .slice(0..size)
                    .get_mapped_range()
                    .map_err(|e| GpuError::Readback { what: "the picture", message: format!("{e:?}") })?
                    .to_vec();
                r.staging.unmap();
                data.truncate(r.bytes as usize);
                let pixels = data.len() / if self.exact { 12 } else { 4 };
                if out.len() != pixels {
                    return Err(GpuError::Unsupported {
                        what: format!("a {pixels}-pixel picture read into {} pixels", out.len()),
                        advice: "pass a picture of the last frame's size",
                    });
                }
                self.finish_read(&data, r.scale, out);
                Ok(true)
            }
            _ => {
                self.reading = None;
                Err(GpuError::Readback { what: "the picture", message: "mapping the read-back failed".into() })
            }
        }
    }

    /// Checks `pixels` against the running picture and copies it (times `scale`, or exact)
    /// into a staging buffer: one submission. The staging buffer and its bytes.
    fn start_read(&mut self, scale: f32, pixels: usize) -> Result<(wgpu::Buffer, u64)> {
        let Some((pw, ph)) = self.running else {
            return Err(GpuError::Unsupported {
                what: "reading a picture before any draw".into(),
                advice: "draw first",
            });
        };
        let running = pw as u64 * ph as u64;
        if pixels as u64 != running {
            return Err(GpuError::Unsupported {
                what: format!("reading the {pw}x{ph} running picture into {pixels} pixels"),
                advice: "pass a picture of the last frame's size",
            });
        }
        let d = self.gpu.device.clone();
        let scope = Scope::push(&self.gpu);
        let mut enc = d.create_command_encoder(&Default::default());
        let read = self.read_running(&mut enc, running, Some(if self.exact { 1.0 } else { scale }))?;
        self.gpu.queue.submit([enc.finish()]);
        scope.pop(&self.gpu, "reading the picture")?;
        Ok(read)
    }

    /// A read-back's bytes into `out`, times `scale` where the read was exact.
    fn finish_read(&self, data: &[u8], scale: f32, out: &mut [[f32; 3]]) {
        self.unpack(data, out);
        if self.exact && scale != 1.0 {
            for p in out.iter_mut() {
                *p = p.map(|c| c * scale);
            }
        }
    }
}

impl GpuBackend {
    /// Submits `enc`, closes `scope` (naming `during`) and waits for the first `total` bytes of
    /// `staging`: a frame's one submission and one wait, counted in `st`, the wait's time added
    /// to `wait_ms`.
    #[allow(clippy::too_many_arguments)]
    fn submit_and_wait(
        &self,
        enc: wgpu::CommandEncoder,
        scope: Scope,
        staging: &wgpu::Buffer,
        total: u64,
        during: &'static str,
        st: &mut DrawStats,
        wait_ms: &mut f64,
    ) -> Result<Vec<u8>> {
        self.gpu.queue.submit([enc.finish()]);
        st.device.submits += 1;
        scope.pop(&self.gpu, during)?;
        let tw = Instant::now();
        let data = map_wait(&self.gpu, staging, total)?;
        *wait_ms += ms(tw);
        st.device.host_waits += 1;
        st.device.readback_bytes += total;
        Ok(data)
    }

    /// Splats ensemble `ensemble` of `r` and reads its subpixel keys back in the CPU's form
    /// (`pbvr_kernels::key::pack64`, `EMPTY64` where empty) into `keys` (the view's W·l × H·l,
    /// row-major): for a distributed renderer that composites the keys of every rank on the
    /// host (`pbvr render --mpi --backend gpu`). One submission and one wait. Needs the key64
    /// tier, one layer and a subpixel buffer in one band.
    pub fn splat_keys(&mut self, r: &Prepared<'_>, ensemble: u32, keys: &mut [u64]) -> Result<DrawStats> {
        let t0 = Instant::now();
        if self.gpu.caps.tier != Tier::Key64 || r.layers.max(1) != 1 {
            return Err(GpuError::Unsupported {
                what: format!(
                    "reading keys back for compositing from the {:?} tier with {} layer(s)",
                    self.gpu.caps.tier,
                    r.layers.max(1)
                ),
                advice:
                    "composite on the CPU backend (--backend cpu) for layered scenes or devices without 64-bit atomics",
            });
        }
        let subpixels = r.view.width as u64 * r.view.height as u64;
        if keys.len() as u64 != subpixels {
            return Err(GpuError::Unsupported {
                what: format!("{} keys for a {}x{} subpixel buffer", keys.len(), r.view.width, r.view.height),
                advice: "pass the view's subpixel buffer",
            });
        }
        let draw = Draw { ensembles: ensemble..ensemble + 1, weight: 1.0, accumulate: false };
        let pixels = r.width as u64 * r.height as u64;
        let base = GpuBackend::frame_base(r);
        let mut st = DrawStats::default();
        let mut wait_ms = 0.0;
        loop {
            let (lay, uploaded) = self.prepare(r)?;
            if lay.bands != 1 {
                return Err(GpuError::TooLarge {
                    what: "the subpixel keys of one frame for compositing".into(),
                    needed: bytes(subpixels * 8),
                    limit: "max_storage_buffer_binding_size",
                    available: bytes(self.gpu.binding_limit()),
                    factor: (subpixels * 8) as f64 / self.gpu.binding_limit() as f64,
                    advice: "lower the image size or the subpixel level",
                });
            }
            st.device.upload_bytes += uploaded;
            let fp = self.frame_params(r, &draw, 1.0);
            st.device.upload_bytes += self.write_params(&lay, &fp);
            let words = counter_words(lay.groups.len());
            let key_bytes = subpixels * 8;
            let total = key_bytes + words as u64 * 4;
            let d = self.gpu.device.clone();
            let scope = Scope::push(&self.gpu);
            let mut enc = d.create_command_encoder(&Default::default());
            // The frame's last ensemble leaves its keys in place (the resolve clears the others').
            self.encode(&mut enc, &lay, &draw, pixels, false);
            let staging = self.pool.get(&d, "staging", total, U::MAP_READ | U::COPY_DST).clone();
            enc.copy_buffer_to_buffer(pool_ref(&self.pool, "keys"), 0, &staging, 0, key_bytes);
            enc.copy_buffer_to_buffer(pool_ref(&self.pool, "counters"), 0, &staging, key_bytes, words as u64 * 4);
            let data =
                self.submit_and_wait(enc, scope, &staging, total, "splatting the frame's keys", &mut st, &mut wait_ms)?;
            self.keys_dirty = true;
            self.running = Some((r.width, r.height));
            self.kept = None;
            let counted = counters_at(&data, key_bytes as usize, words, base);
            if counted.overflow & OVER_PIECES != 0 && self.grow_pieces() {
                continue;
            }
            overflow_error(counted.overflow, self.piece_cap)?;
            // The device stores the complement of the key (0 = empty, nearest = largest).
            let stored: Vec<u64> = bytemuck::pod_collect_to_vec(&data[..key_bytes as usize]);
            for (k, w) in keys.iter_mut().zip(stored) {
                *k = !w;
            }
            st.sample = counted.sample.into();
            st.plan = Some(pbvr_core::backend::DevicePlan { stats: counted.plan, expected_total: counted.expected });
            st.generate_splat_ms = ms(t0) - wait_ms;
            st.device.host_ms = ms(t0) - wait_ms;
            st.device.wait_ms = wait_ms;
            return Ok(st);
        }
    }
}

/// Maps `staging` and waits for it (the frame's one wait); returns its first `len` bytes.
fn map_wait(gpu: &Gpu, staging: &wgpu::Buffer, len: u64) -> Result<Vec<u8>> {
    let size = len.next_multiple_of(4).max(4);
    let (tx, rx) = std::sync::mpsc::channel();
    staging.slice(0..size).map_async(wgpu::MapMode::Read, move |r| {
        let _ = tx.send(r);
    });
    gpu.wait("drawing the frame")?;
    match rx.try_recv() {
        Ok(Ok(())) => {}
        Ok(Err(e)) => return Err(GpuError::Readback { what: "the frame", message: e.to_string() }),
        Err(_) => return Err(GpuError::Readback { what: "the frame", message: "the map callback did not run".into() }),
    }
    let view = staging
        .slice(0..size)
        .get_mapped_range()
        .map_err(|e| GpuError::Readback { what: "the frame", message: format!("{e:?}") })?;
    let mut out = view.to_vec();
    drop(view);
    staging.unmap();
    out.truncate(len as usize);
    Ok(out)
}

/// The `words` counters at byte `at` of a read-back, as statistics.
fn counters_at(data: &[u8], at: usize, words: usize, base: FrameBase) -> Counted {
    let w: Vec<u32> = bytemuck::pod_collect_to_vec(&data[at..at + words * 4]);
    read_counters(&w, base)
}

/// A frame's counters as statistics.
fn read_counters(w: &[u32], base: FrameBase) -> Counted {
    let w64 = |i: usize| w[i] as u64 | (w[i + 1] as u64) << 32;
    let plan = PrepareStats {
        cells_total: base.cells_total,
        cells_sampled: w[C_SAMPLED] as u64,
        cells_skipped: base.skipped + w[C_SKIPPED] as u64,
        cells_culled: w[C_CULLED] as u64,
        cells_near_clipped: w[C_NEAR] as u64,
        cells_split: w[C_SPLIT] as u64,
        pieces: w[C_PIECES] as u64,
        ..Default::default()
    };
    Counted {
        sample: SampleCounts { candidates: w64(C_CAND), accepted: w64(C_ACC), drawn: w64(C_DRAWN) },
        plan,
        expected: w64(C_EXP_FLOOR) as f64 + w64(C_EXP_FRAC) as f64 / 65536.0,
        overflow: w[C_OVERFLOW],
    }
}

/// The error an overflow left in a frame's counters, if any.
fn overflow_error(bits: u32, cap: u32) -> Result<()> {
    if bits & OVER_CELL != 0 {
        return Err(GpuError::Core(pbvr_core::Error::Refused(
            "a cell would need more candidates than one hash stream holds (2^32 - 1); the camera is too close \
             or the opacity too high for this subpixel level"
                .into(),
        )));
    }
    if bits & OVER_CANDIDATES != 0 {
        return Err(GpuError::Unsupported {
            what: "a dispatch group needing 2^31 candidates or more in one ensemble".into(),
            advice: "lower p_max, the subpixel level or the opacity, or use --backend cpu",
        });
    }
    if bits & OVER_PIECES != 0 {
        return Err(GpuError::Unsupported {
            what: format!("a view whose frustum split makes more than {cap} pieces in one dispatch group"),
            advice: "use --backend cpu for this view",
        });
    }
    Ok(())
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

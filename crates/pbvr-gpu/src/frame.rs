//! The GPU frame driver: a prepared frame (`pbvr_core::backend::Prepared`:
//! view, plan, scalars, tables) uploaded once (the plan keyed by its id, the
//! projected points by the view) and drawn per ensemble by the passes —
//! counts, prefix sum, splat, resolve — into a picture that stays on the device
//! until it is read back.
//!
//! Chunking (device limits, docs/gpu.md): the plan is split into dispatch
//! groups whose candidates fit u32 offsets (< 2³¹) and whose per-cell arrays fit
//! one storage binding; the subpixel buffer is split into bands of subpixel rows
//! (whole pixel rows) that fit one binding, each band splatting every group
//! and keeping only its rows. A frame whose single pixel row or point array
//! exceeds a binding fails with [`GpuError::TooLarge`].

use crate::device_caps::{Gpu, GpuOptions, Scope, Tier};
use crate::error::{bytes, GpuError, Result};
use crate::passes::count::{CountParams, CountPass};
use crate::passes::resolve::{ResolveParams, ResolvePass};
use crate::passes::scan::{ScanBinding, ScanParams, ScanPass};
use crate::passes::splat::{SplatInputs, SplatParams, SplatPass, PER_GROUP};
use crate::passes::SLOT;
use crate::pool::Pool;
use crate::timing::{PassKind, PassTimes, Timer};
use glam::DVec3;
use pbvr_core::backend::{Prepared, SampleStats, Scalars};
use pbvr_core::{Mode, Picture};
use pbvr_kernels::count::Expected;
use pbvr_kernels::key::DepthRange;
use pbvr_kernels::lut::TABLE_SIZE;
use std::time::Instant;
use wgpu::BufferUsages as U;

/// Most candidates of one dispatch group (u32 offsets with room to spare).
pub const GROUP_CANDIDATES: u64 = 1 << 31;

/// Plan cells per group boundary (so group slices start 256-byte aligned).
const CELL_ALIGN: usize = 64;

/// What a GPU frame did, beside the particle counts.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct GpuStats {
    /// Particle counts, all ensembles drawn.
    pub sample: SampleCounts,
    /// Milliseconds on the host: upload (points, plan, tables).
    pub upload_ms: f64,
    /// Milliseconds on the host: encode, submit and wait for the passes, read-back included.
    pub draw_ms: f64,
    /// Milliseconds on the host of the read-back (the wait for the last passes included).
    pub readback_ms: f64,
    /// GPU time per pass kind in ms (summed over ensembles), when the device has timestamps.
    pub gpu_ms: Option<PassTimes>,
    /// Dispatch groups of the plan.
    pub groups: u32,
    /// Bands of the subpixel buffer.
    pub bands: u32,
    /// Key tier used.
    pub tier: Option<Tier>,
    /// Device bytes held by the buffer pool.
    pub device_bytes: u64,
}

/// Candidates, accepted and drawn particles.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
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
        SampleStats { candidates: c.candidates, accepted: c.accepted, drawn: c.drawn, culled: 0, off_screen: 0 }
    }
}

/// One dispatch group of plan cells.
#[derive(Clone, Copy, Debug)]
struct Group {
    start: usize,
    len: usize,
}

/// How a frame is cut to fit the device.
#[derive(Clone, Debug)]
struct Layout {
    groups: Vec<Group>,
    /// Subpixel rows per band (a multiple of l).
    band_rows: u32,
    bands: u32,
    /// Per-group stride in the counts/offsets buffers, words.
    stride: u64,
}

/// What the device's plan buffers hold: the plan's id and the mesh and scalars it indexes.
#[derive(Clone, Debug, PartialEq)]
struct PlanKey {
    id: u64,
    ptrs: [usize; 2],
    len: usize,
}

#[derive(Clone, Debug, PartialEq)]
struct ViewKey {
    ptr: usize,
    len: usize,
    m: [u64; 16],
    level: u32,
}

/// The GPU backend: an open device, its compiled passes, and buffers reused across frames.
pub struct GpuBackend {
    /// The device.
    pub gpu: Gpu,
    count: CountPass,
    scan: ScanPass,
    splat: SplatPass,
    resolve: ResolvePass,
    pool: Pool,
    plan_key: Option<PlanKey>,
    view_key: Option<ViewKey>,
    z_far: f32,
    timer: Option<Timer>,
    /// (width, height, level, bands) of the last draw: its keys are still on the device.
    last: Option<(u32, u32, u32, u32)>,
    /// What the last draw did (set by the `Backend` implementation).
    pub last_stats: Option<GpuStats>,
}

impl GpuBackend {
    /// Opens the device and compiles the passes (a shader the device rejects is an error).
    pub fn new(options: GpuOptions) -> Result<GpuBackend> {
        GpuBackend::on(Gpu::new(options)?)
    }

    /// The backend on a device opened elsewhere (a window that shares it: [`Gpu::from_device`]);
    /// compiles the passes.
    pub fn on(gpu: Gpu) -> Result<GpuBackend> {
        let (count, scan, splat, resolve) = gpu.scoped("compiling the passes", || {
            let d = &gpu.device;
            Ok((CountPass::new(d), ScanPass::new(d), SplatPass::new(d, gpu.caps.tier), ResolvePass::new(d)))
        })?;
        let timer = gpu.caps.timestamps.then(|| Timer::new(&gpu));
        Ok(GpuBackend {
            gpu,
            count,
            scan,
            splat,
            resolve,
            pool: Pool::default(),
            plan_key: None,
            view_key: None,
            z_far: 0.0,
            timer,
            last: None,
            last_stats: None,
        })
    }

    fn layout(&self, r: &Prepared<'_>) -> Result<Layout> {
        let limit = self.gpu.binding_limit();
        let v = &r.view;
        let key = self.gpu.caps.tier.key_bytes();
        let row_bytes = v.width as u64 * key * v.level as u64;
        if row_bytes > limit {
            return Err(GpuError::TooLarge {
                what: format!("one pixel row of subpixels ({} x {} keys)", v.width, v.level),
                needed: bytes(row_bytes),
                limit: "max_storage_buffer_binding_size",
                available: bytes(limit),
                factor: row_bytes as f64 / limit as f64,
                advice: "lower the image width or the subpixel level",
            });
        }
        let pixel_rows = (limit / row_bytes).min((v.height / v.level) as u64) as u32;
        let band_rows = pixel_rows.max(1) * v.level;
        let bands = v.height.div_ceil(band_rows);
        let points = r.mesh.points.len() as u64 * 16;
        if points > limit {
            return Err(GpuError::TooLarge {
                what: format!("the mesh's {} points", r.mesh.points.len()),
                needed: bytes(points),
                limit: "max_storage_buffer_binding_size",
                available: bytes(limit),
                factor: points as f64 / limit as f64,
                advice: "use --backend cpu for this mesh",
            });
        }
        // Per-cell arrays are 16 bytes a cell; offsets 4 bytes.
        let max_cells = ((limit / 16) as usize / CELL_ALIGN * CELL_ALIGN).max(CELL_ALIGN);
        let plan = r.host_plan()?;
        let mut groups = Vec::new();
        let (mut start, mut cands) = (0usize, 0u64);
        for (i, &e) in plan.expected.iter().enumerate() {
            let most = e as u64 + 1;
            let full = i - start >= max_cells || cands + most > GROUP_CANDIDATES;
            if full && i > start && (i - start) % CELL_ALIGN == 0 {
                groups.push(Group { start, len: i - start });
                start = i;
                cands = 0;
            }
            cands += most;
        }
        if plan.cells.len() > start || groups.is_empty() {
            groups.push(Group { start, len: plan.cells.len() - start });
        }
        let longest = groups.iter().map(|g| g.len).max().unwrap_or(0) as u64;
        let stride = (longest + 1).next_multiple_of(64);
        Ok(Layout { groups, band_rows, bands, stride })
    }

    fn upload(&mut self, r: &Prepared<'_>) -> Result<()> {
        let d = &self.gpu.device;
        let q = &self.gpu.queue;
        let plan = r.host_plan()?;
        let mesh = r.mesh;
        let scalars_ptr = match r.scalars {
            Scalars::Point(v) => v.as_ptr() as usize,
            Scalars::Cell(v) => v.as_ptr() as usize + 1,
        };
        let key = PlanKey { id: plan.id, ptrs: [mesh.tets.as_ptr() as usize, scalars_ptr], len: plan.cells.len() };
        let n = plan.cells.len();
        let cell_bytes = n as u64 * 16;
        if self.plan_key.as_ref() != Some(&key) {
            let mut rec = Vec::with_capacity(n);
            let mut tets = Vec::with_capacity(n);
            let mut scal = Vec::with_capacity(n);
            for i in 0..n {
                let c = plan.cells[i];
                let e = Expected::of(plan.expected[i]);
                rec.push([c, plan.accept[i].to_bits(), e.floor, e.frac]);
                tets.push(mesh.tets[c as usize]);
                scal.push(r.scalars.at(mesh, c as usize));
            }
            let s = U::STORAGE | U::COPY_DST;
            q.write_buffer(self.pool.get(d, "plan", cell_bytes, s), 0, bytemuck::cast_slice(&rec));
            q.write_buffer(self.pool.get(d, "tets", cell_bytes, s), 0, bytemuck::cast_slice(&tets));
            q.write_buffer(self.pool.get(d, "scalars", cell_bytes, s), 0, bytemuck::cast_slice(&scal));
            self.plan_key = Some(key);
        }
        let v = &r.view;
        let vkey = ViewKey {
            ptr: mesh.points.as_ptr() as usize,
            len: mesh.points.len(),
            m: v.m.to_cols_array().map(f64::to_bits),
            level: v.level,
        };
        if self.view_key.as_ref() != Some(&vkey) {
            // The CPU sampler's projection: f64 matrix, each vertex rounded to f32 once.
            let mut zmax = 0.0f32;
            let pts: Vec<[f32; 4]> = (0..mesh.points.len() as u32)
                .map(|i| {
                    let h = (v.m * DVec3::from(mesh.point(i)).extend(1.0)).as_vec4();
                    zmax = zmax.max(h.z);
                    h.to_array()
                })
                .collect();
            let b = self.pool.get(d, "points", pts.len() as u64 * 16, U::STORAGE | U::COPY_DST);
            q.write_buffer(b, 0, bytemuck::cast_slice(&pts));
            self.z_far = zmax;
            self.view_key = Some(vkey);
        }
        // The tables: weight as a uniform array of 1024 vec4, colours as 4096 vec4.
        let w: Vec<f32> = r.weight.values().iter().map(|x| x[0]).collect();
        q.write_buffer(
            self.pool.get(d, "weight", (TABLE_SIZE * 4) as u64, U::UNIFORM | U::COPY_DST),
            0,
            bytemuck::cast_slice(&w),
        );
        let c: Vec<[f32; 4]> = r.colors.values().iter().map(|x| [x[0], x[1], x[2], 0.0]).collect();
        q.write_buffer(
            self.pool.get(d, "colors", (TABLE_SIZE * 16) as u64, U::STORAGE | U::COPY_DST),
            0,
            bytemuck::cast_slice(&c),
        );
        Ok(())
    }

    /// Renders `ensembles` ensembles of the prepared frame `r`, each weighted 1/R, and reads
    /// the picture back.
    pub fn render(&mut self, r: &Prepared<'_>, ensembles: u32) -> Result<(Picture, GpuStats)> {
        let ens = ensembles.max(1);
        let (w, h) = (r.width, r.height);
        let mut pic = Picture::filled(w, h, [0.0; 3]);
        let st = self.draw_range(r, 0..ens, 1.0 / ens as f32, &mut pic.pixels)?;
        Ok((pic, st))
    }

    /// Draws ensembles `range` of `r`, each with `weight`, and adds the result into `acc`
    /// (W × H, row-major).
    pub fn draw_range(
        &mut self,
        r: &Prepared<'_>,
        range: std::ops::Range<u32>,
        weight: f32,
        acc: &mut [[f32; 3]],
    ) -> Result<GpuStats> {
        if r.layers > 1 {
            return Err(GpuError::Unsupported {
                what: format!("3D superimposing ({} layers)", r.layers),
                advice: "use --backend cpu for layers",
            });
        }
        if !r.host_plan()?.pieces.is_empty() {
            // Cells the planner split against the frustum (views from inside the mesh) are
            // sampled piece by piece with their own bounds and hash streams on the CPU; drawing
            // them whole here would be a different (wrong) picture, so refuse.
            return Err(GpuError::Unsupported {
                what: format!(
                    "cells split against the view frustum ({} pieces: a view from inside the mesh)",
                    r.host_plan()?.pieces.len()
                ),
                advice: "use --backend cpu for this view",
            });
        }
        let (w, h) = (r.width, r.height);
        if acc.len() != w as usize * h as usize {
            return Err(GpuError::Unsupported {
                what: format!("an accumulator of {} pixels for a {w}x{h} frame", acc.len()),
                advice: "pass a W x H accumulator",
            });
        }
        let t0 = Instant::now();
        let layout = self.layout(r)?;
        let scope = Scope::push(&self.gpu);
        let up = self.upload(r);
        scope.pop(&self.gpu, "uploading the frame")?;
        up?;
        let upload_ms = t0.elapsed().as_secs_f64() * 1e3;
        let t1 = Instant::now();
        self.last = None;
        let scope = Scope::push(&self.gpu);
        let drawn = self.encode_and_run(r, &layout, range.clone(), weight, acc);
        scope.pop(&self.gpu, "drawing the frame")?;
        let (counts, readback_ms) = drawn?;
        self.last = Some((r.width, r.height, r.view.level, layout.bands));
        let gpu_ms = match &mut self.timer {
            Some(t) => Some(t.take(&self.gpu)?),
            None => None,
        };
        Ok(GpuStats {
            sample: counts,
            upload_ms,
            draw_ms: t1.elapsed().as_secs_f64() * 1e3,
            readback_ms,
            gpu_ms,
            groups: layout.groups.len() as u32,
            bands: layout.bands,
            tier: Some(self.gpu.caps.tier),
            device_bytes: self.pool.bytes(),
        })
    }

    fn encode_and_run(
        &mut self,
        r: &Prepared<'_>,
        lay: &Layout,
        range: std::ops::Range<u32>,
        weight: f32,
        acc: &mut [[f32; 3]],
    ) -> Result<(SampleCounts, f64)> {
        let gpu = &self.gpu;
        let d = &gpu.device;
        let v = &r.view;
        let l = v.level;
        let (pw, ph) = (v.width / l, v.height / l);
        let n_groups = lay.groups.len();
        let n_ens = range.len().max(1);
        let max_dim = gpu.caps.max_workgroups_per_dim;
        let tier = gpu.caps.tier;
        // Uniform slots: count and scan per group, splat per (band, group), resolve per band.
        let n_slots = 2 * n_groups + lay.bands as usize * n_groups + lay.bands as usize;
        let stats_bytes = (n_ens * n_groups * 12) as u64;
        if stats_bytes > gpu.binding_limit() {
            return Err(GpuError::TooLarge {
                what: format!("counters of {n_ens} ensembles"),
                needed: bytes(stats_bytes),
                limit: "max_storage_buffer_binding_size",
                available: bytes(gpu.binding_limit()),
                factor: stats_bytes as f64 / gpu.binding_limit() as f64,
                advice: "draw fewer ensembles per call",
            });
        }
        let words = lay.stride * n_groups as u64 * 4;
        let s = U::STORAGE | U::COPY_DST | U::COPY_SRC;
        let pool = &mut self.pool;
        pool.get(d, "params", n_slots as u64 * SLOT, U::UNIFORM | U::COPY_DST);
        pool.get(d, "counts", words, s);
        pool.get(d, "offsets", words, s);
        let bs_stride = lay.stride.div_ceil(1024).next_multiple_of(64) * 4;
        pool.get(d, "block sums", bs_stride * n_groups as u64, s);
        pool.get(d, "indirect", n_groups as u64 * 256, s | U::INDIRECT);
        pool.get(d, "stats", stats_bytes, s);
        let key_bytes = lay.band_rows as u64 * v.width as u64 * tier.key_bytes();
        pool.get(d, "keys", key_bytes, s);
        pool.get(d, "acc", pw as u64 * ph as u64 * 12, s);
        let pool: &Pool = pool;
        let buf = |name: &'static str| -> &wgpu::Buffer { pool_ref(pool, name) };
        let slice = |b: &'static str, off: u64, size: u64| wgpu::BufferBinding {
            buffer: buf(b),
            offset: off,
            size: std::num::NonZeroU64::new(size.max(4)),
        };
        let slot = |k: usize, size: u64| slice("params", k as u64 * SLOT, size);
        let stride_b = lay.stride * 4;
        // Bind groups, made once for all ensembles of this call.
        let mut count_bg = Vec::new();
        let mut scan_bg: Vec<ScanBinding> = Vec::new();
        for (g, grp) in lay.groups.iter().enumerate() {
            let cells = grp.len as u64 * 16;
            let off = grp.start as u64 * 16;
            count_bg.push(self.count.bind(
                d,
                slot(g, 16),
                slice("plan", off, cells),
                slice("counts", g as u64 * stride_b, grp.len as u64 * 4),
            ));
            scan_bg.push(self.scan.bind(
                d,
                slot(n_groups + g, 16),
                slice("counts", g as u64 * stride_b, grp.len as u64 * 4),
                slice("block sums", g as u64 * bs_stride, bs_stride),
                slice("offsets", g as u64 * stride_b, (grp.len as u64 + 1) * 4),
                slice("indirect", g as u64 * 256, 12),
            ));
        }
        let mut splat_bg = Vec::new();
        let mut resolve_bg = Vec::new();
        for b in 0..lay.bands {
            let rows = lay.band_rows.min(v.height - b * lay.band_rows);
            let kb = rows as u64 * v.width as u64 * tier.key_bytes();
            for (g, grp) in lay.groups.iter().enumerate() {
                let cells = grp.len as u64 * 16;
                let off = grp.start as u64 * 16;
                splat_bg.push(self.splat.bind(
                    d,
                    SplatInputs {
                        params: slot(
                            2 * n_groups + b as usize * n_groups + g,
                            std::mem::size_of::<SplatParams>() as u64,
                        ),
                        weight: slice("weight", 0, (TABLE_SIZE * 4) as u64),
                        offsets: slice("offsets", g as u64 * stride_b, (grp.len as u64 + 1) * 4),
                        plan: slice("plan", off, cells),
                        tets: slice("tets", off, cells),
                        scalars: slice("scalars", off, cells),
                        points: slice("points", 0, r.mesh.points.len() as u64 * 16),
                        stats: slice("stats", 0, stats_bytes),
                        keys: slice("keys", 0, kb),
                    },
                ));
            }
            resolve_bg.push(self.resolve.bind(
                d,
                slot(
                    2 * n_groups + lay.bands as usize * n_groups + b as usize,
                    std::mem::size_of::<ResolveParams>() as u64,
                ),
                slice("colors", 0, (TABLE_SIZE * 16) as u64),
                slice("keys", 0, kb),
                slice("acc", 0, pw as u64 * ph as u64 * 12),
            ));
        }
        let density = match (r.mode(), v.perspective) {
            (Mode::Paper, _) => 0,
            (Mode::Physical, None) => 1,
            (Mode::Physical, Some(_)) => 2,
        };
        let (cx, cy, c) = v.perspective.map(|p| (p.cx as f32, p.cy as f32, p.c as f32)).unwrap_or_default();
        let zr = DepthRange::new(v.z_near as f32, self.z_far.max(v.z_near as f32));
        let norm = pbvr_kernels::resolve::subpixel_weight(weight, l);
        let bg = r.background;
        // Start: the picture of this call at zero, the counters at zero.
        {
            let mut enc = d.create_command_encoder(&Default::default());
            enc.clear_buffer(buf("acc"), 0, Some(pw as u64 * ph as u64 * 12));
            enc.clear_buffer(buf("stats"), 0, Some(stats_bytes.next_multiple_of(4)));
            gpu.queue.submit([enc.finish()]);
        }
        let mut params = vec![0u8; n_slots * SLOT as usize];
        let put = |params: &mut Vec<u8>, k: usize, bytes: &[u8]| {
            params[k * SLOT as usize..k * SLOT as usize + bytes.len()].copy_from_slice(bytes);
        };
        for (ei, e) in range.clone().enumerate() {
            for (g, grp) in lay.groups.iter().enumerate() {
                let cp = CountParams { n_cells: grp.len as u32, seed: r.seed, ensemble: e, pad: 0 };
                put(&mut params, g, bytemuck::bytes_of(&cp));
                let sp = ScanParams::new(grp.len as u32, PER_GROUP, max_dim);
                put(&mut params, n_groups + g, bytemuck::bytes_of(&sp));
                for b in 0..lay.bands {
                    let y0 = b * lay.band_rows;
                    let sp = SplatParams {
                        seed: r.seed,
                        ensemble: e,
                        width: v.width,
                        height: v.height,
                        band_y0: y0,
                        band_y1: (y0 + lay.band_rows).min(v.height),
                        density,
                        n_cells: grp.len as u32,
                        z_near: v.z_near as f32,
                        cx,
                        cy,
                        c,
                        w_lo: r.weight.table().lo,
                        w_scale: r.weight.table().scale,
                        z_lo: zr.z_lo,
                        z_scale: zr.scale,
                        c_lo: r.colors.table().lo,
                        c_scale: r.colors.table().scale,
                        stats_slot: (ei * n_groups + g) as u32,
                        count_accepted: (b == 0) as u32,
                    };
                    put(&mut params, 2 * n_groups + b as usize * n_groups + g, bytemuck::bytes_of(&sp));
                }
            }
            for b in 0..lay.bands {
                let rows = lay.band_rows.min(v.height - b * lay.band_rows);
                let rp = ResolveParams {
                    width: pw,
                    rows: rows / l,
                    row0: b * lay.band_rows / l,
                    level: l,
                    sub_width: v.width,
                    depth_enhancement: r.depth_enhancement as u32,
                    wide: (tier == Tier::Key64) as u32,
                    pad0: 0,
                    norm,
                    c_lo: r.colors.table().lo,
                    c_scale: r.colors.table().scale,
                    z_lo: zr.z_lo,
                    z_scale: zr.scale,
                    pad1: [0.0; 3],
                    background: [bg[0], bg[1], bg[2], 0.0],
                };
                put(&mut params, 2 * n_groups + lay.bands as usize * n_groups + b as usize, bytemuck::bytes_of(&rp));
            }
            gpu.queue.write_buffer(buf("params"), 0, &params);
            let mut enc = d.create_command_encoder(&Default::default());
            let mut timer = self.timer.as_mut().map(|t| t.begin(ei as u32));
            {
                let tw = timer.as_mut().and_then(|t| t.writes(PassKind::Count));
                let mut p =
                    enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("count"), timestamp_writes: tw });
                for (g, grp) in lay.groups.iter().enumerate() {
                    self.count.encode(&mut p, &count_bg[g], grp.len as u32, max_dim);
                }
            }
            {
                let tw = timer.as_mut().and_then(|t| t.writes(PassKind::Scan));
                let mut p =
                    enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("scan"), timestamp_writes: tw });
                for (g, grp) in lay.groups.iter().enumerate() {
                    self.scan.encode(&mut p, &scan_bg[g], grp.len as u32, max_dim);
                }
            }
            for b in 0..lay.bands {
                let rows = lay.band_rows.min(v.height - b * lay.band_rows);
                enc.clear_buffer(buf("keys"), 0, Some(rows as u64 * v.width as u64 * tier.key_bytes()));
                {
                    let tw = timer.as_mut().and_then(|t| t.writes(PassKind::Splat));
                    let mut p = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                        label: Some("splat"),
                        timestamp_writes: tw,
                    });
                    for g in 0..n_groups {
                        self.splat.encode(
                            &mut p,
                            &splat_bg[b as usize * n_groups + g],
                            buf("indirect"),
                            g as u64 * 256,
                        );
                    }
                }
                {
                    let tw = timer.as_mut().and_then(|t| t.writes(PassKind::Resolve));
                    let mut p = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                        label: Some("resolve"),
                        timestamp_writes: tw,
                    });
                    self.resolve.encode(&mut p, &resolve_bg[b as usize], pw * (rows / l), max_dim);
                }
            }
            if let Some(t) = timer {
                t.finish(&mut enc);
            }
            gpu.queue.submit([enc.finish()]);
            // Bound the queue: wait every few ensembles so a huge ensemble count cannot pile up.
            if ei % 8 == 7 {
                gpu.wait("drawing ensembles")?;
            }
        }
        let t_read = Instant::now();
        let px = pw as u64 * ph as u64 * 12;
        let picture = crate::pool::read_bytes(gpu, buf("acc"), 0, px, "the picture")?;
        let pixels: &[f32] = bytemuck::cast_slice(&picture);
        for (a, p) in acc.iter_mut().zip(pixels.chunks_exact(3)) {
            for k in 0..3 {
                a[k] += p[k];
            }
        }
        let st = crate::pool::read_u32(gpu, buf("stats"), 0, stats_bytes, "counters")?;
        let mut c = SampleCounts::default();
        for w in st.chunks_exact(3) {
            c.candidates += w[0] as u64;
            c.accepted += w[1] as u64;
            c.drawn += w[2] as u64;
        }
        Ok((c, t_read.elapsed().as_secs_f64() * 1e3))
    }
}

impl GpuBackend {
    /// Resolves the keys of the last draw again with `r`'s colour table, background and depth
    /// enhancement, adding `weight` × the picture into `acc` (a colour-only edit). Refused when
    /// the last draw had another size, or more than one band (the earlier bands' keys are gone).
    pub fn resolve_again(&mut self, r: &Prepared<'_>, weight: f32, acc: &mut [[f32; 3]]) -> Result<f64> {
        let t0 = Instant::now();
        let level = r.view.level;
        match self.last {
            Some((w, h, l, 1)) if (w, h, l) == (r.width, r.height, level) => {}
            _ => {
                return Err(GpuError::Unsupported {
                    what: "resolving again after a draw of another size or in several bands".into(),
                    advice: "draw the frame anew",
                })
            }
        }
        if acc.len() != r.width as usize * r.height as usize {
            return Err(GpuError::Unsupported {
                what: format!("an accumulator of {} pixels for a {}x{} frame", acc.len(), r.width, r.height),
                advice: "pass a W x H accumulator",
            });
        }
        let scope = Scope::push(&self.gpu);
        let done = self.resolve_only(r, weight, acc);
        scope.pop(&self.gpu, "resolving again")?;
        done?;
        Ok(t0.elapsed().as_secs_f64() * 1e3)
    }

    fn resolve_only(&mut self, r: &Prepared<'_>, weight: f32, acc: &mut [[f32; 3]]) -> Result<()> {
        let gpu = &self.gpu;
        let d = &gpu.device;
        let tier = gpu.caps.tier;
        let v = &r.view;
        let (pw, ph) = (r.width, r.height);
        let c: Vec<[f32; 4]> = r.colors.values().iter().map(|x| [x[0], x[1], x[2], 0.0]).collect();
        let zr = DepthRange::new(v.z_near as f32, self.z_far.max(v.z_near as f32));
        let bg = r.background;
        let rp = ResolveParams {
            width: pw,
            rows: ph,
            row0: 0,
            level: v.level,
            sub_width: v.width,
            depth_enhancement: r.depth_enhancement as u32,
            wide: (tier == Tier::Key64) as u32,
            pad0: 0,
            norm: pbvr_kernels::resolve::subpixel_weight(weight, v.level),
            c_lo: r.colors.table().lo,
            c_scale: r.colors.table().scale,
            z_lo: zr.z_lo,
            z_scale: zr.scale,
            pad1: [0.0; 3],
            background: [bg[0], bg[1], bg[2], 0.0],
        };
        let acc_bytes = pw as u64 * ph as u64 * 12;
        let key_bytes = v.width as u64 * v.height as u64 * tier.key_bytes();
        let pool = &mut self.pool;
        gpu.queue.write_buffer(
            pool.get(d, "colors", (TABLE_SIZE * 16) as u64, U::STORAGE | U::COPY_DST),
            0,
            bytemuck::cast_slice(&c),
        );
        gpu.queue.write_buffer(pool.get(d, "params", SLOT, U::UNIFORM | U::COPY_DST), 0, bytemuck::bytes_of(&rp));
        let pool: &Pool = pool;
        let buf = |name: &'static str| -> &wgpu::Buffer { pool_ref(pool, name) };
        let slice = |b: &'static str, size: u64| wgpu::BufferBinding {
            buffer: buf(b),
            offset: 0,
            size: std::num::NonZeroU64::new(size.max(4)),
        };
        let g = self.resolve.bind(
            d,
            slice("params", std::mem::size_of::<ResolveParams>() as u64),
            slice("colors", (TABLE_SIZE * 16) as u64),
            slice("keys", key_bytes),
            slice("acc", acc_bytes),
        );
        let mut enc = d.create_command_encoder(&Default::default());
        enc.clear_buffer(buf("acc"), 0, Some(acc_bytes));
        {
            let mut p = enc.begin_compute_pass(&Default::default());
            self.resolve.encode(&mut p, &g, pw * ph, gpu.caps.max_workgroups_per_dim);
        }
        gpu.queue.submit([enc.finish()]);
        let picture = crate::pool::read_bytes(gpu, buf("acc"), 0, acc_bytes, "the picture")?;
        let pixels: &[f32] = bytemuck::cast_slice(&picture);
        for (a, p) in acc.iter_mut().zip(pixels.chunks_exact(3)) {
            for k in 0..3 {
                a[k] += p[k];
            }
        }
        Ok(())
    }
}

fn pool_ref<'a>(pool: &'a Pool, name: &'static str) -> &'a wgpu::Buffer {
    pool.peek(name).expect("every buffer is allocated by Pool::get before it is bound")
}

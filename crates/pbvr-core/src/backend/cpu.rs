//! The CPU backend: generates candidates in parallel chunks on rayon's pool
//! (`sample`), splats them into a subpixel buffer it keeps across frames
//! (`splat`: atomic min, or binned by tile; the layered buffer for 3D
//! superimposing), and resolves into the caller's picture (`resolve`). Paper
//! mode's prefix sums of a cached plan are kept per (plan, seed, ensemble), so
//! later frames of the same plan skip the count stage, and so are its accepted
//! particles within a budget that grows with the mesh (`sample::kept`): later
//! frames only place them in their view. The mesh's points are projected once
//! per view and shared by every cell and ensemble of the frame. The plan's
//! depth buckets are drawn front to back with occlusion culling on screen tiles
//! (`splat::tiles`; the picture is the same bit for bit without it).

use super::{Backend, Capabilities, Draw, DrawStats, KeyPacking, Output, StageAllocs};
use crate::error::{Error, Result};
use crate::limits;
use crate::prepare::{Plan, Prepared};
use crate::resolve::layers::resolve_layers_into;
use crate::resolve::resolve_into;
use crate::sample::kept::{self, Kept};
use crate::sample::{keeps_projected_vertices, project_vertices, BatchSink, SampleStats, Sampler, Sink};
use crate::splat::binned::{Binner, BIN_CAPACITY};
use crate::splat::layers::{LayerBuffer, SplatTarget};
use crate::splat::tiles::{Coverage, Tiles};
use crate::splat::Batch;
use crate::splat::{Splat, SplatBuffer};
use std::borrow::Cow;
use std::sync::Mutex;
use web_time::Instant;

/// Which splat the CPU pipeline uses (both give the same buffer, bit for bit).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum SplatKind {
    /// Batches of 512 straight into the buffer with atomic min (faster on the pipeline's
    /// cell-coherent particles).
    Atomic,
    /// Each chunk's splats sorted by tile first, then applied under a tile lock (faster on
    /// random particles).
    Binned,
}

/// Most prefix sums kept (one per ensemble of a cached plan).
const OFFSETS_KEPT: usize = 256;

/// The CPU backend; its buffers are made by the first draw and reused while the size fits.
pub struct CpuBackend {
    kind: SplatKind,
    buffer: Option<SplatBuffer>,
    layered: Option<LayerBuffer>,
    /// Whether the buffer is known empty (fresh, or cleared after the last resolve).
    empty: bool,
    /// Use the layered buffer even for one layer.
    always_layered: bool,
    binners: Mutex<Vec<Binner>>,
    offsets: Vec<(u64, u32, u32, Vec<u64>)>,
    /// Occlusion culling on (the default).
    occlusion: bool,
    /// Deep entries drawn as stratified trees (the default; see [`CpuBackend::with_strata`]).
    strata: bool,
    tiles: Option<Tiles>,
    /// The running picture of [`Output::Resident`] draws, and its size.
    picture: Vec<[f32; 3]>,
    resident: Option<(u32, u32)>,
    /// The mesh's points in the last frame's view ([`project_vertices`]) and what they were
    /// projected for (the view matrix's bits, the points' address and count).
    vertices: Vec<[f32; 4]>,
    vertices_for: Option<([u64; 16], usize, usize)>,
    /// Paper mode's accepted particles per (plan, seed, ensemble, colour field) of the
    /// current cached plan and colour field.
    kept: Vec<(KeptId, Kept)>,
    /// Those whose record did not fit the budget (drawn by generating).
    declined: Vec<KeptId>,
    /// Keep paper mode's accepted particles (on by default).
    keep: bool,
}

/// What a record of kept particles was made from: the plan's id, the seed, the ensemble, and
/// what the particles carry — the colour field (its identity, when it is not the plan's
/// scalar) and with shading the words' inputs (`FrameShading::identity`).
type KeptId = (u64, u32, u32, (Option<(usize, usize, bool)>, Option<((usize, usize, bool), [u32; 3])>));

/// What one draw does: place kept particles, or generate the plan's candidates (with the
/// occlusion tiles when culling).
enum Work<'a> {
    Kept(&'a Kept),
    Generate { offsets: &'a [u64], tiles: Option<&'a mut Tiles> },
}

impl Work<'_> {
    /// Runs the draw into sinks from `make`, finished by `done`.
    fn run<S: Sink>(
        self,
        sampler: &Sampler,
        plan: &Plan,
        ensemble: u32,
        coverage: &dyn Coverage,
        make: &(impl Fn() -> S + Sync),
        done: &(impl Fn(S) + Sync),
    ) -> SampleStats {
        match self {
            Work::Kept(k) => k.draw(sampler, make, done),
            Work::Generate { offsets, tiles } => {
                let occ = tiles.map(|t| (t, coverage));
                sampler.sample_culled(plan, offsets, ensemble, make, done, occ)
            }
        }
    }
}

impl std::fmt::Debug for CpuBackend {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CpuBackend").field("kind", &self.kind).finish_non_exhaustive()
    }
}

impl Default for CpuBackend {
    fn default() -> Self {
        CpuBackend::new(SplatKind::Atomic)
    }
}

/// A binner taken from the pool for one chunk and given back after.
struct PooledBinner<'a> {
    binner: Option<Binner>,
    buffer: &'a SplatBuffer,
}

impl Sink for PooledBinner<'_> {
    #[inline(always)]
    fn put(&mut self, s: Splat) {
        if let Some(b) = self.binner.as_mut() {
            b.push(s, self.buffer);
        }
    }

    #[inline(always)]
    fn hides(&self, index: u32, depth: f32) -> bool {
        self.buffer.hides(index, depth)
    }
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

impl CpuBackend {
    /// A backend splatting with `kind`.
    pub fn new(kind: SplatKind) -> CpuBackend {
        CpuBackend {
            kind,
            buffer: None,
            layered: None,
            empty: false,
            always_layered: false,
            binners: Mutex::new(Vec::new()),
            offsets: Vec::new(),
            occlusion: true,
            strata: true,
            tiles: None,
            picture: Vec::new(),
            resident: None,
            vertices: Vec::new(),
            vertices_for: None,
            kept: Vec::new(),
            declined: Vec::new(),
            keep: true,
        }
    }

    /// The same backend keeping paper mode's accepted particles across frames of a cached plan
    /// (on, the default: later frames only place them; pictures bit for bit the same) or not.
    pub fn with_kept_particles(mut self, on: bool) -> CpuBackend {
        self.keep = on;
        self
    }

    /// Bytes of kept particles held (paper mode; at most [`kept::budget`] of the mesh).
    pub fn kept_bytes(&self) -> u64 {
        self.kept.iter().map(|k| k.1.bytes()).sum()
    }

    /// The same backend with occlusion culling on or off (on by default; the picture is the
    /// same bit for bit, off only generates the hidden candidates too).
    pub fn with_occlusion(mut self, on: bool) -> CpuBackend {
        self.occlusion = on;
        self
    }

    /// The same backend drawing physical mode's deep entries as stratified bisection trees (on,
    /// the default: their hidden and off-screen parts are skipped) or whole (off: the particles
    /// the GPU backend draws, which samples every entry whole — the same density, another draw).
    pub fn with_strata(mut self, on: bool) -> CpuBackend {
        self.strata = on;
        self
    }

    /// The same backend drawing one layer through the layered buffer and its resolve too (a
    /// second implementation of the plain path, for checks: the pictures are identical).
    pub fn layered_always(mut self) -> CpuBackend {
        self.always_layered = true;
        self
    }

    /// The splat in use.
    pub fn splat_kind(&self) -> SplatKind {
        self.kind
    }

    /// The nearest-particle buffer of the last one-layer draw (for benchmarks and tests).
    pub fn buffer(&self) -> Option<&SplatBuffer> {
        self.buffer.as_ref()
    }

    /// The keys of the last [`CpuBackend::splat_only`] (or draw) and the slots per subpixel
    /// (1, or K of the layered buffer), to read or overwrite before [`Backend::resolve_last`]:
    /// a distributed renderer composites them across ranks in between. `None` before a draw.
    pub fn keys_mut(&mut self) -> Option<(&mut [u64], u32)> {
        match (&mut self.layered, &mut self.buffer) {
            (Some(b), _) => {
                let k = b.layers;
                Some((b.keys_mut(), k))
            }
            (None, Some(b)) => Some((b.keys_mut(), 1)),
            (None, None) => None,
        }
    }

    /// The subpixel buffer of `frame`, made or cleared here, and its layer count: for a
    /// distributed renderer whose keys are splatted elsewhere (a GPU) and written in, then
    /// composited and resolved here ([`CpuBackend::resolve_into`]).
    pub fn keys_for(&mut self, frame: &Prepared<'_>) -> Result<(&mut [u64], u32)> {
        self.ready(frame)?;
        self.empty = false;
        self.keys_mut().ok_or_else(|| Error::Internal("no subpixel buffer after ready()".into()))
    }

    /// Index in the kept prefix sums of (`plan`, `seed`, `ensemble`), computed when missing.
    /// Sums of other plans are dropped first (a new cached plan replaces the old one).
    fn kept_offsets(&mut self, plan: &crate::prepare::Plan, seed: u32, ensemble: u32) -> usize {
        let key = (plan.id, seed, ensemble);
        if let Some(i) = self.offsets.iter().position(|o| (o.0, o.1, o.2) == key) {
            return i;
        }
        self.offsets.retain(|o| o.0 == plan.id);
        self.offsets.truncate(OFFSETS_KEPT - 1);
        self.offsets.push((key.0, key.1, key.2, plan.offsets(seed, ensemble)));
        self.offsets.len() - 1
    }

    fn take_binner(&self, subpixels: u64) -> Binner {
        let mut pool = self.binners.lock().unwrap_or_else(|e| e.into_inner());
        match pool.pop() {
            Some(b) if b.fits(subpixels) => b,
            _ => Binner::new(subpixels, BIN_CAPACITY),
        }
    }

    fn give_binner(&self, b: Binner) {
        self.binners.lock().unwrap_or_else(|e| e.into_inner()).push(b);
    }

    /// Makes sure the buffer of `frame`'s size and layer count exists and is empty.
    fn ready(&mut self, frame: &Prepared<'_>) -> Result<()> {
        let (w, h) = (frame.view.width, frame.view.height);
        if frame.layers > 1 || self.always_layered {
            self.buffer = None;
            match &self.layered {
                Some(b) if b.width == w && b.height == h && b.layers == frame.layers => {
                    if !self.empty {
                        b.clear();
                    }
                }
                _ => {
                    self.layered = None;
                    self.layered = Some(LayerBuffer::new(w, h, frame.layers)?);
                }
            }
        } else {
            self.layered = None;
            match &mut self.buffer {
                Some(b) if b.width == w && b.height == h => {
                    if !self.empty {
                        b.clear_streaming();
                    }
                }
                _ => {
                    self.buffer = None;
                    self.buffer = Some(SplatBuffer::new(w, h)?);
                }
            }
        }
        self.empty = true;
        Ok(())
    }
}

impl CpuBackend {
    /// Resolves the current subpixel buffer with `frame`'s tables and settings and adds
    /// `weight` × the picture into `acc` (W × H): after [`CpuBackend::splat_only`] (and a
    /// distributed renderer's compositing of [`CpuBackend::keys_mut`]).
    pub fn resolve_into(&self, frame: &Prepared<'_>, weight: f32, acc: &mut [[f32; 3]]) -> Result<()> {
        let npix = frame.width as usize * frame.height as usize;
        if acc.len() != npix {
            return Err(Error::Internal(format!("picture of {} pixels for a {npix}-pixel frame", acc.len())));
        }
        let level = frame.view.level;
        let (w, h) = (frame.view.width, frame.view.height);
        match (&self.layered, &self.buffer) {
            (Some(b), _) if b.width == w && b.height == h && b.layers == frame.layers.max(1) => resolve_layers_into(
                b,
                level,
                frame.beta,
                &frame.palette(),
                frame.background,
                frame.depth_enhancement,
                weight,
                acc,
            ),
            (None, Some(b)) if b.width == w && b.height == h && frame.layers <= 1 => {
                resolve_into(b, level, &frame.palette(), frame.background, frame.depth_enhancement, weight, acc)
            }
            _ => return Err(Error::Refused("nothing of this size and layer count was drawn to resolve again".into())),
        }
        Ok(())
    }
}

impl Backend for CpuBackend {
    fn capabilities(&self) -> Capabilities {
        let threads = rayon::current_num_threads();
        Capabilities {
            name: "cpu".into(),
            device: format!(
                "CPU, {threads} threads ({} splat)",
                if self.kind == SplatKind::Atomic { "atomic" } else { "binned" }
            ),
            threads,
            key_packing: KeyPacking::U64,
            max_buffer_bytes: limits::MAX_BUFFER_BYTES,
            max_layers: limits::MAX_LAYERS,
            notes: Vec::new(),
        }
    }

    fn draw(&mut self, frame: &Prepared<'_>, draw: &Draw, out: Output<'_>) -> Result<DrawStats> {
        let t0 = Instant::now();
        let mut own = std::mem::take(&mut self.picture);
        let resident = matches!(out, Output::Resident);
        let drawn = self.draw_into(frame, draw, out, &mut own);
        self.picture = own;
        if resident {
            self.resident = drawn.is_ok().then_some((frame.width, frame.height));
        }
        let mut st = drawn?;
        st.device.host_ms = ms(t0);
        Ok(st)
    }

    fn resolve_last(&mut self, frame: &Prepared<'_>, weight: f32, out: Output<'_>) -> Result<f64> {
        let t = Instant::now();
        if self.empty {
            return Err(Error::Refused("no particles were drawn since the buffer was cleared".into()));
        }
        let mut own = std::mem::take(&mut self.picture);
        let done = (|| {
            let acc = self.running(frame, out, &mut own, false)?;
            self.resolve_into(frame, weight, acc)
        })();
        self.picture = own;
        done?;
        Ok(ms(t))
    }

    fn read_picture(&mut self, scale: f32, out: &mut [[f32; 3]]) -> Result<()> {
        if self.resident.is_none() || out.len() != self.picture.len() {
            return Err(Error::Refused(format!(
                "no resident picture of {} pixels to read (the last resident draw had {})",
                out.len(),
                self.picture.len()
            )));
        }
        for (o, p) in out.iter_mut().zip(&self.picture) {
            *o = p.map(|c| c * scale);
        }
        Ok(())
    }

    fn as_any_mut(&mut self) -> &mut dyn std::any::Any {
        self
    }
}

impl CpuBackend {
    /// The running picture `out` names (the caller's pixels, or `own` for a resident draw),
    /// sized to the frame and cleared unless `accumulate`.
    fn running<'p>(
        &self,
        frame: &Prepared<'_>,
        out: Output<'p>,
        own: &'p mut Vec<[f32; 3]>,
        accumulate: bool,
    ) -> Result<&'p mut [[f32; 3]]> {
        let npix = frame.width as usize * frame.height as usize;
        let acc: &'p mut [[f32; 3]] = match out {
            Output::Host(acc) => acc,
            Output::Resident => {
                if own.len() != npix || (accumulate && self.resident != Some((frame.width, frame.height))) {
                    if accumulate {
                        return Err(Error::Refused(
                            "accumulating onto a resident picture of another size: draw the frame anew".into(),
                        ));
                    }
                    own.clear();
                    own.resize(npix, [0.0; 3]);
                }
                own
            }
        };
        if acc.len() != npix {
            return Err(Error::Internal(format!("picture of {} pixels for a {npix}-pixel frame", acc.len())));
        }
        if !accumulate {
            acc.fill([0.0; 3]);
        }
        Ok(acc)
    }

    /// Every ensemble of `draw`: splat, then resolve into the running picture.
    fn draw_into(
        &mut self,
        frame: &Prepared<'_>,
        draw: &Draw,
        out: Output<'_>,
        own: &mut Vec<[f32; 3]>,
    ) -> Result<DrawStats> {
        let acc = self.running(frame, out, own, draw.accumulate)?;
        let mut total = DrawStats::default();
        for e in draw.ensembles.clone() {
            if frame.control.cancelled() {
                return Err(Error::Cancelled);
            }
            let mut st = self.splat_only(frame, e)?;
            let c = &frame.control;
            let (t, a) = (Instant::now(), c.allocations());
            self.resolve_into(frame, draw.weight, acc)?;
            st.resolve_ms = ms(t);
            st.allocs.resolve = c.allocations() - a;
            total.add(&st);
        }
        Ok(total)
    }
}

impl CpuBackend {
    /// Draws ensemble `ensemble` of `frame` into the subpixel buffer without resolving it
    /// ([`Backend::draw`] is this then the resolve, per ensemble): the keys are then in
    /// [`CpuBackend::keys_mut`], and [`CpuBackend::resolve_into`] resolves them.
    pub fn splat_only(&mut self, frame: &Prepared<'_>, ensemble: u32) -> Result<DrawStats> {
        let c = &frame.control;
        let mut st = DrawStats::default();
        let (t, a) = (Instant::now(), c.allocations());
        // A plan borrowed from a cache is reused across frames: keep its prefix sums.
        let (owned, kept) = match frame.plan.as_ref().ok_or_else(|| {
            Error::Internal("the CPU backend was given no host plan (it plans no views itself)".into())
        })? {
            Cow::Borrowed(plan) => (None, Some(self.kept_offsets(plan, frame.seed, ensemble))),
            Cow::Owned(plan) => (Some(plan.offsets(frame.seed, ensemble)), None),
        };
        st.count_ms = ms(t);
        st.allocs = StageAllocs { count: c.allocations() - a, ..Default::default() };

        let (t, a) = (Instant::now(), c.allocations());
        self.ready(frame)?;
        // The mesh's points in this view, once for every ensemble of the frame.
        let mesh = frame.mesh;
        let key = (frame.view.m.to_cols_array().map(f64::to_bits), mesh.points.as_ptr() as usize, mesh.points.len());
        let keep = keeps_projected_vertices(mesh);
        if keep && self.vertices_for != Some(key) {
            project_vertices(mesh, &frame.view, &mut self.vertices);
            self.vertices_for = Some(key);
        }
        let sampler = Sampler {
            mesh,
            scalars: frame.scalars,
            color_scalars: frame.color_scalars,
            view: &frame.view,
            weight: frame.weight,
            seed: frame.seed,
            hooks: Some(frame),
            strata: self.strata,
            vertices: keep.then_some(&self.vertices[..]),
            normals: frame.normals(),
        };
        let offsets: &[u64] = match (&owned, kept) {
            (Some(v), _) => v,
            (None, Some(i)) => &self.offsets[i].3,
            (None, None) => return Err(Error::Internal("no prefix sum for the draw".into())),
        };
        // Paper mode, cached plan: place the kept particles, recording them first if need be.
        let plan = frame.host_plan()?;
        // What the particles carry: the colour field's values, or with shading words that
        // depend on the gradients, the colour table and the floor too.
        let color = (frame.color_scalars.map(|c| c.identity()), frame.shading.map(|s| s.identity()));
        let id = (plan.id, frame.seed, ensemble, color);
        let paper = self.keep && kept.is_some() && plan.mode == crate::scene::Mode::Paper;
        if paper && !self.kept.iter().any(|k| k.0 == id) && !self.declined.contains(&id) {
            // Records of another plan or colour field are of no more use.
            let current = |k: &KeptId| k.0 == plan.id && k.3 == color;
            self.kept.retain(|k| current(&k.0));
            self.declined.retain(current);
            let room = kept::budget(mesh).saturating_sub(self.kept.iter().map(|k| k.1.bytes()).sum());
            match Kept::record(&sampler, plan, offsets, ensemble, room) {
                Some(k) => self.kept.push((id, k)),
                None if c.cancelled() => return Err(Error::Cancelled),
                None => self.declined.push(id),
            }
        }
        let kept_particles = if paper { self.kept.iter().find(|k| k.0 == id).map(|k| &k.1) } else { None };
        let (w, h) = (frame.view.width, frame.view.height);
        let mut tiles = match self.tiles.take() {
            Some(mut t) if t.width == w && t.height == h => {
                t.reset();
                t
            }
            _ => Tiles::new(w, h),
        };
        let work = match kept_particles {
            Some(k) => Work::Kept(k),
            None => Work::Generate { offsets, tiles: self.occlusion.then_some(&mut tiles) },
        };
        st.sample = match (&self.layered, &self.buffer, self.kind) {
            (Some(layered), _, _) => work.run(
                &sampler,
                plan,
                ensemble,
                layered,
                &|| BatchSink { batch: Batch::default(), buffer: layered },
                &|mut s| s.batch.flush(s.buffer),
            ),
            (None, Some(buffer), SplatKind::Atomic) => work.run(
                &sampler,
                plan,
                ensemble,
                buffer,
                &|| BatchSink { batch: Batch::default(), buffer },
                &|mut s| s.batch.flush(s.buffer),
            ),
            (None, Some(buffer), SplatKind::Binned) => {
                let subpixels = buffer.width as u64 * buffer.height as u64;
                work.run(
                    &sampler,
                    plan,
                    ensemble,
                    buffer,
                    &|| PooledBinner { binner: Some(self.take_binner(subpixels)), buffer },
                    &|mut s: PooledBinner| {
                        if let Some(mut b) = s.binner.take() {
                            b.flush(s.buffer);
                            self.give_binner(b);
                        }
                    },
                )
            }
            (None, None, _) => return Err(Error::Internal("no subpixel buffer after ready()".into())),
        };
        self.tiles = Some(tiles);
        self.empty = false;
        st.generate_splat_ms = ms(t);
        st.allocs.generate_splat = c.allocations() - a;
        if c.cancelled() {
            return Err(Error::Cancelled);
        }
        Ok(st)
    }
}

//! The CPU driver: scene + mesh → picture. Prepare once per frame (view,
//! plan, lookup tables), then per ensemble: prefix sum of the rounded counts,
//! sample + splat in parallel chunks, resolve into the running average.
//! Optionally on a local rayon pool of a given size; the image does not depend on it.

use crate::error::{Error, Result};
use crate::mesh::Mesh;
use crate::picture::Picture;
use crate::prepare::{Lut, Plan, PlanCache, Scalars, View, MAX_CANDIDATES};
use crate::resolve::resolve_into;
use crate::sample::{SampleStats, Sampler};
use crate::scene::tf::TransferFunction;
use crate::scene::{Mode, Scene};
use crate::splat::SplatBuffer;
use std::borrow::Cow;
use std::time::Instant;

/// How to run a render (not what to draw: that is the scene).
#[derive(Clone, Copy, Debug, Default)]
pub struct RenderOptions {
    /// Worker threads of a local pool; `None` uses rayon's global pool.
    pub threads: Option<usize>,
}

/// Milliseconds per stage, summed over ensembles.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct StageTimes {
    /// View, plan (per-cell bounds and counts), lookup tables.
    pub prepare: f64,
    /// Prefix sums, buffer clears, particle generation and splatting.
    pub sample_splat: f64,
    /// Subpixels to pixels.
    pub resolve: f64,
}

/// What a render did.
#[derive(Clone, Debug, serde::Serialize)]
pub struct RenderStats {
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
    /// Candidates generated, all ensembles.
    pub candidates: u64,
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
}

/// The colour table of a transfer function, for resolving.
pub fn color_lut(tf: &TransferFunction) -> Lut<3> {
    let p = &tf.rgb_points;
    Lut::new(p[0].0, p[p.len() - 1].0, |s| tf.color(s))
}

/// p_max of a paper-mode scene (0 in physical mode).
fn paper_particles(scene: &Scene, mode: Mode) -> Result<u64> {
    Ok(match mode {
        Mode::Paper => scene.pbvr.particles.ok_or_else(|| Error::Refused("paper mode needs pbvr.particles".into()))?,
        Mode::Physical => 0,
    })
}

/// A frame ready to be sampled: the view, the plan and the tables.
pub struct Renderer<'a> {
    /// The mesh drawn.
    pub mesh: &'a Mesh,
    /// The subpixel view (camera fitted to the mesh).
    pub view: View,
    /// Per-cell plan (borrowed from a [`PlanCache`] in paper mode with [`Renderer::with_cache`]).
    pub plan: Cow<'a, Plan>,
    /// Scalar source.
    pub scalars: Scalars<'a>,
    /// Paper: opacity; physical: extinction.
    pub weight: Lut<1>,
    /// Colour table.
    pub colors: Lut<3>,
    /// Background.
    pub background: [f32; 3],
    /// Seed.
    pub seed: u32,
    /// Depth enhancement at resolve.
    pub depth_enhancement: bool,
}

impl<'a> Renderer<'a> {
    /// Prepares a frame of `scene` (its field looked up in `mesh`, the camera fitted to the mesh).
    pub fn new(mesh: &'a Mesh, scene: &Scene, field: &'a crate::mesh::Field) -> Result<Renderer<'a>> {
        Renderer::build(mesh, scene, field, |view, scalars, mode, particles| {
            let p = &scene.pbvr;
            let plan = Plan::new(mesh, scalars, &scene.transfer_function, view, mode, particles, p.skip_threshold)?;
            Ok(Cow::Owned(plan))
        })
    }

    /// The view-independent plan of `scene` for [`Renderer::with_cache`] (every view of the same
    /// mesh, field, opacity transfer function, mode, p_max and skip threshold can share it).
    pub fn plan_cache(mesh: &Mesh, scene: &Scene, field: &crate::mesh::Field) -> Result<PlanCache> {
        let p = &scene.pbvr;
        let mode = p.effective_mode();
        let scalars = Scalars::of(field, p.nonfinite_transparent)?;
        let particles = paper_particles(scene, mode)?;
        PlanCache::new(mesh, scalars, &scene.transfer_function, mode, particles, p.skip_threshold)
    }

    /// Like [`Renderer::new`], the view-independent part of the plan taken from `cache` (made by
    /// [`Renderer::plan_cache`] for the same mesh, field and settings; refused otherwise). Paper
    /// mode borrows the cached plan and does no per-cell work for the view: off-screen cells are
    /// sampled too (their particles fall off the splat, so the picture is bit-identical to
    /// [`Renderer::new`]'s) and the plan's `cells_culled` is 0. Physical mode plans the view from
    /// the cached per-cell extinction bounds.
    pub fn with_cache(
        mesh: &'a Mesh,
        scene: &Scene,
        field: &'a crate::mesh::Field,
        cache: &'a PlanCache,
    ) -> Result<Renderer<'a>> {
        Renderer::build(mesh, scene, field, |view, scalars, mode, particles| {
            let tf = &scene.transfer_function;
            if !cache.matches(mesh, scalars, tf, mode, particles, scene.pbvr.skip_threshold) {
                return Err(Error::Refused("the plan cache was made for another mesh, field or settings".into()));
            }
            Ok(match cache.paper_plan() {
                Some(p) => Cow::Borrowed(p),
                None => Cow::Owned(cache.plan(mesh, view)?),
            })
        })
    }

    fn build(
        mesh: &'a Mesh,
        scene: &Scene,
        field: &'a crate::mesh::Field,
        plan: impl FnOnce(&View, Scalars<'a>, Mode, u64) -> Result<Cow<'a, Plan>>,
    ) -> Result<Renderer<'a>> {
        let p = &scene.pbvr;
        let mode = p.effective_mode();
        let scalars = Scalars::of(field, p.nonfinite_transparent)?;
        let mut camera = scene.camera;
        camera.fit_clipping(&mesh.bounds);
        let view = View::new(&camera, p.subpixel_level);
        let tf = &scene.transfer_function;
        let particles = paper_particles(scene, mode)?;
        let plan = plan(&view, scalars, mode, particles)?;
        let total = plan.expected_total * p.ensembles as f64;
        if !(total <= MAX_CANDIDATES) {
            return Err(Error::Refused(format!(
                "this frame needs {total:.3e} candidates ({} ensembles), more than the cap of {MAX_CANDIDATES:e}",
                p.ensembles
            )));
        }
        let o = &tf.opacity_points;
        let (lo, hi) = (o[0].0, o[o.len() - 1].0);
        let weight = match mode {
            Mode::Paper => Lut::new(lo, hi, |s| [tf.opacity(s)]),
            Mode::Physical => Lut::new(lo, hi, |s| [tf.extinction(s)]),
        };
        Ok(Renderer {
            mesh,
            view,
            plan,
            scalars,
            weight,
            colors: color_lut(tf),
            background: scene.background.map(|c| c as f32),
            seed: p.seed,
            depth_enhancement: p.depth_enhancement,
        })
    }

    /// What a frame of `scene` with this renderer did: settings, plan counts, particle counts, times.
    pub fn stats(
        &self,
        scene: &Scene,
        ensembles: u32,
        layers: u32,
        st: SampleStats,
        stages: StageTimes,
        frame_ms: f64,
    ) -> RenderStats {
        let ps = &self.plan.stats;
        let cam = &scene.camera;
        RenderStats {
            mode: self.plan.mode,
            width: cam.width,
            height: cam.height,
            subpixel_level: self.view.level,
            ensembles,
            layers,
            seed: self.seed,
            particles: if self.plan.mode == Mode::Paper { scene.pbvr.particles } else { None },
            cells_total: ps.cells_total,
            cells_sampled: ps.cells_sampled,
            cells_skipped: ps.cells_skipped,
            cells_culled: ps.cells_culled,
            cells_near_clipped: ps.cells_near_clipped,
            candidates_expected: self.plan.expected_total,
            candidates: st.candidates,
            accepted: st.accepted,
            drawn: st.drawn,
            stages_ms: stages,
            frame_ms,
            candidates_per_s: st.candidates as f64 / (frame_ms * 1e-3).max(1e-9),
            threads: rayon::current_num_threads(),
        }
    }

    /// A buffer of the right size for this frame.
    pub fn buffer(&self) -> Result<SplatBuffer> {
        SplatBuffer::new(self.view.width, self.view.height)
    }

    /// Samples and splats ensemble `ensemble` into `buffer` (which is not cleared).
    pub fn splat(&self, ensemble: u32, buffer: &impl crate::splat::layers::SplatTarget) -> SampleStats {
        let offsets = self.plan.offsets(self.seed, ensemble);
        let sampler =
            Sampler { mesh: self.mesh, scalars: self.scalars, view: &self.view, weight: &self.weight, seed: self.seed };
        sampler.sample_splat(&self.plan, &offsets, ensemble, buffer)
    }

    /// Resolves `buffer` with colour table `colors`, adding `weight` × the picture into `acc`.
    pub fn resolve_into(&self, buffer: &SplatBuffer, colors: &Lut<3>, weight: f32, acc: &mut Picture) {
        resolve_into(buffer, self.view.level, colors, self.background, self.depth_enhancement, weight, &mut acc.pixels);
    }
}

/// Renders `scene` of `mesh`: the picture and what it took.
pub fn render(mesh: &Mesh, scene: &Scene, options: &RenderOptions) -> Result<(Picture, RenderStats)> {
    match options.threads {
        None => render_here(mesh, scene),
        Some(t) => {
            if t == 0 || t > 4096 {
                return Err(Error::Refused(format!("threads must be in 1..=4096, got {t}")));
            }
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(t)
                .build()
                .map_err(|e| Error::Refused(format!("cannot start {t} threads: {e}")))?;
            pool.install(|| render_here(mesh, scene))
        }
    }
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

fn render_here(mesh: &Mesh, scene: &Scene) -> Result<(Picture, RenderStats)> {
    if scene.pbvr.layers > 1 {
        return crate::superimpose::render_layered(mesh, scene);
    }
    let t0 = Instant::now();
    let field = mesh.field(&scene.field)?;
    let r = Renderer::new(mesh, scene, &field)?;
    let mut buffer = r.buffer()?;
    let mut stages = StageTimes { prepare: ms(t0), ..Default::default() };
    let cam = &scene.camera;
    let mut pic = Picture::filled(cam.width, cam.height, [0.0; 3]);
    let ens = scene.pbvr.ensembles.max(1);
    let mut st = SampleStats::default();
    for e in 0..ens {
        let t = Instant::now();
        if e > 0 {
            buffer.clear_streaming();
        }
        st = st + r.splat(e, &buffer);
        stages.sample_splat += ms(t);
        let t = Instant::now();
        r.resolve_into(&buffer, &r.colors, 1.0 / ens as f32, &mut pic);
        stages.resolve += ms(t);
    }
    let frame_ms = ms(t0);
    let stats = r.stats(scene, ens, 1, st, stages, frame_ms);
    Ok((pic, stats))
}

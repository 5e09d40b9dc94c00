//! The frame loop: a [`Frame`] renders scenes of a mesh again and again
//! (camera moves, colour-only and opacity edits, field switches, ensembles,
//! layers) and keeps what a next frame can reuse — the view-independent plan
//! cache, the lookup tables, a derived field (vector magnitude or component)
//! and, through its backend, the subpixel buffers. Everything that draws
//! particles goes through it: [`crate::render`], `pbvr render`, `pbvr bench`,
//! 3D superimposing, the viewer, the Python bindings and MPI ranks.
//!
//! Per frame: the scene's density is scaled for K layers (3D superimposing,
//! [`crate::superimpose`]), the plan cache and tables are rebuilt only when
//! their inputs changed, the view is fitted to the mesh and planned (on the
//! host, unless the backend plans views on its device), and the backend draws
//! all ensembles into its running picture in one call, which ends in the
//! caller's pixels or stays with the backend (a window shows it from there).

use crate::backend::{Backend, CpuBackend, Draw, Output};
use crate::error::{Error, Result};
use crate::mesh::{Field, Mesh};
use crate::picture::Picture;
use crate::prepare::gradient::{gradient_floor2, Gradients};
use crate::prepare::lighting::FrameShading;
use crate::prepare::{Control, Lut, PlanCache, Prepared, Progress, Scalars, View, MAX_CANDIDATES};
use crate::scene::shading::{NormalsKind, Shading};
use crate::scene::tf::TransferFunction;
use crate::scene::{Mode, Scene};
use crate::stats::{FrameAllocs, RenderStats, StageTimes};
use crate::superimpose::{density_factor, scaled_scene};
use std::borrow::Cow;
use web_time::Instant;

/// What the lookup tables were made from.
#[derive(Clone, Debug, PartialEq)]
struct TablesKey {
    rgb_points: Vec<(f64, [f64; 3])>,
    opacity_points: Vec<(f64, f64)>,
    unit_distance: f64,
    mode: Mode,
}

/// The transfer function tabulated for the hot loops.
struct Tables {
    key: TablesKey,
    weight: Lut<1>,
    colors: Lut<3>,
}

/// What shading's gradients were made from: the field's values, the mesh, the kind of normals.
type GradientsKey = ((usize, usize, bool), (usize, usize), NormalsKind);

/// The colour table of a transfer function, for resolving.
pub fn color_lut(tf: &TransferFunction) -> Lut<3> {
    let p = &tf.rgb_points;
    Lut::new(p[0].0, p[p.len() - 1].0, |s| tf.color(s))
}

/// The acceptance weight table: paper mode the opacity a(s), physical the extinction τ(s).
pub fn weight_lut(tf: &TransferFunction, mode: Mode) -> Lut<1> {
    let o = &tf.opacity_points;
    let (lo, hi) = (o[0].0, o[o.len() - 1].0);
    match mode {
        Mode::Paper => Lut::new(lo, hi, |s| [tf.opacity(s)]),
        Mode::Physical => Lut::new(lo, hi, |s| [tf.extinction(s)]),
    }
}

/// p_max of a paper-mode scene (0 in physical mode).
fn paper_particles(scene: &Scene, mode: Mode) -> Result<u64> {
    Ok(match mode {
        Mode::Paper => scene.pbvr.particles.ok_or_else(|| Error::Refused("paper mode needs pbvr.particles".into()))?,
        Mode::Physical => 0,
    })
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Paper mode's V_grid of `scene` over `mesh` as a frame computes it (layers' density scaling
/// applied; 0 when every cell is skipped, and 0 in physical mode): a distributed renderer sums
/// this over the pieces and hands the total to [`Frame::set_visible_volume`].
pub fn scene_visible_volume(mesh: &Mesh, scene: &Scene) -> Result<f64> {
    let scaled: Cow<Scene> =
        if scene.pbvr.layers.max(1) > 1 { Cow::Owned(scaled_scene(scene)?) } else { Cow::Borrowed(scene) };
    let p = &scaled.pbvr;
    if p.effective_mode() != Mode::Paper {
        return Ok(0.0);
    }
    let field = mesh.field(scaled.opacity_field())?;
    let scalars = Scalars::of(&field, p.nonfinite_transparent)?;
    Ok(crate::prepare::visible_volume_sum(mesh, scalars, &scaled.transfer_function, p.skip_threshold))
}

/// Field `name` of `mesh`: borrowed, or (a magnitude, a component) derived once into `slot`
/// and kept there for the mesh `mesh_id`.
fn kept_field<'m>(
    slot: &'m mut Option<((usize, usize), Field)>,
    mesh: &'m Mesh,
    mesh_id: (usize, usize),
    name: &str,
) -> Result<&'m Field> {
    match mesh.field(name)? {
        Cow::Borrowed(f) => Ok(f),
        Cow::Owned(f) => {
            let fresh = !matches!(slot, Some((id, d)) if *id == mesh_id && d.name == f.name);
            if fresh {
                *slot = Some((mesh_id, f));
            }
            match slot {
                Some((_, d)) => Ok(d),
                None => Err(Error::Internal("derived field not kept".into())),
            }
        }
    }
}

/// A reusable frame on backend `B` (the CPU by default).
pub struct Frame<B: Backend = CpuBackend> {
    backend: B,
    cache: Option<PlanCache>,
    cache_ms: f64,
    tables: Option<Tables>,
    /// A derived field (magnitude, component) kept with the mesh identity it came from: the
    /// opacity field's, and the colour field's when it is another.
    derived: Option<((usize, usize), Field)>,
    derived_color: Option<((usize, usize), Field)>,
    /// Shading's gradients of the opacity field and their floor, with what they were made from
    /// (the field's identity, the mesh's, the kind of normals).
    gradients: Option<(GradientsKey, Gradients, f32)>,
    /// Paper mode: draw every view from the cached view-independent plan (no per-view cell work;
    /// off-screen cells are sampled too and their particles dropped at the splat, so the
    /// picture is the same bit for bit, and `cells_culled` is 0). Off (cull per view) by default;
    /// the bench and the viewer turn it on. A grid's frames always do: its per-view plan would
    /// take 48 bytes a visible tetrahedron, which its mesh does not (`crate::mesh::GridTets`).
    pub reuse_paper_plan: bool,
    /// The scene of the last frame drawn (for [`Frame::recolor_into`]).
    last: Option<Scene>,
    /// Paper mode's V_grid when given ([`Frame::set_visible_volume`]).
    visible_volume: Option<f64>,
}

impl<B: Backend> Frame<B> {
    /// A frame drawing with `backend`; nothing is built before the first render.
    pub fn new(backend: B) -> Frame<B> {
        Frame {
            backend,
            cache: None,
            cache_ms: 0.0,
            tables: None,
            derived: None,
            derived_color: None,
            gradients: None,
            reuse_paper_plan: false,
            last: None,
            visible_volume: None,
        }
    }

    /// The backend.
    pub fn backend(&self) -> &B {
        &self.backend
    }

    /// The backend, mutably.
    pub fn backend_mut(&mut self) -> &mut B {
        &mut self.backend
    }

    /// The backend back, the frame's caches dropped (a viewer opening another mesh keeps
    /// its device).
    pub fn into_backend(self) -> B {
        self.backend
    }

    /// Gives paper mode's V_grid (Eq. 1) for the frames to come instead of computing it from
    /// the mesh: `Some(total)` when the mesh is one piece of a larger one (the sum of
    /// [`scene_visible_volume`] over the pieces), `None` (the default) to compute it.
    pub fn set_visible_volume(&mut self, v_grid: Option<f64>) {
        self.visible_volume = v_grid;
    }

    /// Milliseconds the last rebuild of the plan cache took (0 before the first frame).
    pub fn plan_cache_ms(&self) -> f64 {
        self.cache_ms
    }

    /// Renders `scene` of `mesh` into a new picture.
    pub fn render(&mut self, mesh: &Mesh, scene: &Scene) -> Result<(Picture, RenderStats)> {
        let mut pic = Picture::filled(scene.camera.width, scene.camera.height, [0.0; 3]);
        let stats = self.render_into(mesh, scene, Control::default(), &mut pic)?;
        Ok((pic, stats))
    }

    /// Prepares the frame of `scene` (plan, tables, view) as [`Frame::render`] would, and hands
    /// it to `f` without drawing (benchmarks, tests, tools that drive a backend themselves).
    pub fn inspect<R>(&mut self, mesh: &Mesh, scene: &Scene, f: impl FnOnce(&Prepared<'_>) -> R) -> Result<R> {
        self.with_frame(mesh, scene, Control::default(), |frame, _, _| Ok(f(frame)))
    }

    /// Renders `scene` of `mesh` into the caller's picture (resized to the scene's image if it
    /// differs), with `control`'s hooks (cancel, progress, allocation probe).
    pub fn render_into(
        &mut self,
        mesh: &Mesh,
        scene: &Scene,
        control: Control<'_>,
        out: &mut Picture,
    ) -> Result<RenderStats> {
        let (width, height) = (scene.camera.width, scene.camera.height);
        if out.width != width || out.height != height {
            *out = Picture::filled(width, height, [0.0; 3]);
        }
        self.draw(mesh, scene, control, None, Output::Host(&mut out.pixels))
    }

    /// Progressive refinement: draws only ensemble `ensemble` of `scene` (its own random
    /// streams, as the `ensemble`-th of a multi-ensemble render) and adds `weight` × its picture
    /// into `acc`, which must already have the scene's image size. Summing ensembles `0..n` with
    /// weight 1 and dividing by `n` gives [`Frame::render_into`]'s picture of the scene with
    /// `pbvr.ensembles = n` (up to f32 rounding). The scene's own `ensembles` is ignored.
    pub fn accumulate_into(
        &mut self,
        mesh: &Mesh,
        scene: &Scene,
        ensemble: u32,
        weight: f32,
        control: Control<'_>,
        acc: &mut Picture,
    ) -> Result<RenderStats> {
        if acc.width != scene.camera.width || acc.height != scene.camera.height {
            return Err(Error::Refused(format!(
                "accumulating a {}x{} frame into a {}x{} picture",
                scene.camera.width, scene.camera.height, acc.width, acc.height
            )));
        }
        self.draw(mesh, scene, control, Some(Draw::add(ensemble, weight)), Output::Host(&mut acc.pixels))
    }

    /// Draws `draw` of `scene` (`None`: the whole frame, all of the scene's ensembles, from a
    /// fresh picture) into the backend's running picture, which ends in `out`: the caller's
    /// pixels (W × H), or left with the backend ([`Output::Resident`]: a window shows it from
    /// the device; [`Backend::read_picture`] reads it).
    pub fn draw(
        &mut self,
        mesh: &Mesh,
        scene: &Scene,
        control: Control<'_>,
        draw: Option<Draw>,
        mut out: Output<'_>,
    ) -> Result<RenderStats> {
        let again = match &mut out {
            Output::Host(acc) => Output::Host(acc),
            Output::Resident => Output::Resident,
        };
        match self.draw_once(mesh, scene, control, draw.clone(), again) {
            Err(e) if self.backend.fall_back(&e) => self.draw_once(mesh, scene, control, draw, out),
            r => r,
        }
    }

    fn draw_once(
        &mut self,
        mesh: &Mesh,
        scene: &Scene,
        control: Control<'_>,
        draw: Option<Draw>,
        out: Output<'_>,
    ) -> Result<RenderStats> {
        let t0 = Instant::now();
        let a0 = control.allocations();
        let (width, height) = (scene.camera.width, scene.camera.height);
        let whole = draw.is_none();
        self.last = None;
        let stats = self.with_frame(mesh, scene, control, |frame, backend, ensembles| {
            let draw = draw.unwrap_or_else(|| Draw::frame(ensembles));
            let mut stages = StageTimes { prepare: ms(t0), ..Default::default() };
            let mut allocations = FrameAllocs { prepare: control.allocations() - a0, ..Default::default() };
            let d = backend.draw(frame, &draw, out)?;
            stages.count_prefix = d.count_ms;
            stages.generate_splat = d.generate_splat_ms;
            stages.resolve = d.resolve_ms;
            allocations.count = d.allocs.count;
            allocations.generate_splat = d.allocs.generate_splat;
            allocations.resolve = d.allocs.resolve;
            stages.sample_splat = stages.count_prefix + stages.generate_splat;
            let frame_ms = ms(t0);
            // The plan's counts: the device's when it planned the view, else the host's.
            let (ps, expected_total) = match (&d.plan, &frame.plan) {
                (Some(p), _) => (p.stats, p.expected_total),
                (None, Some(plan)) => (plan.stats, plan.expected_total),
                (None, None) => (Default::default(), 0.0),
            };
            let ps = &ps;
            let mode = frame.mode();
            let mut device = d.device;
            if !backend.plans_views() {
                // A host-planning backend's host time includes the frame loop's own preparation.
                device.host_ms += stages.prepare;
            }
            Ok(RenderStats {
                backend: backend.capabilities().name,
                mode,
                width,
                height,
                subpixel_level: frame.view.level,
                ensembles: draw.ensembles.len() as u32,
                layers: frame.layers,
                seed: frame.seed,
                particles: if mode == Mode::Paper { scene.pbvr.particles } else { None },
                cells_total: ps.cells_total,
                cells_sampled: ps.cells_sampled,
                cells_skipped: ps.cells_skipped,
                cells_culled: ps.cells_culled,
                cells_near_clipped: ps.cells_near_clipped,
                candidates_expected: expected_total,
                cells_split: ps.cells_split,
                pieces: ps.pieces,
                candidates_clipped: ps.candidates_clipped,
                visible_volume_fraction: if ps.volume_sampled > 0.0 {
                    ps.volume_visible / ps.volume_sampled
                } else {
                    1.0
                },
                candidates: d.sample.candidates,
                candidates_culled: d.sample.culled,
                candidates_off_screen: d.sample.off_screen,
                accepted: d.sample.accepted,
                drawn: d.sample.drawn,
                stages_ms: stages,
                frame_ms,
                candidates_per_s: d.sample.candidates as f64 / (frame_ms * 1e-3).max(1e-9),
                threads: rayon::current_num_threads(),
                allocations,
                device,
                counts_late: d.late,
            })
        })?;
        // A recolour re-resolves the backend's last particles: only a whole one-ensemble
        // render leaves them as ensemble 0 of this scene.
        if whole {
            self.last = Some(scene.clone());
        }
        Ok(stats)
    }

    /// Re-resolves the last frame's particles with `scene`'s colours, background and depth
    /// enhancement (and with shading its lighting: coefficients, light) into `out` (a
    /// colour-only edit: no new particles). Refused unless the last frame had one ensemble and
    /// `scene` differs from it only in those (its opacity, camera, field, knobs and, shaded,
    /// the colour map's span must be the same: otherwise render anew).
    pub fn recolor_into(&mut self, mesh: &Mesh, scene: &Scene, out: &mut Picture) -> Result<f64> {
        let (width, height) = (scene.camera.width, scene.camera.height);
        if out.width != width || out.height != height {
            *out = Picture::filled(width, height, [0.0; 3]);
        }
        self.recolor(mesh, scene, Output::Host(&mut out.pixels))
    }

    /// [`Frame::recolor_into`] with the running picture left where `out` says (the caller's
    /// pixels, or resident with the backend).
    pub fn recolor(&mut self, mesh: &Mesh, scene: &Scene, out: Output<'_>) -> Result<f64> {
        let same = self.last.as_ref().is_some_and(|last| {
            let mut a = last.clone();
            let mut b = scene.clone();
            for s in [&mut a, &mut b] {
                // With shading the particles carry colour table indices: the table's span stays.
                let p = &s.transfer_function.rgb_points;
                let span = match (s.shading.enabled, p.first(), p.last()) {
                    (true, Some(lo), Some(hi)) => vec![(lo.0, [0.0; 3]), (hi.0, [0.0; 3])],
                    _ => Vec::new(),
                };
                s.transfer_function.rgb_points = span;
                s.background = [0.0; 3];
                s.pbvr.depth_enhancement = false;
                // The lighting is applied at resolve; only on/off and the normals change particles.
                let sh = s.shading;
                s.shading = Shading { enabled: sh.enabled, normals: sh.normals, ..Shading::default() };
            }
            a.pbvr.ensembles == 1 && a == b
        });
        if !same {
            return Err(Error::Refused(
                "a recolour needs the last frame's scene with one ensemble, differing only in colours, \
                 background or depth enhancement: render anew"
                    .into(),
            ));
        }
        self.with_frame(mesh, scene, Control::default(), |frame, backend, _| backend.resolve_last(frame, 1.0, out))
    }

    /// Prepares the frame of `scene` and calls `f` with it, the backend and the ensemble count.
    fn with_frame<R>(
        &mut self,
        mesh: &Mesh,
        scene: &Scene,
        control: Control<'_>,
        f: impl FnOnce(&Prepared<'_>, &mut B, u32) -> Result<R>,
    ) -> Result<R> {
        let (width, height) = (scene.camera.width, scene.camera.height);
        let layers = scene.pbvr.layers.max(1);
        let scaled: Cow<Scene> = if layers > 1 { Cow::Owned(scaled_scene(scene)?) } else { Cow::Borrowed(scene) };
        let s: &Scene = &scaled;
        let p = &s.pbvr;
        let mode = p.effective_mode();
        let tf = &s.transfer_function;

        // The fields: borrowed from the mesh, or derived once and kept.
        let mesh_id = mesh.tets.key();
        let (opacity_name, color_name) = (s.opacity_field(), s.color_field());
        let field = kept_field(&mut self.derived, mesh, mesh_id, opacity_name)?;
        let scalars = Scalars::of(field, p.nonfinite_transparent)?;
        let color_scalars = match color_name == opacity_name {
            true => None,
            false => {
                let c = kept_field(&mut self.derived_color, mesh, mesh_id, color_name)?;
                Some(Scalars::of(c, p.nonfinite_transparent)?)
            }
        };
        let particles = paper_particles(s, mode)?;

        // The view-independent plan, rebuilt only when its inputs changed.
        let v_grid = self.visible_volume;
        let fits = |c: &PlanCache| c.matches_with(mesh, scalars, tf, mode, particles, p.skip_threshold, v_grid);
        // Only p_max changed (paper mode): rescale the counts in place instead of rebuilding.
        let same_but_p_max = |c: &PlanCache| {
            mode == Mode::Paper && c.matches_with(mesh, scalars, tf, mode, c.particles(), p.skip_threshold, v_grid)
        };
        if let Some(c) = self.cache.as_mut().filter(|c| !fits(c) && same_but_p_max(c)) {
            let t = Instant::now();
            c.set_paper_particles(mesh, particles)?;
            self.cache_ms = ms(t);
        }
        if !self.cache.as_ref().is_some_and(fits) {
            let t = Instant::now();
            self.cache = None;
            self.cache =
                Some(PlanCache::with_visible_volume(mesh, scalars, tf, mode, particles, p.skip_threshold, v_grid)?);
            self.cache_ms = ms(t);
        }
        let key = TablesKey {
            rgb_points: tf.rgb_points.clone(),
            opacity_points: tf.opacity_points.clone(),
            unit_distance: tf.unit_distance,
            mode,
        };
        if !self.tables.as_ref().is_some_and(|t| t.key == key) {
            self.tables = Some(Tables { weight: weight_lut(tf, mode), colors: color_lut(tf), key });
        }
        if s.shading.enabled {
            let key = (scalars.identity(), mesh_id, s.shading.normals);
            if !self.gradients.as_ref().is_some_and(|g| g.0 == key) {
                // Made before the old ones are dropped: caches keyed by the gradients' address
                // (kept particles, the GPU's resident copy) never see a reused one.
                let g = Gradients::of(mesh, scalars, s.shading.normals);
                self.gradients = Some((key, g, gradient_floor2(mesh, field.min, field.max)));
            }
        }
        let (Some(cache), Some(tables)) = (&self.cache, &self.tables) else {
            return Err(Error::Internal("plan cache or tables missing after building them".into()));
        };

        let mut camera = s.camera;
        camera.fit_clipping(&mesh.bounds);
        let view = View::new(&camera, p.subpixel_level);
        let shading = match (&self.gradients, s.shading.enabled) {
            (Some((_, g, floor)), true) => {
                Some(FrameShading::new(&s.shading, &camera, p.subpixel_level, tables.colors.table(), g, *floor))
            }
            _ => None,
        };
        // The view's plan on the host, unless the backend plans views itself.
        let reuse = self.reuse_paper_plan || !mesh.tets.is_listed();
        let plan = match (self.backend.plans_views(), cache.paper_plan(), reuse) {
            (true, _, _) => None,
            (false, Some(plan), true) => Some(Cow::Borrowed(plan)),
            (false, _, _) => Some(Cow::Owned(cache.plan(mesh, &view)?)),
        };
        let ensembles = p.ensembles.max(1);
        // Candidates of the frame: the host plan's, or paper mode's view-independent count
        // (a device that plans physical views checks its own).
        let per_ensemble = match (&plan, cache.paper_plan()) {
            (Some(plan), _) => plan.expected_total,
            (None, Some(paper)) => paper.expected_total,
            (None, None) => 0.0,
        };
        let total = per_ensemble * ensembles as f64;
        if !(total <= MAX_CANDIDATES) {
            return Err(Error::Refused(format!(
                "this frame needs {total:.3e} candidates ({ensembles} ensembles), more than the cap of {MAX_CANDIDATES:e}"
            )));
        }
        let progress = Progress { total, ..Default::default() };
        let frame = Prepared {
            mesh,
            view,
            plan,
            cache,
            scalars,
            color_scalars,
            weight: &tables.weight,
            colors: &tables.colors,
            shading,
            background: s.background.map(|c| c as f32),
            seed: p.seed,
            depth_enhancement: p.depth_enhancement,
            layers,
            beta: (1.0 / density_factor(layers)) as f32,
            width,
            height,
            control,
            progress: &progress,
        };
        f(&frame, &mut self.backend, ensembles)
    }
}

//! The viewer's engine, apart from any window: the mesh (or the volumes of a
//! series), the scene being edited, the frame loop on the chosen backend, the
//! frame-budget controller, and progressive refinement.
//!
//! Each [`Session::step`] draws one frame. While the camera or the transfer
//! function changes, a frame is one ensemble at the knobs the controller chose
//! (the budgeted image). While they rest, each step adds one more ensemble of
//! the same frame (independent random streams, `Frame::accumulate_into`) to an
//! f32 sum, up to [`Session::max_ensembles`]; the shown picture is the sum over
//! the count, so the noise falls as 1/√n. Any interaction restarts from the
//! budgeted image. [`Session::rest_scene`] is the scene whose `pbvr render`
//! gives the shown picture.
//!
//! On the GPU backend a window makes the session resident ([`Session::set_resident`]):
//! each frame stays on the device (`Output::Resident`), presented into the backend's
//! texture that the window samples, with no wait and no read-back; the host copy of the
//! picture is read only when asked for ([`Session::read_picture`]: screenshots, saved
//! scenes' checks).

use crate::controller::{Controller, Knobs, Limits, Measurement};
use anyhow::{bail, Context, Result};
use pbvr_core::backend::{Backend, CpuBackend, Draw, Output};
use pbvr_core::{Control, Frame, Mesh, Mode, Picture, RenderStats, Scene};
use pbvr_gpu::GpuBackend;
use std::path::PathBuf;
use std::sync::Arc;

/// Smallest p_max the controller goes down to.
pub const MIN_PARTICLES: u64 = 20_000;
/// Smallest render resolution scale (physical mode).
pub const MIN_SCALE: f64 = 0.25;

/// One loaded volume: a mesh and the file it came from.
#[derive(Clone)]
pub struct Volume {
    /// The mesh.
    pub mesh: Arc<Mesh>,
    /// Its file (for saved scenes), if it came from one.
    pub path: Option<PathBuf>,
    /// Its time in a series (0 otherwise).
    pub time: f64,
}

/// What one step did.
#[derive(Clone, Debug)]
pub struct StepInfo {
    /// Whether the step drew particles (false once the ensemble limit is reached at rest).
    pub drew: bool,
    /// The knobs of the shown picture.
    pub knobs: Knobs,
    /// Ensembles accumulated in the shown picture.
    pub ensembles: u32,
    /// Whether this was a rest step (accumulating).
    pub rest: bool,
    /// The backend's statistics of the drawn ensemble (when it drew).
    pub stats: Option<RenderStats>,
}

/// The viewer's state apart from the window.
pub struct Session {
    volumes: Vec<Volume>,
    current: usize,
    /// The scene being viewed: its camera and transfer function are edited; its `pbvr` block
    /// is the quality the controller never exceeds.
    pub scene: Scene,
    frame: Frame<Box<dyn Backend>>,
    /// The frame-budget controller.
    pub controller: Controller,
    /// Most ensembles accumulated at rest.
    pub max_ensembles: u32,
    sum: Picture,
    shown: Picture,
    ensembles: u32,
    /// The knobs of the accumulated picture.
    knobs: Knobs,
    dirty: bool,
    /// Candidates and subpixels of the last budgeted frame, waiting for its measured time.
    pending: Option<(f64, f64)>,
    /// Frames stay with the backend (a window shows the GPU's texture).
    resident: bool,
    /// The host copy `shown` is older than the resident picture.
    stale: bool,
    /// Resident pictures made so far (draws and recolours): a read asked for without
    /// waiting ([`Session::request_picture`]) is of the one numbered here, at this scale.
    generation: u64,
    requested: Option<Requested>,
    /// The size of the last resident picture drawn (what a read of the device's gives).
    drawn_size: (u32, u32),
    /// Pictures the host copy `shown` has held (a window showing host copies uploads anew
    /// when this changes).
    host_generation: u64,
}

/// A picture read asked for without waiting: of which resident picture, at what scale and size.
#[derive(Clone, Copy, Debug)]
struct Requested {
    generation: u64,
    scale: f32,
    size: (u32, u32),
}

/// The start knobs: at most 1 M particles and level 2, so the first frame is quick.
fn start_knobs(scene: &Scene) -> Knobs {
    let level = scene.pbvr.subpixel_level.clamp(1, 2);
    match scene.pbvr.effective_mode() {
        Mode::Paper => Knobs { particles: scene.pbvr.particles.map(|p| p.min(1_000_000)), level, scale: 1.0 },
        Mode::Physical => Knobs { particles: None, level, scale: 0.5 },
    }
}

/// Adds the derived fields `derived` to `v`'s mesh unless it holds them already (a mesh
/// shared with another volume list is copied first).
pub fn derive_volume(v: &mut Volume, derived: &pbvr_core::derive::DerivedFields) -> Result<()> {
    Ok(pbvr_core::derive::apply_shared(&mut v.mesh, derived)?)
}

/// The whole scene of `spec` (a scene file's blocks; the rest take the mesh's defaults, with
/// `cells_in` the cells its file had) for volume `v`, whose file becomes the scene's mesh; `v`
/// gains the scene's derived fields. A scene file opened or set beside a mesh (the web page's
/// `?scene=`, the notebook widget's scene) becomes the session's scene through this.
pub fn scene_for(v: &mut Volume, mut spec: pbvr_core::scene::SceneSpec, cells_in: usize) -> Result<Scene> {
    spec.mesh = v.path.clone();
    derive_volume(v, &spec.derived_fields)?;
    let (mut scene, _) = spec.complete(&v.mesh, cells_in, None)?;
    scene.mesh = v.path.clone();
    Ok(scene)
}

impl Session {
    /// A session showing `scene` of the first of `volumes` on `backend`, holding `target_ms`.
    pub fn new(mut volumes: Vec<Volume>, scene: Scene, backend: Box<dyn Backend>, target_ms: f64) -> Result<Session> {
        if volumes.is_empty() {
            bail!("nothing to view: no mesh");
        }
        for v in &mut volumes {
            derive_volume(v, &scene.derived_fields)?;
        }
        if !(target_ms.is_finite() && target_ms > 0.0) {
            bail!("the frame budget must be a positive number of ms, got {target_ms}");
        }
        volumes[0].mesh.field(&scene.field).context("the scene's field")?;
        let p = &scene.pbvr;
        let mode = p.effective_mode();
        let limits = Limits {
            min_particles: MIN_PARTICLES.min(p.particles.unwrap_or(MIN_PARTICLES)),
            max_particles: p.particles.unwrap_or(0),
            max_level: p.subpixel_level.max(1),
            min_scale: MIN_SCALE,
        };
        let size = (scene.camera.width, scene.camera.height);
        let controller = Controller::new(mode, start_knobs(&scene), limits, target_ms, size);
        let mut frame = Frame::new(backend);
        frame.reuse_paper_plan = true;
        let knobs = controller.knobs();
        Ok(Session {
            volumes,
            current: 0,
            scene,
            frame,
            controller,
            max_ensembles: 16,
            sum: Picture::filled(1, 1, [0.0; 3]),
            shown: Picture::filled(1, 1, [0.0; 3]),
            ensembles: 0,
            knobs,
            dirty: true,
            pending: None,
            resident: false,
            stale: false,
            generation: 0,
            requested: None,
            drawn_size: (0, 0),
            host_generation: 0,
        })
    }

    /// Keeps each frame on the device when the backend is the GPU's (a window then shows
    /// [`Session::texture`]); returns whether the session is resident now. Other backends
    /// stay as they are (the picture in host memory).
    pub fn set_resident(&mut self, on: bool) -> bool {
        let gpu = self.frame.backend_mut().as_any_mut().downcast_mut::<GpuBackend>().is_some();
        self.resident = on && gpu;
        self.dirty = true;
        self.resident
    }

    /// Sets what the GPU backend tells when a read-back started without waiting has come
    /// back (`pbvr_gpu::GpuBackend::set_waker`): a window beside the device sleeps until
    /// then. Returns false (and keeps nothing) when the backend is not the GPU's.
    pub fn set_waker(&mut self, waker: Option<pbvr_gpu::Waker>) -> bool {
        match self.frame.backend_mut().as_any_mut().downcast_mut::<GpuBackend>() {
            Some(g) => {
                g.set_waker(waker);
                true
            }
            None => false,
        }
    }

    /// Whether frames stay on the device.
    pub fn resident(&self) -> bool {
        self.resident
    }

    /// The texture the resident frames are presented into and its size (the last frame's),
    /// when the session is resident and has drawn.
    pub fn texture(&mut self) -> Option<(&eframe::wgpu::TextureView, (u32, u32))> {
        if !self.resident {
            return None;
        }
        let size = (self.shown.width, self.shown.height);
        let gpu = self.frame.backend_mut().as_any_mut().downcast_mut::<GpuBackend>()?;
        Some((gpu.texture(size.0, size.1).0, size))
    }

    /// The mesh shown now.
    pub fn mesh(&self) -> &Arc<Mesh> {
        &self.volumes[self.current].mesh
    }

    /// The name of the backend that draws (`cpu`, `gpu`, ...).
    pub fn backend_name(&self) -> String {
        self.frame.backend().capabilities().name
    }

    /// The loaded volumes.
    pub fn volumes(&self) -> &[Volume] {
        &self.volumes
    }

    /// Index of the volume shown.
    pub fn current(&self) -> usize {
        self.current
    }

    /// Adds a volume (a series member loaded in the background), with the scene's derived
    /// fields.
    pub fn add_volume(&mut self, mut v: Volume) -> Result<()> {
        derive_volume(&mut v, &self.scene.derived_fields)?;
        self.volumes.push(v);
        Ok(())
    }

    /// Replaces the scene's derived fields by `derived` on every volume (docs/scene.md); the
    /// picture restarts. On an error (a bad expression, a missing name) nothing changes.
    pub fn set_derived_fields(&mut self, derived: pbvr_core::derive::DerivedFields) -> Result<()> {
        let old = self.scene.derived_fields.clone();
        for i in 0..self.volumes.len() {
            if let Err(e) = derive_volume(&mut self.volumes[i], &derived) {
                for v in &mut self.volumes[..i] {
                    derive_volume(v, &old)?;
                }
                return Err(e).with_context(|| format!("volume {i}"));
            }
        }
        if let Err(e) = self.volumes[self.current].mesh.field(&self.scene.field) {
            for v in &mut self.volumes {
                derive_volume(v, &old)?;
            }
            return Err(e).context("the field drawn");
        }
        self.scene.derived_fields = derived;
        self.dirty = true;
        Ok(())
    }

    /// Shows volume `i` (its field must exist); the picture restarts.
    pub fn show_volume(&mut self, i: usize) -> Result<()> {
        let Some(v) = self.volumes.get(i) else { bail!("no volume {i} (have {})", self.volumes.len()) };
        v.mesh.field(&self.scene.field).with_context(|| format!("volume {i}"))?;
        if i != self.current {
            self.current = i;
            self.dirty = true;
        }
        Ok(())
    }

    /// The shown picture (the accumulated sum over the ensemble count) as last copied to the
    /// host: on a resident session only what [`Session::read_picture`] last read.
    pub fn picture(&self) -> &Picture {
        &self.shown
    }

    /// The shown picture, read back from the device first when the session is resident
    /// (one read-back of the 8-bit picture).
    pub fn read_picture(&mut self) -> Result<&Picture> {
        if self.resident && self.stale {
            let scale = 1.0 / self.ensembles.max(1) as f32;
            self.frame.backend_mut().read_picture(scale, &mut self.shown.pixels).context("reading the picture back")?;
            self.stale = false;
            self.host_generation += 1;
        }
        Ok(&self.shown)
    }

    /// Whether the device is still drawing an earlier resident frame (the GPU backend's
    /// `frames_in_flight`): a window on another device (the browser's) draws the next frame
    /// only when it is not, so the measured time is the device's and the queue never runs ahead.
    pub fn device_busy(&mut self) -> bool {
        self.resident
            && self
                .frame
                .backend_mut()
                .as_any_mut()
                .downcast_mut::<GpuBackend>()
                .is_some_and(|g| g.frames_in_flight() > 0)
    }

    /// Pictures the host copy ([`Session::picture`]) has held so far: a window that shows host
    /// copies uploads again when this changes.
    pub fn host_generation(&self) -> u64 {
        self.host_generation
    }

    /// Whether the host copy is older than the device's picture (a resident session that drew
    /// since the last read).
    pub fn host_stale(&self) -> bool {
        self.resident && self.stale
    }

    /// Whether a read asked for with [`Session::request_picture`] is on its way.
    pub fn picture_requested(&self) -> bool {
        self.requested.is_some()
    }

    /// Asks for the shown picture without waiting on the device (the browser, where nothing
    /// may block): [`Session::poll_picture`] gives it once it has come back. A host session
    /// has it already.
    pub fn request_picture(&mut self) -> Result<()> {
        // One read at a time: one on its way serves this request too (a newer picture drawn
        // meanwhile is asked for once it has come).
        if self.resident && self.stale && self.requested.is_none() {
            let scale = 1.0 / self.ensembles.max(1) as f32;
            self.frame.backend_mut().request_picture(scale).context("reading the picture back")?;
            self.requested = Some(Requested { generation: self.generation, scale, size: self.drawn_size });
        }
        Ok(())
    }

    /// The shown picture [`Session::request_picture`] asked for, once it is on the host (None
    /// while it is on its way). When frames were drawn since the request, the read that came
    /// is kept as the host copy (older than the device's; of its own size, should the size
    /// have changed) and the newest is asked for: None until it comes.
    pub fn poll_picture(&mut self) -> Result<Option<&Picture>> {
        if self.resident && self.stale {
            let Some(req) = self.requested else {
                bail!("poll_picture: no picture was requested (call request_picture first)")
            };
            let mut read = Picture::filled(req.size.0, req.size.1, [0.0; 3]);
            match self.frame.backend_mut().poll_picture(req.scale, &mut read.pixels) {
                Ok(false) => return Ok(None),
                Ok(true) => {}
                Err(e) => {
                    // The read is over: a later request starts anew.
                    self.requested = None;
                    return Err(anyhow::Error::from(e).context("reading the picture back"));
                }
            }
            self.shown = read;
            self.requested = None;
            self.stale = req.generation != self.generation;
            self.host_generation += 1;
            if self.stale {
                // Frames were drawn since the request: the host copy is newer than before
                // (a window may show it), and the newest picture is asked for.
                self.request_picture()?;
                return Ok(None);
            }
        }
        Ok(Some(&self.shown))
    }

    /// Draws `draw` of `s` (None: the budgeted frame anew) into the running picture: on the
    /// device when resident (presented into the texture at 1/`ensembles` after the draw),
    /// else into the host sum.
    fn draw(&mut self, mesh: &Mesh, s: &Scene, draw: Option<Draw>, ensembles: u32) -> Result<RenderStats> {
        let (w, h) = (s.camera.width, s.camera.height);
        if !self.resident {
            let stats = match draw {
                None => self.frame.render_into(mesh, s, Control::default(), &mut self.sum)?,
                Some(d) => self.frame.draw(mesh, s, Control::default(), Some(d), Output::Host(&mut self.sum.pixels))?,
            };
            let inv = 1.0 / ensembles as f32;
            self.shown.clone_from(&self.sum);
            self.host_generation += 1;
            if ensembles > 1 {
                for p in &mut self.shown.pixels {
                    *p = p.map(|c| c * inv);
                }
            }
            return Ok(stats);
        }
        if let Some(gpu) = self.frame.backend_mut().as_any_mut().downcast_mut::<GpuBackend>() {
            gpu.texture(w, h);
            gpu.set_texture_scale(1.0 / ensembles as f32);
        }
        let stats = self.frame.draw(mesh, s, Control::default(), draw, Output::Resident)?;
        self.drawn_size = (w, h);
        if self.shown.width != w || self.shown.height != h {
            self.shown = Picture::filled(w, h, [0.0; 3]);
        }
        self.stale = true;
        self.generation += 1;
        Ok(stats)
    }

    /// Ensembles accumulated in the shown picture.
    pub fn ensembles(&self) -> u32 {
        self.ensembles
    }

    /// The knobs of the shown picture.
    pub fn knobs(&self) -> Knobs {
        self.knobs
    }

    /// Marks the camera, transfer function or field as changed: the next step restarts from
    /// the budgeted image.
    pub fn touch(&mut self) {
        self.dirty = true;
    }

    /// The scene of one ensemble at knobs `k`.
    fn frame_scene(&self, k: Knobs) -> Scene {
        let mut s = self.scene.clone();
        let (w, h) = self.controller.scaled_size(k.scale);
        s.camera.width = w;
        s.camera.height = h;
        s.pbvr.subpixel_level = k.level;
        if k.particles.is_some() {
            s.pbvr.particles = k.particles;
        }
        s.pbvr.ensembles = 1;
        s
    }

    /// The scene whose `pbvr render` (same seed) gives the shown picture: the shown knobs,
    /// image size and ensemble count, with the mesh file of the volume shown.
    pub fn rest_scene(&self) -> Scene {
        let mut s = self.frame_scene(self.knobs);
        s.pbvr.ensembles = self.ensembles.max(1);
        s.mesh = self.volumes[self.current].path.clone();
        s
    }

    /// Writes [`Session::rest_scene`] as a scene file ([`Session::scene_text`]): `pbvr render`
    /// of it gives the shown picture.
    pub fn save_scene(&self, path: &std::path::Path) -> Result<()> {
        let text = self.scene_text()?;
        pbvr_core::io::write_atomic(path, text.as_bytes()).with_context(|| format!("save scene {}", path.display()))
    }

    /// [`Session::rest_scene`] as a scene file's text (docs/scene.md, every key written): the
    /// mesh path absolute where there is a file system (the file may be written anywhere),
    /// else as the volume was named (the browser: the file's name).
    pub fn scene_text(&self) -> Result<String> {
        let scene = self.rest_scene();
        let mesh = scene.mesh_path()?;
        let mesh = std::path::absolute(mesh).unwrap_or_else(|_| mesh.to_path_buf());
        Ok(pbvr_core::scene::defaults::to_json_text(&scene, &mesh.display().to_string()))
    }

    /// Shows `scene` of the first of `volumes` instead of what was shown (another mesh opened),
    /// on the same backend and frame budget; on an error the session is unchanged.
    pub fn reopen(&mut self, volumes: Vec<Volume>, scene: Scene) -> Result<()> {
        let target = self.controller.target_ms;
        let placeholder = Session::new(volumes.clone(), scene.clone(), Box::new(CpuBackend::default()), target)?;
        let old = std::mem::replace(self, placeholder);
        let (resident, max_ensembles) = (old.resident, old.max_ensembles);
        let backend = old.frame.into_backend();
        *self = Session::new(volumes, scene, backend, target)?;
        self.max_ensembles = max_ensembles;
        self.set_resident(resident);
        Ok(())
    }

    /// Gives the controller the measured time of the last budgeted frame (the app measures the
    /// whole frame, upload and paint included; headless callers pass the render time).
    pub fn observe(&mut self, ms: f64) {
        if let Some((candidates, subpixels)) = self.pending.take() {
            self.controller.observe(Measurement { ms, candidates, subpixels });
        }
    }

    /// Draws the next frame: the budgeted image when `moving` or after a change, else one more
    /// ensemble (until [`Session::max_ensembles`]).
    pub fn step(&mut self, moving: bool) -> Result<StepInfo> {
        let mesh = Arc::clone(&self.volumes[self.current].mesh);
        if moving || self.dirty || self.ensembles == 0 {
            let k = self.controller.knobs();
            let s = self.frame_scene(k);
            let stats = self.draw(&mesh, &s, None, 1)?;
            self.knobs = k;
            self.ensembles = 1;
            self.dirty = false;
            // A resident frame's counts are those of an earlier frame that came back: none yet
            // at the start, when the measurement is left out.
            let counted = !(stats.counts_late && stats.candidates == 0);
            self.pending = if moving && counted {
                Some((stats.candidates as f64, self.controller.subpixels(k.level, k.scale)))
            } else {
                None
            };
            return Ok(StepInfo { drew: true, knobs: k, ensembles: 1, rest: !moving, stats: Some(stats) });
        }
        self.pending = None;
        if self.ensembles >= self.max_ensembles {
            return Ok(StepInfo { drew: false, knobs: self.knobs, ensembles: self.ensembles, rest: true, stats: None });
        }
        let s = self.frame_scene(self.knobs);
        if !self.resident && (self.sum.width != s.camera.width || self.sum.height != s.camera.height) {
            bail!(
                "the accumulated picture is {}x{}, the frame {}x{}",
                self.sum.width,
                self.sum.height,
                s.camera.width,
                s.camera.height
            );
        }
        let stats = self.draw(&mesh, &s, Some(Draw::add(self.ensembles, 1.0)), self.ensembles + 1)?;
        self.ensembles += 1;
        Ok(StepInfo { drew: true, knobs: self.knobs, ensembles: self.ensembles, rest: true, stats: Some(stats) })
    }

    /// A colour-only edit (colour map, background): re-resolves the last particles with the new
    /// colours when the shown picture is one ensemble, without drawing new particles; returns
    /// whether it did (otherwise the next step draws anew).
    pub fn recolor(&mut self) -> bool {
        if self.ensembles == 1 && !self.dirty {
            let mesh = Arc::clone(&self.volumes[self.current].mesh);
            let s = self.frame_scene(self.knobs);
            if self.resident {
                if let Some(gpu) = self.frame.backend_mut().as_any_mut().downcast_mut::<GpuBackend>() {
                    gpu.set_texture_scale(1.0);
                }
                if self.frame.recolor(&mesh, &s, Output::Resident).is_ok() {
                    self.stale = true;
                    self.generation += 1;
                    return true;
                }
            } else if self.frame.recolor_into(&mesh, &s, &mut self.sum).is_ok() {
                self.shown.clone_from(&self.sum);
                self.host_generation += 1;
                return true;
            }
        }
        self.dirty = true;
        false
    }
}

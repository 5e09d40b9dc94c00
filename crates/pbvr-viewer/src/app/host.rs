//! What a host other than `pbvr view`'s own window drives (the web page's `window.pbvr`,
//! docs/web.md; the desktop's dropped files too): files opened as bytes, the status scripts
//! read, the picture read back without waiting, scene text, a scripted orbit, colour-map and
//! volume edits, and a session kept on a device other than the window's (shown by read-back).

use super::{Loader, ViewerApp};
use crate::camera_ops;
use crate::session::Session;
use anyhow::{Context, Result};
use eframe::{egui, egui_wgpu};
use pbvr_core::scene::presets;
use pbvr_core::TransferFunction;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// Saves a named file: the desktop writes it (atomically), the browser downloads it.
pub type SaveFn = Arc<dyn Fn(&Path, &[u8]) -> Result<()> + Send + Sync>;

/// The desktop's [`SaveFn`]: writes the file.
pub fn save_to_disk() -> SaveFn {
    Arc::new(|path, bytes| {
        pbvr_core::io::write_atomic(path, bytes).with_context(|| format!("saving {}", path.display()))
    })
}

/// What [`ViewerApp::status`] reports.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Status {
    /// Frames that drew particles.
    pub frames: u64,
    /// The backend's name (`cpu`, `gpu`).
    pub backend: String,
    /// Milliseconds of the last frame that drew.
    pub last_frame_ms: f64,
    /// Ensembles in the shown picture once the view rests (0 while it moves).
    pub ensembles_at_rest: u32,
    /// The last failed load or render, None after a successful load.
    pub error: Option<String>,
    /// The frame controller's knobs for the next frame.
    pub knobs: crate::controller::Knobs,
    /// Particle candidates of the last frame that drew.
    pub candidates: u64,
}

impl ViewerApp {
    /// A window on `session` for a host other than `pbvr view` (the web page): no script,
    /// files saved by `save`, `notice` shown above the controls, `ctx` woken when a host's
    /// call changes something ([`ViewerApp::wake`]).
    pub fn embedded(session: Session, save: SaveFn, notice: Option<String>, ctx: egui::Context) -> ViewerApp {
        let mut app = ViewerApp::new(session, None, None, Arc::new(Mutex::new(None)));
        app.save = save;
        app.notice = notice;
        app.ctx = Some(ctx);
        app
    }

    /// More volumes to switch between, given as bytes (time, name, contents): parsed one a
    /// frame (a series' later members).
    pub fn load_more(&mut self, files: Vec<(f64, PathBuf, Vec<u8>)>) {
        if !files.is_empty() {
            self.loader = Some(Loader::from_bytes(files));
            self.wake();
        }
    }

    /// Asks for a frame soon (after a host's call: files opened, a picture asked for).
    pub fn wake(&self) {
        if let Some(c) = &self.ctx {
            c.request_repaint();
        }
    }

    /// Shows `msg` as a failed load's error (a host that could not fetch a file) and keeps it
    /// for [`ViewerApp::status`] until a load succeeds.
    pub fn report_error(&mut self, msg: String) {
        self.status = format!("open failed: {msg}");
        self.error = Some(msg);
        self.wake();
    }

    /// The render size of the files opened from now on (None: their scenes' own; the page's
    /// `?size=`).
    pub fn set_image_size(&mut self, size: Option<(u32, u32)>) {
        self.image_size = size;
    }

    /// Orbits the camera `degrees` (azimuth) a frame for `frames` frames, recording each
    /// frame's measured time ([`ViewerApp::orbit_log`]): a host's scripted orbit (the web
    /// page's `pbvr.orbit`), as `pbvr view --orbit` is the desktop's.
    pub fn start_orbit(&mut self, degrees: f64, frames: u64) {
        self.orbit = (frames > 0 && degrees.is_finite()).then_some((degrees, frames));
        self.orbit_log.clear();
        self.wake();
    }

    /// The measured milliseconds of the frames of the last [`ViewerApp::start_orbit`] so far,
    /// and whether it is still going.
    pub fn orbit_log(&self) -> (&[f64], bool) {
        (&self.orbit_log, self.orbit.is_some())
    }

    /// One frame of a host's orbit: logs the last frame's time, moves the camera. Returns
    /// whether the camera moves this frame.
    pub(super) fn orbit_frame(&mut self, measured_ms: Option<f64>) -> bool {
        let Some((deg, left)) = self.orbit else { return false };
        if let (Some(ms), true) = (measured_ms, self.orbit_started) {
            self.orbit_log.push(ms);
        }
        if left == 0 {
            self.orbit = None;
            self.orbit_started = false;
            return false;
        }
        self.orbit = Some((deg, left - 1));
        self.orbit_started = true;
        self.session.scene.camera = camera_ops::azimuth(&self.session.scene.camera, deg);
        // A device beside the window wakes it when the frame is back.
        if let (Some(c), false) = (&self.ctx, self.device_wakes) {
            c.request_repaint();
        }
        true
    }

    /// Applies the colour-map preset `name` (a colour-only edit, as the editor's list does):
    /// false when there is no such preset (the status says so).
    pub fn apply_preset(&mut self, name: &str) -> bool {
        let Some(p) = presets::lookup(name) else {
            self.status = format!("no colour map named '{name}'");
            return false;
        };
        let tf = self.session.scene.transfer_function.clone();
        let new = TransferFunction::new(tf.range, p.scaled_to(tf.range), tf.opacity_points.clone(), tf.unit_distance)
            .map(|t| TransferFunction { opacity_range: tf.opacity_range, ..t });
        let redraw = self.set_tf(new, true);
        if redraw {
            self.held_change = true;
        }
        self.wake();
        true
    }

    /// Shows loaded volume `i` (a series step), as the slider does; false when it cannot be
    /// shown (the status says why).
    pub fn show_volume_at(&mut self, i: usize) -> bool {
        let ok = self.show_volume(i);
        if ok {
            self.held_change = true;
        }
        self.wake();
        ok
    }

    /// Whether files given to [`ViewerApp::open_files`] wait for the next frame.
    pub fn opening(&self) -> bool {
        !self.opened.is_empty()
    }

    /// Keeps frames on the device and shows them from there when the session's backend is
    /// the GPU's on the window's device (`render_state`).
    pub fn make_resident(&mut self, render_state: Option<&egui_wgpu::RenderState>) {
        self.show_resident(render_state);
    }

    /// Keeps frames on the GPU backend's device when that is not the window's (the browser's
    /// WebGPU device beside a WebGL window): each new picture comes to the host without
    /// waiting ([`Session::request_picture`]) and is uploaded to the window. Returns whether
    /// the session is resident (the backend is the GPU's).
    pub fn keep_on_device(&mut self) -> bool {
        self.native = None;
        // The window sleeps while the device draws and is woken when the frame's picture is
        // back: one repaint a frame (on a software device, each repaint's composite took
        // the CPU the device needed).
        // egui repaints twice for each `request_repaint()` ("to let things settle"), once for a
        // request after a delay: the least delay gives the one repaint a frame needs.
        let waker = self
            .ctx
            .clone()
            .map(|c| Arc::new(move || c.request_repaint_after(Duration::from_nanos(1))) as pbvr_gpu::Waker);
        self.device_wakes = waker.is_some() && self.session.set_waker(waker);
        self.session.set_resident(true)
    }

    /// A resident session shown by read-back ([`ViewerApp::keep_on_device`]): asks for the
    /// newest picture when the host copy is older and none is on its way, and takes one that
    /// has come. Returns whether a read is still on its way.
    pub(super) fn fetch_shown(&mut self) -> bool {
        if self.native.is_some() || !self.session.resident() {
            return false;
        }
        if self.session.host_stale() && !self.session.picture_requested() {
            if let Err(e) = self.session.request_picture() {
                self.status = format!("{e:#}");
                return false;
            }
        }
        if self.session.picture_requested() {
            if let Err(e) = self.session.poll_picture() {
                self.status = format!("{e:#}");
                self.error = Some(format!("render failed: {e:#}"));
                return false;
            }
        }
        self.session.picture_requested()
    }

    /// Host copies (the CPU's pictures, or the device's read back): fetched, and uploaded to
    /// the window when new.
    pub(super) fn show_host_copy(&mut self, ctx: &egui::Context) {
        if self.fetch_shown() && !self.device_wakes {
            ctx.request_repaint();
        }
        if self.native.is_none() && self.session.host_generation() != self.uploaded {
            self.uploaded = self.session.host_generation();
            self.upload(ctx);
        }
    }

    /// The session shown.
    pub fn session(&self) -> &Session {
        &self.session
    }

    /// For scripts (the web page's `pbvr.status()`): frames drawn, backend, last frame's ms,
    /// the ensembles of the shown picture once the view is at rest (0 while it moves), and
    /// the last failed load or render.
    pub fn status(&self) -> Status {
        let at_rest = self.last_info.as_ref().is_some_and(|i| i.rest || !i.drew);
        Status {
            frames: self.frames,
            backend: self.session.backend_name(),
            last_frame_ms: self.last_ms,
            ensembles_at_rest: if at_rest { self.session.ensembles() } else { 0 },
            error: self.error.clone(),
            knobs: self.session.knobs(),
            candidates: self.shown_candidates,
        }
    }

    /// The scene of the shown picture as a scene file's text ([`Session::scene_text`]).
    pub fn scene_text(&self) -> Result<String> {
        self.session.scene_text()
    }

    /// Asks for the shown picture (see [`Session::request_picture`]).
    pub fn request_picture(&mut self) -> Result<()> {
        self.session.request_picture()
    }

    /// The picture asked for, as PNG bytes, once it is on the host.
    pub fn poll_picture_png(&mut self) -> Result<Option<Vec<u8>>> {
        match self.session.poll_picture()? {
            Some(p) => Ok(Some(pbvr_core::io::encode_png(&p.to_rgb8(), p.width, p.height)?)),
            None => Ok(None),
        }
    }

    /// Shows the scene `text` (a scene file's text; its `mesh` is ignored: the volumes and the
    /// one shown stay) in place of the one shown: a host that sets the scene from outside (the notebook
    /// widget's `widget.scene = …`, docs/python.md). Blocks the text leaves out take the
    /// mesh's defaults. On an error the view is unchanged and the error is shown and returned.
    pub fn apply_scene_text(&mut self, text: &str) -> Result<()> {
        let r = (|| -> Result<()> {
            let spec = pbvr_core::scene::SceneSpec::parse(text, Path::new(""))?;
            // Every volume stays (a series' steps), the one shown stays shown.
            let (volumes, current) = (self.session.volumes().to_vec(), self.session.current());
            let mut v = volumes[current].clone();
            let cells = v.mesh.tets.len();
            let mut scene = crate::session::scene_for(&mut v, spec, cells)?;
            // A scene of the shown picture's size (the view's render scale applied: what
            // `scene_text` writes) keeps the view's own size, so a scene read back and set again
            // does not shrink by the scale each time.
            let shown = self.session.rest_scene().camera;
            let target = &self.session.scene.camera;
            if (scene.camera.width, scene.camera.height) == (shown.width, shown.height) {
                scene.camera = crate::with_image_size(&scene.camera, target.width, target.height)?;
            }
            self.session.reopen(volumes, scene)?;
            self.session.show_volume(current)
        })();
        match &r {
            Ok(()) => {
                self.error = None;
                self.status = String::new();
                self.histogram_key = (usize::MAX, String::new());
            }
            Err(e) => {
                self.status = format!("scene refused: {e:#}");
                self.error = Some(format!("scene refused: {e:#}"));
            }
        }
        self.wake();
        r
    }

    /// Opens files given as bytes (name, contents) at the next frame: a mesh, a `.pvd`
    /// series with its members, or several meshes to switch between ([`crate::open_files`]).
    pub fn open_files(&mut self, files: Vec<(PathBuf, Vec<u8>)>) {
        self.opened = files;
        self.wake();
    }

    /// Opens what [`ViewerApp::open_files`] left, in place of what was shown; an error is
    /// shown and kept for [`ViewerApp::status`], and the old volume stays.
    pub(super) fn open_pending(&mut self) {
        let files = std::mem::take(&mut self.opened);
        if files.is_empty() {
            return;
        }
        let size = self.image_size;
        let r = crate::open_files(files).and_then(|(volume, mut scene, rest)| {
            if let Some((w, h)) = size {
                scene.camera = crate::with_image_size(&scene.camera, w, h)?;
            }
            self.session.reopen(vec![volume], scene)?;
            Ok(rest)
        });
        match r {
            Ok(rest) => {
                self.loader = (!rest.is_empty()).then(|| Loader::from_bytes(rest));
                self.error = None;
                self.status = String::new();
                self.histogram_key = (usize::MAX, String::new());
                self.playing = false;
            }
            Err(e) => {
                let msg = format!("{e:#}");
                self.status = format!("open failed: {msg}");
                self.error = Some(msg);
            }
        }
    }

    /// Reads dropped files from the file system and opens them (the desktop; the browser reads
    /// them asynchronously: [`ViewerApp::on_drop`]).
    pub(super) fn read_dropped(&mut self, dropped: Vec<egui::DroppedFileHandle>) {
        #[cfg(not(target_arch = "wasm32"))]
        {
            let mut files = Vec::new();
            for f in dropped {
                match f.bytes() {
                    Ok(b) => files.push((f.path().to_path_buf(), b)),
                    Err(e) => self.error = Some(format!("{}: {e}", f.path().display())),
                }
            }
            self.open_files(files);
        }
        #[cfg(target_arch = "wasm32")]
        {
            let _ = dropped;
            self.status = "dropped files need a reader (ViewerApp::on_drop)".into();
        }
    }

    /// Hands dropped files to `f` instead of reading them here (the browser reads them
    /// asynchronously, then calls [`ViewerApp::open_files`]).
    pub fn on_drop(&mut self, f: Box<dyn FnMut(Vec<egui::DroppedFileHandle>)>) {
        self.on_drop = Some(f);
    }
}

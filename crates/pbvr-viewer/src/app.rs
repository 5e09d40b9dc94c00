//! The window: eframe/egui around a [`Session`]. The picture is uploaded as an
//! egui texture each time the session draws; the side panel holds the live
//! statistics, the camera buttons, the transfer-function editor, the field and
//! volume selectors, and screenshot / save scene. In scripted mode the same
//! window is driven frame by frame by a [`Script`].

mod host;

pub use host::{save_to_disk, SaveFn, Status};

use crate::camera_ops::{self, AxisView};
use crate::histogram::histogram;
use crate::script::Script;
use crate::session::{Session, StepInfo, Volume};
use anyhow::{anyhow, Result};
use eframe::{egui, egui_wgpu};
use egui::{Color32, PointerButton, Pos2, Rect, Sense, Stroke, Vec2};
use pbvr_core::backend::{Backend, CpuBackend};
use pbvr_core::scene::presets;
use pbvr_core::TransferFunction;
use pbvr_gpu::{Gpu, GpuBackend, GpuOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, TryRecvError};
use std::sync::{Arc, Mutex};
use web_time::Instant;

/// Bins of the field histogram under the opacity editor.
const HISTOGRAM_BINS: usize = 64;
/// Screenshots in scripted mode: every this many frames (and at the end of motion and of rest).
const SCREENSHOT_EVERY: u64 = 60;

/// Messages of the background loader.
enum Loaded {
    /// A volume is ready.
    Volume(Volume),
    /// A file failed to load.
    Failed(String),
}

/// Where the loader's files come from.
enum Source {
    /// Read from the file system by a thread of their own (the desktop).
    #[cfg_attr(target_arch = "wasm32", allow(dead_code))]
    Thread(Receiver<Loaded>),
    /// Given as bytes (the browser, one thread): one parsed per frame.
    Bytes(std::collections::VecDeque<(f64, PathBuf, Vec<u8>)>),
}

/// The loader of the remaining volumes.
struct Loader {
    source: Source,
    total: usize,
    done: usize,
    /// Progress of the file being read, in thousandths.
    progress: Arc<AtomicU64>,
}

impl Loader {
    #[cfg_attr(target_arch = "wasm32", allow(dead_code))]
    fn spawn(files: Vec<(f64, PathBuf)>, ctx: egui::Context) -> Loader {
        let (tx, rx) = std::sync::mpsc::channel();
        let progress = Arc::new(AtomicU64::new(0));
        let total = files.len();
        let p = Arc::clone(&progress);
        std::thread::spawn(move || {
            for (time, path) in files {
                p.store(0, Ordering::Relaxed);
                let r = pbvr_core::io::load_with_progress(&path, &|f| {
                    p.store((f.clamp(0.0, 1.0) * 1000.0) as u64, Ordering::Relaxed);
                });
                let msg = match r {
                    Ok(l) => Loaded::Volume(Volume { mesh: Arc::new(l.mesh), path: Some(path), time }),
                    Err(e) => Loaded::Failed(format!("{}: {e}", path.display())),
                };
                if tx.send(msg).is_err() {
                    return;
                }
                ctx.request_repaint();
            }
        });
        Loader { source: Source::Thread(rx), total, done: 0, progress }
    }

    /// Files given as bytes (time, name, contents), parsed one a frame on the caller's thread.
    fn from_bytes(files: Vec<(f64, PathBuf, Vec<u8>)>) -> Loader {
        let total = files.len();
        Loader { source: Source::Bytes(files.into()), total, done: 0, progress: Arc::new(AtomicU64::new(0)) }
    }

    /// The next message, if one is ready; None when nothing is (yet), and `Err` once done.
    fn next(&mut self) -> std::result::Result<Option<Loaded>, ()> {
        match &mut self.source {
            Source::Thread(rx) => match rx.try_recv() {
                Ok(m) => Ok(Some(m)),
                Err(TryRecvError::Empty) => Ok(None),
                Err(TryRecvError::Disconnected) => Err(()),
            },
            Source::Bytes(q) => {
                let Some((time, path, bytes)) = q.pop_front() else { return Err(()) };
                Ok(Some(match pbvr_core::io::load_bytes(&path, &bytes, &|_| {}) {
                    Ok(l) => Loaded::Volume(Volume { mesh: Arc::new(l.mesh), path: Some(path), time }),
                    Err(e) => Loaded::Failed(format!("{}: {e}", path.display())),
                }))
            }
        }
    }

    fn fraction(&self) -> f32 {
        let part = self.progress.load(Ordering::Relaxed) as f32 / 1000.0;
        ((self.done as f32 + part) / self.total.max(1) as f32).min(1.0)
    }
}

/// The state of a scripted run.
struct Scripted {
    script: Script,
    /// Frames drawn so far.
    frame: u64,
    log: Option<std::io::BufWriter<std::fs::File>>,
    /// The record of the last frame, waiting for its measured time, and the soak edit made
    /// before it.
    pending: Option<(u64, StepInfo, Option<String>)>,
    /// The soak edit made before the frame being drawn.
    edit: Option<String>,
    /// The scene's own image size (a soak's resizes switch between it and a smaller one).
    base: (u32, u32),
}

/// The viewer application.
pub struct ViewerApp {
    session: Session,
    texture: Option<egui::TextureHandle>,
    /// The window's wgpu renderer, when the session is resident: the GPU's texture is
    /// registered with it (and its id and size kept) instead of uploading pixels.
    native: Option<egui_wgpu::RenderState>,
    native_texture: Option<(egui::TextureId, (u32, u32))>,
    last_start: Option<Instant>,
    /// Milliseconds of the last frame that are not the frame's work (screenshots in scripted
    /// mode), left out of the measured time.
    excluded_ms: f64,
    last_ms: f64,
    last_info: Option<StepInfo>,
    /// Candidates of the last frame that drew particles (what the shown picture is made of).
    shown_candidates: u64,
    /// A recolour changed the picture without a step: upload it.
    upload_pending: bool,
    scripted: Option<Scripted>,
    loader: Option<Loader>,
    playing: bool,
    play_fps: f64,
    last_play: Instant,
    histogram: Vec<u64>,
    histogram_key: (usize, String),
    dragging_point: Option<usize>,
    screenshot_path: String,
    scene_path: String,
    /// Narrows the colour-map list to names containing it.
    preset_filter: String,
    /// The derived-field editor's text, `NAME = EXPRESSION`.
    derive_text: String,
    status: String,
    /// Set when the window's screenshot at the end of a script is written.
    window_shot: Option<Arc<std::sync::atomic::AtomicBool>>,
    /// Frames waited for that screenshot before closing (scripted `--exit`).
    close_after_shot: Option<u32>,
    /// The error that ends a scripted run (the process then exits 1).
    failure: Arc<Mutex<Option<String>>>,
    /// Where screenshots and scenes go.
    save: SaveFn,
    /// A line shown above the controls (the browser's CPU fallback says why).
    notice: Option<String>,
    /// Frames that drew particles.
    frames: u64,
    /// The last failed load or render (None after a successful load).
    error: Option<String>,
    /// Files opened in the window (dropped or given by the page), waiting for the next frame.
    opened: Vec<(PathBuf, Vec<u8>)>,
    /// A screenshot asked for with the button: its path, written once the picture is read
    /// back (without waiting on the device).
    pending_shot: Option<PathBuf>,
    /// A change made while the device was busy (`gated` frames), for the next frame that draws.
    held_change: bool,
    /// A host's orbit: degrees a frame, frames left ([`ViewerApp::start_orbit`]).
    orbit: Option<(f64, u64)>,
    /// Whether the orbit has moved a frame (the first measured time is the frame before it).
    orbit_started: bool,
    /// Measured ms of the orbit's frames.
    orbit_log: Vec<f64>,
    /// The host copy last uploaded to the window ([`Session::host_generation`]).
    uploaded: u64,
    /// The render size of files opened here ([`ViewerApp::set_image_size`]).
    image_size: Option<(u32, u32)>,
    /// The window's context, for [`ViewerApp::wake`] (known once embedded).
    ctx: Option<egui::Context>,
    /// Who reads dropped files, when not this window ([`ViewerApp::on_drop`]).
    on_drop: Option<Box<dyn FnMut(Vec<egui::DroppedFileHandle>)>>,
    /// The device wakes the window when a read-back has come ([`ViewerApp::keep_on_device`]):
    /// while it draws, the window sleeps instead of repainting each display frame.
    device_wakes: bool,
}

/// Which backend draws the frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BackendChoice {
    /// The CPU backend.
    Cpu,
    /// The GPU backend on the window's own wgpu device (an error when it cannot run there).
    Gpu,
    /// The GPU when it can run on the window's device, else the CPU (with a notice).
    Auto,
}

/// What the window starts with.
pub struct Start {
    /// The first volume.
    pub volume: Volume,
    /// Its scene.
    pub scene: pbvr_core::Scene,
    /// Files still to load in the background (time, path).
    pub rest: Vec<(f64, PathBuf)>,
    /// The backend.
    pub backend: BackendChoice,
    /// Target frame time, ms.
    pub budget_ms: f64,
    /// Most ensembles accumulated at rest.
    pub max_ensembles: u32,
    /// Inner size of the window (None: the picture beside the side panel).
    pub window: Option<(u32, u32)>,
    /// The script of a scripted run.
    pub script: Option<Script>,
}

/// The backend on the window's wgpu device: the window and the renderer share one device
/// (opened with the features and limits `pbvr_gpu::Gpu::device_descriptor` asks for).
pub fn backend_on(cc: &eframe::CreationContext<'_>, choice: BackendChoice) -> Result<Box<dyn Backend>> {
    let gpu = || -> Result<Box<dyn Backend>> {
        let rs = cc.wgpu_render_state.as_ref().ok_or_else(|| anyhow!("the window has no wgpu device"))?;
        let gpu = Gpu::from_device(&rs.adapter, rs.device.clone(), rs.queue.clone(), GpuOptions::default())?;
        Ok(Box::new(GpuBackend::on(gpu)?))
    };
    match choice {
        BackendChoice::Cpu => Ok(Box::new(CpuBackend::default())),
        BackendChoice::Gpu => gpu().map_err(|e| anyhow!("--backend gpu: {e:#}; use --backend cpu (or auto)")),
        BackendChoice::Auto => gpu().or_else(|e| {
            eprintln!("pbvr view: note: --backend auto: {e:#}; rendering on the CPU");
            Ok(Box::new(CpuBackend::default()))
        }),
    }
}

/// Width of the side panel, points.
const PANEL_WIDTH: f32 = 320.0;
/// The box the picture is fitted into in a default window, points: the window's paint costs
/// time per pixel on software rasterisers (lavapipe: about 50 ns, so this box is ~25 ms), and
/// a larger window is one drag away.
#[cfg(not(target_arch = "wasm32"))]
const DEFAULT_PICTURE_BOX: [f32; 2] = [800.0, 560.0];

/// The default inner size of the window for a `w` × `h` picture: the picture fitted into
/// [`DEFAULT_PICTURE_BOX`] beside the side panel, at least 480 high for the panel.
#[cfg(not(target_arch = "wasm32"))]
fn default_window(w: f32, h: f32) -> [f32; 2] {
    let fit = (DEFAULT_PICTURE_BOX[0] / w).min(DEFAULT_PICTURE_BOX[1] / h).min(1.0);
    [(w * fit).round() + PANEL_WIDTH, (h * fit).round().max(480.0)]
}

#[cfg(not(target_arch = "wasm32"))]
/// eframe's options: the wgpu renderer, its device asked for with what the GPU backend needs
/// (so that the backend can share it), the window sized to the picture and the side panel.
fn native_options(window: [f32; 2], vsync: bool) -> eframe::NativeOptions {
    let setup = shared_device(egui_wgpu::WgpuSetupCreateNew::without_display_handle());
    let mut wgpu_options =
        egui_wgpu::WgpuConfiguration { wgpu_setup: egui_wgpu::WgpuSetup::CreateNew(setup), ..Default::default() };
    if !vsync {
        wgpu_options.surface.present_mode = egui_wgpu::wgpu::PresentMode::AutoNoVsync;
    }
    eframe::NativeOptions {
        viewport: egui::ViewportBuilder::default().with_inner_size(window),
        renderer: eframe::Renderer::Wgpu,
        wgpu_options,
        ..Default::default()
    }
}

/// `setup` with its device asked for with what the GPU backend needs (its features and the
/// adapter's own limits: `Gpu::device_descriptor`), else as `setup` asked.
pub fn shared_device(mut setup: egui_wgpu::WgpuSetupCreateNew) -> egui_wgpu::WgpuSetupCreateNew {
    let egui_default = Arc::clone(&setup.device_descriptor);
    setup.device_descriptor = Arc::new(move |adapter| match Gpu::device_descriptor(adapter, GpuOptions::default()) {
        Ok(d) => d,
        Err(_) => egui_default(adapter),
    });
    setup
}

#[cfg(not(target_arch = "wasm32"))]
/// eframe's error in words a user can act on: what is missing, and what to do.
fn window_error(e: &str) -> String {
    let advice = if e.contains("DISPLAY") {
        "pbvr view needs a display: run it in a desktop session, or under `xvfb-run -a pbvr view ...`; \
         `pbvr render` makes pictures without a window"
    } else if e.contains("surface") || e.contains("adapter") || e.contains("WGPU") {
        "no graphics driver the window can draw with: install a Vulkan driver (without a GPU, Mesa's \
         lavapipe: apt-get install mesa-vulkan-drivers libvulkan1), or check WGPU_BACKEND"
    } else {
        return format!("the window failed: {e}");
    };
    format!("the window failed ({e}): {advice}")
}

#[cfg(not(target_arch = "wasm32"))]
/// Opens the window on `start`, loads the remaining files in the background, and runs the
/// script if given; returns when the window is closed (an error if the script failed).
pub fn run_window(start: Start) -> Result<()> {
    let failure = Arc::new(Mutex::new(None));
    let f = Arc::clone(&failure);
    let log = match start.script.as_ref().and_then(|s| s.frame_log.as_ref()) {
        Some(p) => Some(std::io::BufWriter::new(anyhow::Context::with_context(std::fs::File::create(p), || {
            format!("cannot create the frame log {}", p.display())
        })?)),
        None => None,
    };
    let Start { volume, scene, rest, backend, budget_ms, max_ensembles, window, script } = start;
    let base = (scene.camera.width, scene.camera.height);
    let scripted = script.map(|script| Scripted { script, frame: 0, log, pending: None, edit: None, base });
    let (w, h) = (scene.camera.width as f32, scene.camera.height as f32);
    let window = window.map_or_else(|| default_window(w, h), |(a, b)| [a as f32, b as f32]);
    let title = format!("pbvr view — {}", scene.mesh.as_deref().map(|p| p.display().to_string()).unwrap_or_default());
    // A script measures the frame's own time: no waiting for the display's refresh.
    let options = native_options(window, scripted.is_none());
    let mut parts = Some((volume, scene, rest, scripted));
    eframe::run_native(
        "pbvr view",
        options,
        Box::new(move |cc| {
            let (volume, scene, rest, scripted) = parts.take().ok_or("the viewer was started twice")?;
            let backend = backend_on(cc, backend).map_err(|e| format!("{e:#}"))?;
            let mut session = Session::new(vec![volume], scene, backend, budget_ms).map_err(|e| format!("{e:#}"))?;
            session.max_ensembles = max_ensembles;
            let loader = (!rest.is_empty()).then(|| Loader::spawn(rest, cc.egui_ctx.clone()));
            cc.egui_ctx.send_viewport_cmd(egui::ViewportCommand::Title(title));
            let mut app = ViewerApp::new(session, scripted, loader, f);
            app.show_resident(cc.wgpu_render_state.as_ref());
            Ok(Box::new(app))
        }),
    )
    .map_err(|e| anyhow!("{}", window_error(&e.to_string())))?;
    let failed = failure.lock().map(|g| g.clone()).unwrap_or_else(|e| e.into_inner().clone());
    match failed {
        Some(msg) => Err(anyhow!(msg)),
        None => Ok(()),
    }
}

/// The fields that can be shown: scalars as they are, vectors as magnitude and components.
fn field_choices(mesh: &pbvr_core::Mesh) -> Vec<String> {
    let mut v = Vec::new();
    for f in &mesh.fields {
        if f.components == 1 {
            v.push(f.name.clone());
        } else {
            v.push(format!("{}_magnitude", f.name));
            v.extend((0..f.components).map(|k| format!("{}_{k}", f.name)));
        }
    }
    v
}

/// `x` mapped linearly from range `from` onto range `to`.
fn remap(x: f64, from: [f64; 2], to: [f64; 2]) -> f64 {
    to[0] + (x - from[0]) / (from[1] - from[0]) * (to[1] - to[0])
}

/// `tf` with all its points mapped linearly onto `range` (one field colours and decides the
/// opacity).
fn rescaled(tf: &TransferFunction, range: [f64; 2]) -> pbvr_core::Result<TransferFunction> {
    rescaled_apart(tf, range, range)
}

/// `tf` with its colour points mapped from `tf.range` onto `color` and its opacity points
/// from `tf.opacity_range()` onto `opacity` (`opacity_range` set when the two differ): the
/// transfer function of a scene whose colour and opacity fields change.
fn rescaled_apart(tf: &TransferFunction, color: [f64; 2], opacity: [f64; 2]) -> pbvr_core::Result<TransferFunction> {
    let (fc, fo) = (tf.range, tf.opacity_range());
    let mut t = TransferFunction::new(
        color,
        tf.rgb_points.iter().map(|&(x, c)| (remap(x, fc, color), c)).collect(),
        tf.opacity_points.iter().map(|&(x, o)| (remap(x, fo, opacity), o)).collect(),
        tf.unit_distance,
    )?;
    t.opacity_range = (color != opacity).then_some(opacity);
    Ok(t)
}

/// A field's finite range as a valid transfer-function range.
fn field_range(f: &pbvr_core::Field) -> [f64; 2] {
    let (lo, hi) = (f.min, f.max);
    if hi > lo {
        [lo, hi]
    } else {
        [lo, lo + lo.abs().max(1.0) * 1e-6]
    }
}

impl ViewerApp {
    fn new(
        session: Session,
        scripted: Option<Scripted>,
        loader: Option<Loader>,
        failure: Arc<Mutex<Option<String>>>,
    ) -> ViewerApp {
        ViewerApp {
            session,
            texture: None,
            native: None,
            native_texture: None,
            last_start: None,
            excluded_ms: 0.0,
            last_ms: 0.0,
            last_info: None,
            shown_candidates: 0,
            upload_pending: false,
            scripted,
            loader,
            playing: false,
            play_fps: 10.0,
            last_play: Instant::now(),
            histogram: Vec::new(),
            histogram_key: (usize::MAX, String::new()),
            dragging_point: None,
            screenshot_path: "pbvr-screenshot.png".into(),
            scene_path: "pbvr-scene.json".into(),
            preset_filter: String::new(),
            derive_text: String::new(),
            status: String::new(),
            failure,
            window_shot: None,
            close_after_shot: None,
            save: save_to_disk(),
            notice: None,
            frames: 0,
            error: None,
            opened: Vec::new(),
            pending_shot: None,
            on_drop: None,
            device_wakes: false,
            ctx: None,
            image_size: None,
            uploaded: 0,
            held_change: false,
            orbit: None,
            orbit_started: false,
            orbit_log: Vec::new(),
        }
    }

    fn fail(&mut self, ctx: &egui::Context, msg: String) {
        if let Ok(mut g) = self.failure.lock() {
            g.get_or_insert(msg);
        }
        ctx.send_viewport_cmd(egui::ViewportCommand::Close);
    }

    /// The histogram of the shown field (recomputed when the volume or field changed).
    fn refresh_histogram(&mut self) {
        let key = (self.session.current(), self.session.scene.opacity_field().to_string());
        if key == self.histogram_key {
            return;
        }
        // Over the opacity field's range: the opacity points are in its units.
        let range = self.session.scene.transfer_function.opacity_range();
        self.histogram = match self.session.mesh().field(&key.1) {
            Ok(f) if f.components == 1 => histogram(f.values.iter().map(|v| *v as f64), range, HISTOGRAM_BINS),
            _ => vec![0; HISTOGRAM_BINS],
        };
        self.histogram_key = key;
    }

    fn poll_loader(&mut self) {
        let Some(l) = &mut self.loader else { return };
        loop {
            match l.next() {
                Ok(Some(Loaded::Volume(v))) => {
                    l.done += 1;
                    if let Err(e) = self.session.add_volume(v) {
                        let msg = format!("{e:#}");
                        self.status = format!("load failed: {msg}");
                        self.error = Some(msg);
                    }
                }
                Ok(Some(Loaded::Failed(msg))) => {
                    l.done += 1;
                    self.status = format!("load failed: {msg}");
                    self.error = Some(msg);
                }
                Ok(None) => break,
                Err(()) => {
                    self.loader = None;
                    break;
                }
            }
            if matches!(l.source, Source::Bytes(_)) {
                break;
            }
        }
    }

    /// Saves the shown picture to `path` (the picture as rendered, not the window).
    fn screenshot(&mut self, path: &Path) -> Result<()> {
        let p = self.session.read_picture()?;
        let png = pbvr_core::io::encode_png(&p.to_rgb8(), p.width, p.height)?;
        (self.save)(path, &png).map_err(|e| anyhow!("screenshot {}: {e:#}", path.display()))
    }

    /// Writes the scene that reproduces the shown picture with `pbvr render`.
    fn save_scene(&self, path: &Path) -> Result<()> {
        (self.save)(path, self.session.scene_text()?.as_bytes())
    }

    /// One scripted frame: logs the last one, moves the camera, or ends the run. Returns
    /// whether this frame moves, or None when the script is over.
    fn script_frame(&mut self, ctx: &egui::Context, measured_ms: Option<f64>) -> Option<bool> {
        let sc = self.scripted.as_mut()?;
        let backend = self.session.backend_name();
        let resident = self.session.resident();
        if let (Some((n, info, edit)), Some(ms)) = (sc.pending.take(), measured_ms) {
            if let Some(log) = &mut sc.log {
                let device = info.stats.as_ref().map(|s| s.device).unwrap_or_default();
                let mut line = serde_json::json!({
                    "frame": n,
                    "ms": ms,
                    "particles": info.stats.as_ref().map(|s| s.candidates).unwrap_or(0),
                    "p_max": info.knobs.particles,
                    "subpixel_level": info.knobs.level,
                    "scale": info.knobs.scale,
                    "ensembles": info.ensembles,
                    "rest": info.rest,
                    "backend": backend,
                    "resident": resident,
                    "submits": device.submits,
                    "host_waits": device.host_waits,
                    "upload_bytes": device.upload_bytes,
                    "readback_bytes": device.readback_bytes,
                    "host_ms": device.host_ms,
                });
                if sc.script.soak_every.is_some() {
                    line["rss_mb"] = serde_json::json!(crate::memory::resident_bytes().map(|b| b as f64 / 1048576.0));
                    let heap = crate::memory::heap_bytes();
                    line["heap_mb"] = serde_json::json!(heap.map(|h| h.0 as f64 / 1048576.0));
                    line["heap_held_mb"] = serde_json::json!(heap.map(|h| h.1 as f64 / 1048576.0));
                    line["edit"] = serde_json::json!(edit);
                }
                // Flushed line by line: the log can be watched while the viewer runs.
                let _ = writeln!(log, "{line}").and_then(|_| log.flush());
            }
        }
        let total = sc.script.frames + sc.script.rest_frames;
        if sc.frame >= total {
            let dir = sc.script.screenshot_dir.clone();
            let exit = sc.script.exit;
            if let Some(log) = &mut sc.log {
                let _ = log.flush();
            }
            if let Some(d) = dir {
                let r = self.screenshot(&d.join("final.png")).and_then(|_| self.save_scene(&d.join("rest.json")));
                if let Err(e) = r {
                    self.fail(ctx, format!("{e:#}"));
                }
                // The whole window too (for the documentation), written by eframe's next frame.
                let done = Arc::new(std::sync::atomic::AtomicBool::new(false));
                let (flag, path, c) = (Arc::clone(&done), d.join("window.png"), ctx.clone());
                ctx.request_screenshot(move |img| {
                    let (w, h) = (img.size[0] as u32, img.size[1] as u32);
                    let rgb: Vec<u8> = img.pixels.iter().flat_map(|p| [p.r(), p.g(), p.b()]).collect();
                    if let Some(buf) = image::RgbImage::from_raw(w, h, rgb) {
                        let _ = buf.save(&path);
                    }
                    flag.store(true, Ordering::Relaxed);
                    c.request_repaint();
                });
                self.window_shot = Some(done);
            }
            self.scripted = None;
            match (exit, self.window_shot.is_none()) {
                (true, true) => ctx.send_viewport_cmd(egui::ViewportCommand::Close),
                // Close once the window's screenshot is written (or after a bounded wait).
                (true, false) => self.close_after_shot = Some(0),
                _ => {}
            }
            return None;
        }
        let moving = sc.frame < sc.script.frames;
        if moving && sc.script.orbit_deg != 0.0 {
            self.session.scene.camera = camera_ops::azimuth(&self.session.scene.camera, sc.script.orbit_deg);
        }
        if let Some((edit, k)) = sc.script.soak_edit(sc.frame) {
            let base = sc.base;
            match crate::script::apply_soak(&mut self.session, edit, k, base) {
                Ok((what, window)) => {
                    if let Some(sc) = self.scripted.as_mut() {
                        sc.edit = Some(format!("{}: {what}", edit.name()));
                    }
                    if let Some([w, h]) = window {
                        ctx.send_viewport_cmd(egui::ViewportCommand::InnerSize(Vec2::new(w, h)));
                    }
                }
                Err(e) => self.fail(ctx, format!("soak edit {}: {e:#}", edit.name())),
            }
        }
        Some(moving)
    }

    /// After a scripted frame is drawn: screenshots and the record to log.
    fn script_after(&mut self, info: &StepInfo) {
        let Some(sc) = self.scripted.as_mut() else { return };
        let n = sc.frame;
        sc.frame += 1;
        sc.pending = Some((n, info.clone(), sc.edit.take()));
        let end_of_motion = sc.script.frames > 0 && n + 1 == sc.script.frames;
        if let Some(d) = sc.script.screenshot_dir.clone() {
            if n % SCREENSHOT_EVERY == 0 || end_of_motion {
                let t = Instant::now();
                if let Err(e) = self.screenshot(&d.join(format!("frame_{n:05}.png"))) {
                    self.status = format!("{e:#}");
                }
                self.excluded_ms += t.elapsed().as_secs_f64() * 1e3;
            }
        }
    }

    /// Shows the GPU's resident frames in the window (registers its texture with the window's
    /// renderer); no-op unless the backend is the GPU's on the window's device.
    fn show_resident(&mut self, rs: Option<&egui_wgpu::RenderState>) {
        if let Some(rs) = rs {
            if self.session.set_resident(true) {
                self.native = Some(rs.clone());
            }
        }
    }

    /// The id of the picture's texture in the window, if any.
    fn texture_id(&self) -> Option<egui::TextureId> {
        match (&self.native, &self.native_texture, &self.texture) {
            (Some(_), Some((id, _)), _) => Some(*id),
            (None, _, Some(t)) => Some(t.id()),
            _ => None,
        }
    }

    fn upload(&mut self, ctx: &egui::Context) {
        if let Some(rs) = self.native.clone() {
            // Resident: the texture is the device's; register it again only when remade.
            let known = self.native_texture;
            if let Some((view, size)) = self.session.texture() {
                let mut r = rs.renderer.write();
                let filter = eframe::wgpu::FilterMode::Linear;
                self.native_texture = match known {
                    Some((id, s)) if s == size => Some((id, s)),
                    Some((id, _)) => {
                        r.update_egui_texture_from_wgpu_texture(&rs.device, view, filter, id);
                        Some((id, size))
                    }
                    None => Some((r.register_native_texture(&rs.device, view, filter), size)),
                };
            }
            return;
        }
        let pic = self.session.picture();
        let image = egui::ColorImage::from_rgb([pic.width as usize, pic.height as usize], &pic.to_rgb8());
        match &mut self.texture {
            Some(t) => t.set(image, egui::TextureOptions::LINEAR),
            None => self.texture = Some(ctx.load_texture("pbvr-frame", image, egui::TextureOptions::LINEAR)),
        }
    }

    /// The picture and the mouse on it; returns whether the camera moved.
    fn view_panel(&mut self, ui: &mut egui::Ui) -> bool {
        let avail = ui.available_size();
        let (pw, ph) = (self.session.scene.camera.width as f32, self.session.scene.camera.height as f32);
        let fit = (avail.x / pw).min(avail.y / ph).max(0.01);
        let size = Vec2::new(pw * fit, ph * fit);
        let (rect, resp) = ui.allocate_exact_size(size, Sense::click_and_drag());
        if let Some(id) = self.texture_id() {
            let uv = Rect::from_min_max(Pos2::ZERO, Pos2::new(1.0, 1.0));
            ui.painter().image(id, rect, uv, Color32::WHITE);
        }
        let cam = self.session.scene.camera;
        let d = resp.drag_delta();
        let shift = ui.input(|i| i.modifiers.shift);
        let mut c = cam;
        if d != Vec2::ZERO {
            if resp.dragged_by(PointerButton::Middle) || (resp.dragged_by(PointerButton::Primary) && shift) {
                c = camera_ops::pan(&cam, d.x as f64, d.y as f64, rect.height() as f64);
            } else if resp.dragged_by(PointerButton::Primary) {
                // ParaView: a drag across the view is about 180°.
                let k = 180.0 / rect.height().max(1.0) as f64;
                c = camera_ops::elevation(&camera_ops::azimuth(&cam, -d.x as f64 * k), d.y as f64 * k);
            } else if resp.dragged_by(PointerButton::Secondary) {
                // Dragging up zooms in.
                c = camera_ops::dolly(&cam, (1.0 - 0.01 * d.y as f64).clamp(0.5, 2.0));
            }
        }
        if resp.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y) as f64;
            if scroll != 0.0 {
                c = camera_ops::dolly(&c, (1.0 + 0.002 * scroll).clamp(0.5, 2.0));
            }
        }
        let moved = c != cam;
        if moved {
            self.session.scene.camera = c;
        }
        moved
    }

    /// Sets the transfer function; `colors_only` tries a recolour without new particles.
    /// Returns whether the picture must be drawn anew.
    fn set_tf(&mut self, tf: pbvr_core::Result<TransferFunction>, colors_only: bool) -> bool {
        match tf {
            Ok(tf) => {
                self.session.scene.transfer_function = tf;
                if colors_only && self.session.recolor() {
                    self.upload_pending = true;
                    return false;
                }
                self.session.touch();
                true
            }
            Err(e) => {
                self.status = format!("transfer function: {e}");
                false
            }
        }
    }
}

impl ViewerApp {
    /// The side panel; returns whether something changed that needs a new budgeted frame.
    fn side_panel(&mut self, ui: &mut egui::Ui) -> bool {
        let mut changed = false;
        if let Some(n) = &self.notice {
            ui.colored_label(Color32::from_rgb(255, 200, 80), n);
            ui.separator();
        }
        ui.heading("Frame");
        let mut target = self.session.controller.target_ms;
        ui.horizontal(|ui| {
            let l = ui.label("target ms");
            if ui.add(egui::DragValue::new(&mut target).range(1.0..=2000.0).speed(0.5)).labelled_by(l.id).changed() {
                self.session.controller.target_ms = target;
            }
        });
        let k = self.session.knobs();
        let candidates = self.shown_candidates;
        ui.monospace(format!("measured  {:7.1} ms", self.last_ms));
        ui.monospace(format!("particles {:>10}", candidates));
        if let Some(p) = k.particles {
            ui.monospace(format!("p_max     {:>10}", p));
        }
        ui.monospace(format!("level l   {:>10}", k.level));
        let (w, h) = self.session.controller.scaled_size(k.scale);
        ui.monospace(format!("image     {:>10}", format!("{w}x{h}")));
        ui.monospace(format!("ensembles {:>4} / {}", self.session.ensembles(), self.session.max_ensembles));
        let mut max_e = self.session.max_ensembles;
        if ui.add(egui::Slider::new(&mut max_e, 1..=256).text("max ensembles")).changed() {
            self.session.max_ensembles = max_e;
        }

        ui.separator();
        ui.heading("Camera");
        ui.horizontal_wrapped(|ui| {
            let bounds = self.session.mesh().bounds;
            if ui.button("Reset").clicked() {
                match camera_ops::reset(&self.session.scene.camera, &bounds) {
                    Ok(c) => {
                        self.session.scene.camera = c;
                        changed = true;
                    }
                    Err(e) => self.status = format!("{e:#}"),
                }
            }
            for v in AxisView::ALL {
                if ui.button(v.label()).clicked() {
                    match v.camera(&self.session.scene.camera, &bounds) {
                        Ok(c) => {
                            self.session.scene.camera = c;
                            changed = true;
                        }
                        Err(e) => self.status = format!("{e:#}"),
                    }
                }
            }
        });

        ui.separator();
        ui.heading("Transfer function");
        changed |= self.tf_editor(ui);

        ui.separator();
        ui.heading("Shading");
        changed |= self.shading_editor(ui);

        if self.session.volumes().len() > 1 || self.loader.is_some() {
            ui.separator();
            ui.heading("Volumes");
            if let Some(l) = &self.loader {
                ui.add(egui::ProgressBar::new(l.fraction()).text(format!("loading {} of {}", l.done + 1, l.total)));
            }
            let n = self.session.volumes().len();
            let mut i = self.session.current();
            let time = self.session.volumes()[i].time;
            if ui.add(egui::Slider::new(&mut i, 0..=n - 1).text(format!("t = {time}"))).changed() {
                changed |= self.show_volume(i);
            }
            ui.horizontal(|ui| {
                if ui.button(if self.playing { "Pause" } else { "Play" }).clicked() {
                    self.playing = !self.playing;
                    self.last_play = Instant::now();
                }
                ui.add(egui::DragValue::new(&mut self.play_fps).range(0.5..=120.0).suffix(" fps"));
            });
        }

        ui.separator();
        ui.heading("Save");
        ui.horizontal(|ui| {
            let l = ui.label("PNG");
            ui.text_edit_singleline(&mut self.screenshot_path).labelled_by(l.id);
            if ui.button("Screenshot").clicked() {
                let p = PathBuf::from(&self.screenshot_path);
                match self.session.request_picture() {
                    Ok(()) => self.pending_shot = Some(p),
                    Err(e) => self.status = format!("{e:#}"),
                }
            }
        });
        ui.horizontal(|ui| {
            let l = ui.label("scene");
            ui.text_edit_singleline(&mut self.scene_path).labelled_by(l.id);
            if ui.button("Save scene").clicked() {
                let p = PathBuf::from(&self.scene_path);
                self.status = match self.save_scene(&p) {
                    Ok(()) => format!("saved {} (pbvr render {} -o OUT.png)", p.display(), p.display()),
                    Err(e) => format!("{e:#}"),
                };
            }
        });
        if !self.status.is_empty() {
            ui.separator();
            ui.label(&self.status);
        }
        changed
    }

    /// The shading block: on/off and smooth or flat normals draw new particles; the
    /// coefficients, two-sided lighting and the light (the headlight, or an eye-space direction
    /// set by dragging in the pad: it turns with the camera) are applied at resolve, so they
    /// recolour the shown particles. Returns whether a new frame is needed.
    fn shading_editor(&mut self, ui: &mut egui::Ui) -> bool {
        use pbvr_core::scene::shading::{Light, NormalsKind};
        let before = self.session.scene.shading;
        let mut sh = before;
        ui.horizontal(|ui| {
            ui.checkbox(&mut sh.enabled, "shade by the gradient");
            ui.add_enabled_ui(sh.enabled, |ui| {
                ui.radio_value(&mut sh.normals, NormalsKind::Smooth, "smooth");
                ui.radio_value(&mut sh.normals, NormalsKind::Flat, "flat");
            });
        });
        ui.add_enabled_ui(sh.enabled, |ui| {
            ui.horizontal(|ui| {
                for (label, v, hi) in [
                    ("ambient", &mut sh.ambient, 1.0),
                    ("diffuse", &mut sh.diffuse, 1.0),
                    ("specular", &mut sh.specular, 1.0),
                ] {
                    let l = ui.label(label);
                    ui.add(egui::DragValue::new(v).range(0.0..=hi).speed(0.01)).labelled_by(l.id);
                }
            });
            ui.horizontal(|ui| {
                let l = ui.label("power");
                ui.add(egui::DragValue::new(&mut sh.specular_power).range(0.0..=200.0).speed(0.5)).labelled_by(l.id);
                ui.checkbox(&mut sh.two_sided, "two-sided");
                let mut head = sh.light == Light::Headlight;
                if ui.checkbox(&mut head, "headlight").changed() {
                    sh.light = if head { Light::Headlight } else { Light::Direction([0.4, 0.4, -0.82]) };
                }
            });
            if let Light::Direction(d) = sh.light {
                // The pad: the light's eye-space x and y (z towards the scene), dragged.
                let (rect, resp) = ui.allocate_exact_size(Vec2::splat(72.0), Sense::click_and_drag());
                let c = rect.center();
                let r = rect.width() * 0.5;
                let p = ui.painter();
                p.circle_stroke(c, r, egui::Stroke::new(1.0, Color32::GRAY));
                p.circle_filled(Pos2::new(c.x + d[0] as f32 * r, c.y - d[1] as f32 * r), 4.0, Color32::YELLOW);
                if let Some(at) = resp.interact_pointer_pos() {
                    let (mut x, mut y) = (((at.x - c.x) / r) as f64, ((c.y - at.y) / r) as f64);
                    let m = (x * x + y * y).sqrt();
                    if m > 0.99 {
                        x *= 0.99 / m;
                        y *= 0.99 / m;
                    }
                    sh.light = Light::Direction([x, y, -(1.0 - x * x - y * y).max(0.0).sqrt()]);
                }
            }
        });
        if sh == before {
            return false;
        }
        self.session.scene.shading = sh;
        if sh.particle_part() == before.particle_part() && self.session.recolor() {
            self.upload_pending = true;
            return false;
        }
        self.session.touch();
        true
    }

    /// Writes the screenshot the button asked for once its picture has come back.
    fn poll_shot(&mut self) {
        let Some(path) = self.pending_shot.clone() else { return };
        let png = match self.poll_picture_png() {
            Ok(None) => return,
            Ok(Some(png)) => png,
            Err(e) => {
                self.pending_shot = None;
                self.status = format!("screenshot: {e:#}");
                return;
            }
        };
        self.pending_shot = None;
        self.status = match (self.save)(&path, &png) {
            Ok(()) => format!("saved {}", path.display()),
            Err(e) => format!("{e:#}"),
        };
    }

    /// Adds (or replaces) the derived field typed in the editor and draws it; an error (with
    /// the character at fault) goes to the status line and changes nothing.
    fn add_derived_field(&mut self) -> bool {
        let parsed = pbvr_core::derive::parse_assignment(&self.derive_text);
        let (name, text) = match parsed {
            Ok(p) => p,
            Err(e) => {
                self.status = format!("{e}");
                return false;
            }
        };
        let mut list = self.session.scene.derived_fields.clone();
        list.retain(|(n, _)| n != &name);
        list.push((name.clone(), text));
        if let Err(e) = self.session.set_derived_fields(list) {
            self.status = format!("{e:#}");
            return false;
        }
        let Ok(f) = self.session.mesh().field(&name) else { return false };
        if !(f.min.is_finite() && f.max.is_finite()) {
            self.status = format!("derived field '{name}' has no finite values");
            return true;
        }
        self.show_field(name.clone(), field_range(&f));
        self.histogram_key = (usize::MAX, String::new());
        self.status = format!("derived field '{name}' added");
        true
    }

    /// Draws field `name` (of range `range`): the transfer function follows it — wholly, or
    /// only its opacity points where a colour field of its own colours (`color_field`); on a
    /// bad transfer function the field stays as it was.
    fn show_field(&mut self, name: String, range: [f64; 2]) {
        let tf = self.session.scene.transfer_function.clone();
        let t = match self.session.scene.color_field.is_some() {
            false => rescaled(&tf, range),
            true => rescaled_apart(&tf, tf.range, range),
        };
        let old = std::mem::replace(&mut self.session.scene.field, name);
        if !self.set_tf(t, false) {
            self.session.scene.field = old;
        }
    }

    fn show_volume(&mut self, i: usize) -> bool {
        match self.session.show_volume(i) {
            Ok(()) => true,
            Err(e) => {
                self.status = format!("{e:#}");
                self.playing = false;
                false
            }
        }
    }

    /// Preset, range, unit distance, field, and the opacity points over the histogram.
    fn tf_editor(&mut self, ui: &mut egui::Ui) -> bool {
        let mut changed = false;
        let tf = self.session.scene.transfer_function.clone();
        // Field.
        let fields = field_choices(self.session.mesh());
        let mut field = self.session.scene.field.clone();
        egui::ComboBox::from_label("field").selected_text(field.clone()).show_ui(ui, |ui| {
            for f in &fields {
                ui.selectable_value(&mut field, f.clone(), f);
            }
        });
        if field != self.session.scene.field {
            match self.session.mesh().field(&field) {
                Ok(f) => {
                    self.show_field(field, field_range(&f));
                    return true;
                }
                Err(e) => self.status = format!("{e}"),
            }
        }
        // Colour by another field (the scene's color_field): its own colour range; the
        // opacity stays with `field`.
        const SAME: &str = "(the field)";
        let shown = self.session.scene.color_field.clone().unwrap_or_else(|| SAME.to_string());
        let mut color = shown.clone();
        egui::ComboBox::from_label("colour by").selected_text(color.clone()).show_ui(ui, |ui| {
            ui.selectable_value(&mut color, SAME.to_string(), SAME);
            for f in &fields {
                ui.selectable_value(&mut color, f.clone(), f);
            }
        });
        if color != shown {
            let target = (color != SAME && color != self.session.scene.field).then_some(color);
            let range = match &target {
                Some(c) => self.session.mesh().field(c).map(|f| field_range(&f)),
                None => Ok(tf.opacity_range()),
            };
            match range {
                Ok(range) => {
                    let old = self.session.scene.color_field.clone();
                    self.session.scene.color_field = target;
                    if !self.set_tf(rescaled_apart(&tf, range, tf.opacity_range()), false) {
                        self.session.scene.color_field = old;
                    }
                    return true;
                }
                Err(e) => self.status = format!("{e}"),
            }
        }
        // A derived field by expression (docs/scene.md): added to every volume, then drawn.
        let mut add = false;
        ui.horizontal(|ui| {
            let l = ui.label("derive");
            let edit = ui
                .add(
                    egui::TextEdit::singleline(&mut self.derive_text)
                        .hint_text("speed = sqrt(u^2 + v^2)")
                        .desired_width(170.0),
                )
                .labelled_by(l.id);
            add = ui.button("add").clicked() || (edit.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter)));
        });
        if add && !self.derive_text.trim().is_empty() {
            return self.add_derived_field();
        }
        // Colour map preset: a colour-only edit.
        let mut preset = String::new();
        ui.horizontal(|ui| {
            // 132 bundled presets: a filter narrows the list (case-insensitive substring).
            let l = ui.label("filter");
            ui.add(egui::TextEdit::singleline(&mut self.preset_filter).desired_width(90.0)).labelled_by(l.id);
            let filter = self.preset_filter.to_lowercase();
            egui::ComboBox::from_label("colour map").selected_text("choose…").show_ui(ui, |ui| {
                for name in presets::names().into_iter().filter(|n| n.to_lowercase().contains(&filter)) {
                    ui.selectable_value(&mut preset, name.to_string(), name);
                }
            });
        });
        if !preset.is_empty() {
            changed |= self.apply_preset(&preset);
        }
        // Range.
        let mut range = tf.range;
        let speed = (range[1] - range[0]).abs() * 0.005;
        let r = ui.horizontal(|ui| {
            let l = ui.label("range");
            let a = ui.add(egui::DragValue::new(&mut range[0]).speed(speed)).labelled_by(l.id).changed();
            let b = ui.add(egui::DragValue::new(&mut range[1]).speed(speed)).labelled_by(l.id).changed();
            a || b
        });
        if r.inner && range[0] < range[1] {
            let t = match self.session.scene.color_field.is_some() {
                false => rescaled(&tf, range),
                true => rescaled_apart(&tf, range, tf.opacity_range()),
            };
            changed |= self.set_tf(t, false);
        }
        let mut unit = tf.unit_distance;
        let u = ui.horizontal(|ui| {
            let l = ui.label("unit distance");
            let speed = unit * 0.01;
            ui.add(egui::DragValue::new(&mut unit).speed(speed).range(1e-9..=1e9)).labelled_by(l.id).changed()
        });
        if u.inner && unit > 0.0 {
            let new = TransferFunction::new(tf.range, tf.rgb_points.clone(), tf.opacity_points.clone(), unit)
                .map(|t| TransferFunction { opacity_range: tf.opacity_range, ..t });
            changed |= self.set_tf(new, false);
        }
        changed |= self.opacity_editor(ui);
        changed
    }

    /// Opacity points over the histogram: drag a point, double-click to add, right-click to
    /// remove (the end points stay).
    fn opacity_editor(&mut self, ui: &mut egui::Ui) -> bool {
        self.refresh_histogram();
        let tf = self.session.scene.transfer_function.clone();
        let width = ui.available_width().max(100.0);
        let (rect, resp) = ui.allocate_exact_size(Vec2::new(width, 140.0), Sense::click_and_drag());
        let painter = ui.painter_at(rect);
        painter.rect_filled(rect, 2.0, Color32::from_gray(24));
        let [lo, hi] = tf.opacity_range();
        let to_screen = |x: f64, a: f64| {
            Pos2::new(
                rect.left() + ((x - lo) / (hi - lo)) as f32 * rect.width(),
                rect.bottom() - a as f32 * rect.height(),
            )
        };
        let from_screen = |p: Pos2| {
            let x = lo + ((p.x - rect.left()) / rect.width()) as f64 * (hi - lo);
            let a = ((rect.bottom() - p.y) / rect.height()) as f64;
            (x.clamp(lo, hi), a.clamp(0.0, 1.0))
        };
        // Histogram (log counts), coloured by the colour map.
        let max = self.histogram.iter().map(|c| ((*c as f64) + 1.0).ln()).fold(0.0, f64::max).max(1e-9);
        let n = self.histogram.len().max(1);
        for (i, c) in self.histogram.iter().enumerate() {
            let x0 = rect.left() + i as f32 / n as f32 * rect.width();
            let x1 = rect.left() + (i + 1) as f32 / n as f32 * rect.width();
            let hgt = (((*c as f64) + 1.0).ln() / max) as f32 * rect.height();
            let s = lo + (i as f64 + 0.5) / n as f64 * (hi - lo);
            let col = tf.color(s);
            let col = Color32::from_rgb((col[0] * 140.0) as u8, (col[1] * 140.0) as u8, (col[2] * 140.0) as u8);
            painter.rect_filled(
                Rect::from_min_max(Pos2::new(x0, rect.bottom() - hgt), Pos2::new(x1, rect.bottom())),
                0.0,
                col,
            );
        }
        let pts: Vec<Pos2> = tf.opacity_points.iter().map(|&(x, a)| to_screen(x, a)).collect();
        painter.add(egui::Shape::line(pts.clone(), Stroke::new(1.5, Color32::WHITE)));
        for p in &pts {
            painter.circle_filled(*p, 4.0, Color32::YELLOW);
        }
        let nearest = |pos: Pos2| {
            pts.iter()
                .enumerate()
                .map(|(i, p)| (i, p.distance(pos)))
                .filter(|(_, d)| *d < 10.0)
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .map(|(i, _)| i)
        };
        let mut points = tf.opacity_points.clone();
        let mut edited = false;
        if resp.drag_started() {
            self.dragging_point = resp.interact_pointer_pos().and_then(nearest);
        }
        if resp.dragged() {
            if let (Some(i), Some(pos)) = (self.dragging_point, resp.interact_pointer_pos()) {
                if i < points.len() {
                    let (mut x, a) = from_screen(pos);
                    // Points keep their order; the end points keep their x.
                    if i == 0 || i + 1 == points.len() {
                        x = points[i].0;
                    } else {
                        x = x.clamp(points[i - 1].0, points[i + 1].0);
                    }
                    points[i] = (x, a);
                    edited = true;
                }
            }
        }
        if resp.drag_stopped() {
            self.dragging_point = None;
        }
        if resp.double_clicked() {
            if let Some(pos) = resp.interact_pointer_pos() {
                let (x, a) = from_screen(pos);
                let at = points.partition_point(|p| p.0 <= x);
                points.insert(at, (x, a));
                edited = true;
            }
        }
        if resp.secondary_clicked() {
            if let Some(i) = resp.interact_pointer_pos().and_then(nearest) {
                if i > 0 && i + 1 < points.len() {
                    points.remove(i);
                    edited = true;
                }
            }
        }
        if edited {
            let new = TransferFunction::new(tf.range, tf.rgb_points.clone(), points, tf.unit_distance)
                .map(|t| TransferFunction { opacity_range: tf.opacity_range, ..t });
            return self.set_tf(new, false);
        }
        false
    }
}

impl eframe::App for ViewerApp {
    #[cfg(target_arch = "wasm32")]
    fn as_any_mut(&mut self) -> Option<&mut dyn std::any::Any> {
        Some(&mut *self)
    }

    fn clear_color(&self, visuals: &egui::Visuals) -> [f32; 4] {
        visuals.panel_fill.to_normalized_gamma_f32()
    }

    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        // Frames on a device beside the window (the browser's WebGPU, shown by read-back): the
        // next is drawn once the device has finished the last, so that the measured time is
        // the device's and the queue never runs ahead; meanwhile the window only repaints.
        let gated = self.native.is_none() && self.session.device_busy();
        let now = Instant::now();
        let measured = if gated {
            None
        } else {
            let m = self.last_start.map(|t| (now - t).as_secs_f64() * 1e3 - self.excluded_ms);
            self.excluded_ms = 0.0;
            self.last_start = Some(now);
            m
        };
        if let Some(ms) = measured {
            if self.last_info.as_ref().is_some_and(|i| i.drew) {
                self.last_ms = ms;
            }
            self.session.observe(ms);
        }
        // Files dropped on the window: read from disk on the desktop, given as bytes in the browser.
        let dropped: Vec<egui::DroppedFileHandle> = ctx.input(|i| i.raw.dropped_files.clone());
        if !dropped.is_empty() {
            match self.on_drop.as_mut() {
                Some(f) => f(dropped),
                None => self.read_dropped(dropped),
            }
        }
        self.open_pending();
        self.poll_loader();
        self.poll_shot();
        if self.playing
            && self.session.volumes().len() > 1
            && self.last_play.elapsed().as_secs_f64() >= 1.0 / self.play_fps
        {
            self.last_play = Instant::now();
            let next = (self.session.current() + 1) % self.session.volumes().len();
            self.show_volume(next);
        }

        if let Some(n) = self.close_after_shot.as_mut() {
            *n += 1;
            let written = self.window_shot.as_ref().is_some_and(|d| d.load(Ordering::Relaxed));
            if written || *n > 120 {
                ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            }
            ctx.request_repaint();
        }
        let mut moving = false;
        if !gated {
            moving = self.script_frame(&ctx, measured).unwrap_or(false);
            moving |= self.orbit_frame(measured);
        }
        let mut changed = false;
        // The panels draw no fill of their own: the window's clear colour is their background
        // (`clear_color`), so each pixel is shaded once less (software rasterisers such as
        // lavapipe pay per fragment; see docs/viewer.md).
        let style = ctx.global_style();
        let side = egui::Frame::side_top_panel(&style).fill(Color32::TRANSPARENT);
        let central = egui::Frame::central_panel(&style).fill(Color32::TRANSPARENT);
        egui::Panel::left("controls").default_size(PANEL_WIDTH - 20.0).frame(side).show(ui, |ui| {
            egui::ScrollArea::vertical().show(ui, |ui| {
                changed |= self.side_panel(ui);
            });
        });
        egui::CentralPanel::default().frame(central).show(ui, |ui| {
            changed |= self.view_panel(ui);
        });
        moving |= changed;

        if gated {
            // What changed waits for the next frame that draws.
            self.held_change |= moving;
            self.show_host_copy(&ctx);
            if !self.device_wakes {
                ctx.request_repaint();
            }
            return;
        }
        moving |= std::mem::take(&mut self.held_change);
        match self.session.step(moving) {
            Ok(info) => {
                if info.drew {
                    self.frames += 1;
                    if self.native.is_some() {
                        self.upload(&ctx);
                    }
                }
                if let Some(st) = &info.stats {
                    self.shown_candidates = st.candidates;
                }
                self.upload_pending = false;
                self.script_after(&info);
                // A frame drawn beside the window wakes it when its picture is back
                // (`keep_on_device`): one repaint a frame, which shows it and draws the next.
                let woken = self.device_wakes && info.drew;
                let busy = (info.drew || moving) && !woken;
                self.last_info = Some(info);
                if busy
                    || self.scripted.is_some()
                    || self.loader.is_some()
                    || self.playing
                    || self.pending_shot.is_some()
                {
                    ctx.request_repaint();
                }
            }
            Err(e) => {
                self.status = format!("render failed: {e:#}");
                self.error = Some(format!("render failed: {e:#}"));
                if self.scripted.is_some() {
                    self.fail(&ctx, format!("render failed: {e:#}"));
                }
            }
        }
        if self.upload_pending && self.native.is_some() {
            self.upload(&ctx);
        }
        self.upload_pending = false;
        self.show_host_copy(&ctx);
    }
}

/// The window's widgets driven headless by egui's test harness (kittest), painted by its wgpu
/// renderer (lavapipe in CI): buttons, the mouse on the picture, the colour-map preset.
#[cfg(test)]
mod ui_tests {
    use super::*;
    use egui_kittest::kittest::Queryable as _;
    use egui_kittest::Harness;
    use pbvr_core::Scene;

    const SCENE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/scenes/rfa_small.json");

    fn harness(max_ensembles: u32) -> Harness<'static, ViewerApp> {
        harness_sized(max_ensembles, Vec2::new(1000.0, 620.0))
    }

    /// [`harness`] in a window of `size` (a tall one shows the whole side panel).
    fn harness_sized(max_ensembles: u32, size: Vec2) -> Harness<'static, ViewerApp> {
        let path = Path::new(SCENE);
        assert!(path.is_file(), "test data missing: {}", path.display());
        let scene = Scene::load(path).unwrap();
        let mesh = pbvr_core::load(scene.mesh_path().unwrap()).unwrap().mesh;
        let volume = Volume { mesh: Arc::new(mesh), path: scene.mesh.clone(), time: 0.0 };
        let mut session = Session::new(vec![volume], scene, Box::new(CpuBackend::default()), 1e3).unwrap();
        session.max_ensembles = max_ensembles;
        let app = ViewerApp::new(session, None, None, Arc::new(Mutex::new(None)));
        Harness::builder().with_size(size).wgpu().build_eframe(move |_cc| app)
    }

    fn steps(h: &mut Harness<'_, ViewerApp>, n: usize) {
        for _ in 0..n {
            h.step();
        }
    }

    #[test]
    fn window_errors_say_what_to_do() {
        assert!(window_error("neither WAYLAND_DISPLAY nor WAYLAND_SOCKET nor DISPLAY is set").contains("xvfb-run"));
        assert!(window_error("WGPU error: Failed to create surface for any enabled backend").contains("Vulkan driver"));
        assert_eq!(window_error("something else"), "the window failed: something else");
    }

    #[test]
    fn axis_view_buttons_frame_the_mesh_along_their_axis() {
        let mut h = harness(1);
        steps(&mut h, 2);
        let before = h.state().session.picture().clone();
        h.get_by_label("+X").click();
        steps(&mut h, 2);
        let c = h.state().session.scene.camera;
        let look = (c.focal_point - c.position).normalize();
        assert!(look.abs_diff_eq(glam::DVec3::X, 1e-9), "+X looks along {look:?}");
        let centre = glam::DVec3::from(h.state().session.mesh().bounds.center());
        assert!(c.focal_point.abs_diff_eq(centre, 1e-9), "focal point {:?}, centre {centre:?}", c.focal_point);
        assert!(*h.state().session.picture() != before, "the picture did not follow the camera");
    }

    #[test]
    fn dragging_the_picture_rotates_about_the_focal_point() {
        let mut h = harness(1);
        steps(&mut h, 2);
        let c0 = h.state().session.scene.camera;
        // The picture fills the central panel, right of the 320-point side panel.
        let (a, b) = (Pos2::new(640.0, 300.0), Pos2::new(720.0, 300.0));
        h.hover_at(a);
        h.step();
        h.drag_at(a);
        h.step();
        h.hover_at(b);
        h.step();
        h.drop_at(b);
        steps(&mut h, 2);
        let c1 = h.state().session.scene.camera;
        assert!(c1.position != c0.position, "a left-drag did not move the camera");
        assert_eq!(c1.focal_point, c0.focal_point, "a rotation keeps the focal point");
        let (d0, d1) = ((c0.position - c0.focal_point).length(), (c1.position - c1.focal_point).length());
        assert!((d0 - d1).abs() < 1e-9 * d0, "a rotation keeps the distance: {d0} → {d1}");
    }

    #[test]
    fn a_colour_map_preset_recolours_the_same_particles() {
        let mut h = harness(1);
        steps(&mut h, 3);
        // "erdc_iceFire_H" is far down the 132 names: the filter brings it into the list.
        let target = "erdc_iceFire_H";
        assert!(presets::lookup(target).is_some(), "{target} is bundled");
        assert!(presets::names().iter().position(|n| *n == target).unwrap() > 40, "{target} should be far down");
        h.get_by_label("filter").click();
        h.step();
        h.get_by_label("filter").type_text("icefire_h");
        steps(&mut h, 2);
        h.get_by_label("colour map").click();
        steps(&mut h, 2);
        h.get_by_label(target).click();
        steps(&mut h, 2);
        let s = &h.state().session;
        let tf = &s.scene.transfer_function;
        let want = presets::lookup(target).unwrap().scaled_to(tf.range);
        assert_eq!(tf.rgb_points, want, "the preset's colours over the range");
        assert_eq!(s.ensembles(), 1);
        // The shown picture is what a fresh render of the edited scene gives (same particles).
        let (fresh, _) = pbvr_core::render(s.mesh(), &s.rest_scene(), &Default::default()).unwrap();
        assert!(fresh == *s.picture(), "the recoloured picture is not the edited scene's");
    }

    /// The shading checkbox lights the picture (the edited scene's, drawn anew); a coefficient
    /// changed afterwards recolours the same particles (the picture is a fresh render of the
    /// edited scene), and the headlight turned off gives a light to drag.
    #[test]
    fn shading_is_switched_on_and_relit_by_its_coefficients() {
        let mut h = harness_sized(1, Vec2::new(1000.0, 1400.0));
        steps(&mut h, 3);
        let unshaded = h.state().session.picture().clone();
        h.get_by_label("shade by the gradient").click();
        steps(&mut h, 3);
        let s = &h.state().session;
        assert!(s.scene.shading.enabled, "the checkbox turns shading on");
        assert!(*s.picture() != unshaded, "shading changed the picture");
        let (fresh, _) = pbvr_core::render(s.mesh(), &s.rest_scene(), &Default::default()).unwrap();
        assert!(fresh == *s.picture(), "the shaded picture is not the scene's");
        h.get_by_label("headlight").click();
        steps(&mut h, 3);
        let s = &h.state().session;
        assert!(matches!(s.scene.shading.light, pbvr_core::scene::shading::Light::Direction(_)));
        assert_eq!(s.ensembles(), 1, "a new light is a recolour of the one ensemble shown");
        let (fresh, _) = pbvr_core::render(s.mesh(), &s.rest_scene(), &Default::default()).unwrap();
        assert!(fresh == *s.picture(), "the relit picture is not the edited scene's");
    }

    /// "colour by" another field: that field's range colours, the opacity points stay in the
    /// drawn field's units (opacity_range), and the picture is the edited scene's; back to
    /// "(the field)" restores one range. A derived field typed in the editor is drawn.
    #[test]
    fn colour_by_another_field_and_a_typed_derived_field() {
        let mut h = harness(1);
        steps(&mut h, 3);
        let before = h.state().session.scene.transfer_function.clone();
        h.get_by_label("colour by").click();
        steps(&mut h, 2);
        h.get_by_label("damage").click();
        steps(&mut h, 3);
        let s = &h.state().session;
        let damage = s.mesh().field("damage").unwrap();
        let tf = &s.scene.transfer_function;
        assert_eq!(s.scene.color_field.as_deref(), Some("damage"));
        assert_eq!(tf.range, [damage.min, damage.max]);
        assert_eq!((&tf.opacity_points, tf.opacity_range()), (&before.opacity_points, before.range));
        let (fresh, _) = pbvr_core::render(s.mesh(), &s.rest_scene(), &Default::default()).unwrap();
        assert!(fresh == *s.picture(), "the picture is not the edited scene's");
        h.get_by_label("colour by").click();
        steps(&mut h, 2);
        h.get_by_label("(the field)").click();
        steps(&mut h, 2);
        let tf = &h.state().session.scene.transfer_function;
        assert_eq!(h.state().session.scene.color_field, None);
        assert_eq!((tf.range, tf.opacity_range), (before.range, None));
        // A derived field, typed and added, becomes the field drawn.
        h.get_by_label("derive").click();
        h.step();
        h.get_by_label("derive").type_text("cool = 100 - temperature");
        steps(&mut h, 2);
        h.get_by_label("add").click();
        steps(&mut h, 3);
        let s = &h.state().session;
        assert_eq!(s.scene.field, "cool", "status: {}", h.state().status);
        assert_eq!(s.scene.derived_fields, vec![("cool".to_string(), "100 - temperature".to_string())]);
        assert_eq!(s.mesh().field("cool").unwrap().max, 100.0 - s.mesh().field("temperature").unwrap().min);
    }

    /// The GPU backend on the harness's own wgpu device, resident: the window samples the
    /// device's texture. No frame waits for the device or reads the picture back (only the
    /// counters, asynchronously), the window shows the volume, and the picture read back on
    /// demand is the CPU backend's render of the rest scene.
    #[test]
    fn the_gpu_frame_stays_on_the_device_and_the_window_shows_it() {
        let path = Path::new(SCENE);
        let scene = Scene::load(path).unwrap();
        let mesh = pbvr_core::load(scene.mesh_path().unwrap()).unwrap().mesh;
        let volume = Volume { mesh: Arc::new(mesh), path: scene.mesh.clone(), time: 0.0 };
        // The harness's device asked for as the viewer's window asks for it.
        let egui_wgpu::WgpuSetup::CreateNew(setup) = egui_kittest::wgpu::default_wgpu_setup() else {
            panic!("kittest's default wgpu setup creates its device")
        };
        let setup = egui_wgpu::WgpuSetup::CreateNew(shared_device(setup));
        let mut h = Harness::builder().with_size(Vec2::new(1000.0, 620.0)).wgpu_setup(setup).build_eframe(move |cc| {
            let backend = backend_on(cc, BackendChoice::Gpu).expect("the GPU backend on the harness's device");
            let mut session = Session::new(vec![volume], scene, backend, 1e3).unwrap();
            session.max_ensembles = 3;
            let mut app = ViewerApp::new(session, None, None, Arc::new(Mutex::new(None)));
            app.show_resident(cc.wgpu_render_state.as_ref());
            app
        });
        // The harness ran frames while it was built; start the picture again and watch them.
        h.state_mut().session.touch();
        let mut stats = Vec::new();
        for _ in 0..6 {
            h.step();
            if let Some(st) = h.state().last_info.as_ref().and_then(|i| i.stats.clone()) {
                stats.push(st);
            }
        }
        assert!(h.state().session.resident(), "the GPU session is resident");
        assert!(stats.len() >= 3, "{} frames drew; status: {}", stats.len(), h.state().status);
        for st in &stats {
            assert_eq!(st.device.host_waits, 0, "a resident frame waited: {:?}", st.device);
            assert!(st.device.readback_bytes <= 4096, "a resident frame read back {:?}", st.device);
            assert!(st.device.submits <= 2, "{:?}", st.device);
        }
        let img = h.render().expect("kittest's wgpu renderer (lavapipe where there is no GPU)");
        let bright = img.enumerate_pixels().filter(|(x, _, p)| *x > 340 && p.0[0].max(p.0[1]).max(p.0[2]) > 60).count();
        assert!(bright > 200, "only {bright} bright pixels in the picture area");
        let app = h.state_mut();
        let rest = app.session.rest_scene();
        assert_eq!(rest.pbvr.ensembles, 3, "three ensembles accumulated at rest");
        let shown = app.session.read_picture().unwrap().clone();
        let (cpu, _) = pbvr_core::render(app.session.mesh(), &rest, &Default::default()).unwrap();
        let (a, b) = (shown.to_rgb8(), cpu.to_rgb8());
        let within = a
            .chunks_exact(3)
            .zip(b.chunks_exact(3))
            .filter(|(p, q)| p.iter().zip(*q).all(|(s, t)| s.abs_diff(*t) <= 2))
            .count();
        let frac = within as f64 / (shown.width * shown.height) as f64;
        assert!(frac >= 0.995, "the resident picture is {:.3} % within 2/255 of the CPU's", 100.0 * frac);
    }

    #[test]
    fn the_window_paints_the_picture_through_wgpu() {
        let mut h = harness(1);
        steps(&mut h, 3);
        let img = h.render().expect("kittest's wgpu renderer (lavapipe where there is no GPU)");
        // The picture area (right of the side panel) holds the rendered volume: bright pixels.
        let bright = img.enumerate_pixels().filter(|(x, _, p)| *x > 340 && p.0[0].max(p.0[1]).max(p.0[2]) > 60).count();
        assert!(bright > 200, "only {bright} bright pixels in the picture area");
    }
}

//! The page's start: what the address asks for (`?mesh=`, `&scene=`, `&backend=cpu`,
//! `&budget_ms=`), whether WebGPU gives an adapter, the first volume (fetched, or a
//! generated demo block), and the viewer started in the page's first `<canvas>` — on WebGPU
//! with the GPU backend, else on WebGL with the CPU backend and a notice saying why.

use crate::fetch;
use eframe::egui_wgpu;
use eframe::wgpu;
use pbvr_core::backend::{Backend, CpuBackend};
use pbvr_viewer::app::{BackendChoice, ViewerApp};
use pbvr_viewer::session::{Session, Volume};
use std::cell::RefCell;
use std::path::PathBuf;
use std::sync::Arc;
use wasm_bindgen::prelude::*;
use wasm_bindgen::JsCast;

/// What the page found out at start, for `pbvr.status()`.
#[derive(Clone, Debug, Default)]
pub(crate) struct PageInfo {
    /// The WebGPU adapter's description, or why there is none.
    pub adapter: String,
    /// Milliseconds the first mesh took to fetch and read.
    pub load_ms: f64,
}

thread_local! {
    static RUNNER: RefCell<Option<eframe::WebRunner>> = const { RefCell::new(None) };
    static INFO: RefCell<PageInfo> = RefCell::new(PageInfo::default());
}

/// What the page found out at start.
pub(crate) fn info() -> PageInfo {
    INFO.with(|i| i.borrow().clone())
}

/// Runs `f` on the viewer (between its frames; the page has one thread).
pub(crate) fn with_app<R>(f: impl FnOnce(&mut ViewerApp) -> R) -> Result<R, String> {
    let runner = RUNNER.with(|r| r.borrow().clone()).ok_or("the viewer has not started")?;
    let mut app = runner.app_mut::<ViewerApp>().ok_or("the viewer is busy or has stopped")?;
    Ok(f(&mut app))
}

/// The address's query.
struct Query {
    cpu: bool,
    mesh: Option<String>,
    scene: Option<String>,
    budget_ms: Option<f64>,
    size: Option<(u32, u32)>,
    /// `present=webgpu`: the window itself on WebGPU, the frame shown from the device.
    present_webgpu: bool,
}

fn query() -> Query {
    let search = web_sys::window().and_then(|w| w.location().search().ok()).unwrap_or_default();
    let p = web_sys::UrlSearchParams::new_with_str(&search).ok();
    let get = |k: &str| p.as_ref().and_then(|p| p.get(k)).filter(|v| !v.is_empty());
    Query {
        cpu: get("backend").is_some_and(|b| b == "cpu"),
        mesh: get("mesh"),
        scene: get("scene"),
        budget_ms: get("budget_ms").and_then(|b| b.parse().ok()).filter(|b: &f64| b.is_finite() && *b > 0.0),
        present_webgpu: get("present").is_some_and(|p| p == "webgpu"),
        size: get("size")
            .and_then(|s| pbvr_core::scene::overrides::parse_size(&s))
            .filter(|&(w, h)| (16..=8192).contains(&w) && (16..=8192).contains(&h)),
    }
}

/// A WebGPU adapter's description and whether it is a fallback (software) one, or why
/// there is none.
async fn webgpu_adapter() -> Result<(String, bool), String> {
    let nav = web_sys::window().ok_or("no window")?.navigator();
    let gpu = js_sys::Reflect::get(&nav, &"gpu".into()).unwrap_or(JsValue::UNDEFINED);
    if gpu.is_undefined() || gpu.is_null() {
        return Err("this browser has no WebGPU (navigator.gpu is missing)".into());
    }
    let request: js_sys::Function = js_sys::Reflect::get(&gpu, &"requestAdapter".into())
        .ok()
        .and_then(|f| f.dyn_into().ok())
        .ok_or("navigator.gpu.requestAdapter is missing")?;
    let promise: js_sys::Promise =
        request.call0(&gpu).map_err(fetch::js_error)?.dyn_into().map_err(|_| "requestAdapter gave no promise")?;
    let adapter = wasm_bindgen_futures::JsFuture::from(promise).await.map_err(fetch::js_error)?;
    if adapter.is_null() || adapter.is_undefined() {
        return Err("WebGPU gave no adapter (switched off, or no usable GPU)".into());
    }
    let info = js_sys::Reflect::get(&adapter, &"info".into()).unwrap_or(JsValue::UNDEFINED);
    let field = |k: &str| js_sys::Reflect::get(&info, &k.into()).ok().and_then(|v| v.as_string()).unwrap_or_default();
    let fallback = js_sys::Reflect::get(&info, &"isFallbackAdapter".into()).ok().and_then(|v| v.as_bool());
    let name = [field("vendor"), field("architecture"), field("description")]
        .into_iter()
        .filter(|s| !s.is_empty())
        .collect::<Vec<_>>()
        .join(" ");
    Ok((if name.is_empty() { "WebGPU adapter".into() } else { name }, fallback.unwrap_or(false)))
}

/// A WebGPU device of the page's own for the GPU backend (the window draws on WebGL).
async fn own_device() -> Result<pbvr_gpu::Gpu, String> {
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle();
    desc.backends = wgpu::Backends::BROWSER_WEBGPU;
    let instance = wgpu::Instance::new(desc);
    let adapter = instance
        .request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
            apply_limit_buckets: false,
        })
        .await
        .map_err(|e| format!("no WebGPU adapter: {e}"))?;
    let options = pbvr_gpu::GpuOptions::default();
    let desc = pbvr_gpu::Gpu::device_descriptor(&adapter, options).map_err(|e| e.to_string())?;
    let (device, queue) =
        adapter.request_device(&desc).await.map_err(|e| format!("the WebGPU device request failed: {e}"))?;
    pbvr_gpu::Gpu::from_device(&adapter, device, queue, options).map_err(|e| e.to_string())
}

/// How the frames are drawn and shown.
pub(crate) enum Drawing {
    /// The GPU backend on a device of the page's own; the window on WebGL shows each picture
    /// read back without waiting.
    DeviceBesideWindow(pbvr_gpu::Gpu),
    /// The window on WebGPU and the GPU backend on its device: frames shown from the device.
    SharedDevice,
    /// The CPU backend; the window on WebGL.
    Cpu,
}

/// The demo volume of a page opened without `?mesh=`: `pbvr gen`'s block with the
/// Marschner–Lobb field.
fn demo() -> Result<(Volume, pbvr_core::Scene), String> {
    let mesh = pbvr_core::generate::Block::with_cells(60_000)
        .and_then(|b| b.build(&["marschner_lobb"]))
        .map_err(|e| e.to_string())?;
    let path = PathBuf::from("demo-block.vtu");
    let (mut scene, _) =
        pbvr_core::scene::SceneSpec::bare(&path).complete(&mesh, mesh.tets.len(), None).map_err(|e| e.to_string())?;
    scene.mesh = Some(path.clone());
    Ok((Volume { mesh: Arc::new(mesh), path: Some(path), time: 0.0 }, scene))
}

/// The first volumes (one, or a series' steps given at once), the first one's scene, the series
/// members still to load, and a load error (the page then starts on the demo and shows it).
pub(crate) type First = (Vec<Volume>, pbvr_core::Scene, Vec<(f64, PathBuf, Vec<u8>)>, Option<String>);

async fn first_volume(q: &Query) -> Result<First, String> {
    let (v, mut s, rest, e) = first_volume_unsized(q).await?;
    if let Some((w, h)) = q.size {
        s.camera = pbvr_viewer::with_image_size(&s.camera, w, h).map_err(|e| format!("{e:#}"))?;
    }
    Ok((v, s, rest, e))
}

async fn first_volume_unsized(q: &Query) -> Result<First, String> {
    let Some(url) = &q.mesh else {
        let (v, s) = demo()?;
        return Ok((vec![v], s, Vec::new(), None));
    };
    let opened = async {
        let files = fetch::files(url).await?;
        let (mut v, mut scene, rest) = pbvr_viewer::open_files(files).map_err(|e| format!("{e:#}"))?;
        if let Some(s) = &q.scene {
            let text = String::from_utf8(fetch::bytes(s).await?).map_err(|_| format!("{s}: not UTF-8 text"))?;
            let spec =
                pbvr_core::scene::SceneSpec::parse(&text, std::path::Path::new("")).map_err(|e| format!("{s}: {e}"))?;
            let cells = v.mesh.tets.len();
            scene = pbvr_viewer::session::scene_for(&mut v, spec, cells).map_err(|e| format!("{s}: {e:#}"))?;
        }
        Ok::<_, String>((v, scene, rest))
    };
    match opened.await {
        Ok((v, s, rest)) => Ok((vec![v], s, rest, None)),
        Err(e) => {
            let (v, s) = demo()?;
            Ok((vec![v], s, Vec::new(), Some(e)))
        }
    }
}

/// eframe's options: WebGPU with the device the GPU backend needs (`webgpu`: the two share
/// it), or WebGL for the window alone.
fn options(webgpu: bool) -> eframe::WebOptions {
    let mut setup = egui_wgpu::WgpuSetupCreateNew::without_display_handle();
    setup.instance_descriptor.backends = if webgpu { wgpu::Backends::BROWSER_WEBGPU } else { wgpu::Backends::GL };
    let setup = if webgpu { pbvr_viewer::app::shared_device(setup) } else { setup };
    eframe::WebOptions {
        wgpu_options: egui_wgpu::WgpuConfiguration {
            wgpu_setup: egui_wgpu::WgpuSetup::CreateNew(setup),
            ..Default::default()
        },
        ..Default::default()
    }
}

/// Reads dropped files (asynchronously, as browsers do) and opens them in the viewer.
fn read_dropped(handles: Vec<eframe::egui::DroppedFileHandle>) {
    wasm_bindgen_futures::spawn_local(async move {
        let mut files = Vec::new();
        for h in &handles {
            match h.bytes_async().await {
                Ok(b) => files.push((h.path().to_path_buf(), b)),
                Err(e) => {
                    let _ = with_app(|a| a.report_error(format!("{}: {e}", h.path().display())));
                    return;
                }
            }
        }
        let _ = with_app(|a| a.open_files(files));
    });
}

/// Starts the viewer in `canvas`, drawing as `drawing` says.
async fn start_on(
    canvas: web_sys::HtmlCanvasElement,
    drawing: Drawing,
    first: First,
    budget: f64,
    notice: Option<String>,
    size: Option<(u32, u32)>,
) -> Result<eframe::WebRunner, JsValue> {
    let (volumes, scene, rest, error) = first;
    let runner = eframe::WebRunner::new();
    let save: pbvr_viewer::app::SaveFn =
        Arc::new(|path, bytes| fetch::download(path, bytes).map_err(anyhow::Error::msg));
    let shared = matches!(drawing, Drawing::SharedDevice);
    let mut drawing = Some(drawing);
    runner
        .start(
            canvas,
            options(shared),
            Box::new(move |cc| {
                let cpu_because = |e: String| -> (Box<dyn Backend>, Option<String>) {
                    let why = format!("WebGPU cannot draw here ({e}): drawing on the CPU, on one thread.");
                    (Box::new(CpuBackend::default()), Some(why))
                };
                let (backend, notice): (Box<dyn Backend>, Option<String>) = match drawing.take() {
                    Some(Drawing::DeviceBesideWindow(gpu)) => match pbvr_gpu::GpuBackend::on(gpu) {
                        Ok(b) => (Box::new(b), notice),
                        Err(e) => cpu_because(e.to_string()),
                    },
                    Some(Drawing::SharedDevice) => match pbvr_viewer::app::backend_on(cc, BackendChoice::Gpu) {
                        Ok(b) => (b, notice),
                        Err(e) => cpu_because(format!("{e:#}")),
                    },
                    Some(Drawing::Cpu) | None => (Box::new(CpuBackend::default()), notice),
                };
                let session = Session::new(volumes, scene, backend, budget).map_err(|e| format!("{e:#}"))?;
                let mut app = ViewerApp::embedded(session, save, notice, cc.egui_ctx.clone());
                if shared {
                    app.make_resident(cc.wgpu_render_state.as_ref());
                } else {
                    app.keep_on_device();
                }
                app.load_more(rest);
                app.on_drop(Box::new(read_dropped));
                app.set_image_size(size);
                if let Some(e) = error {
                    app.report_error(e);
                }
                Ok(Box::new(app))
            }),
        )
        .await?;
    Ok(runner)
}

/// Shows `msg` in the page's banner (outside the canvas: the viewer could not start).
fn banner(msg: &str) {
    let el = web_sys::window().and_then(|w| w.document()).and_then(|d| d.get_element_by_id("pbvr-banner"));
    if let Some(el) = el {
        el.set_text_content(Some(msg));
        let _ = el.set_attribute("style", "display:block");
    }
    web_sys::console::error_1(&msg.into());
}

/// How a viewer draws, found out before it starts: the backend and window, the notice shown
/// above the controls, and the frame budget.
pub(crate) struct Choice {
    drawing: Drawing,
    notice: Option<String>,
    /// The frame budget, ms.
    pub budget: f64,
}

/// Chooses how to draw: the CPU when `cpu` (or without WebGPU, unless `need_gpu`: then an
/// error saying why), else WebGPU — beside the window, or sharing it with `present_webgpu`.
/// The budget is `budget_ms`, else 200 ms on a software adapter or the CPU, 60 Hz on a GPU.
pub(crate) async fn choose(
    cpu: bool,
    need_gpu: bool,
    present_webgpu: bool,
    budget_ms: Option<f64>,
) -> Result<Choice, String> {
    let adapter = if cpu { Err("backend=cpu".to_string()) } else { webgpu_adapter().await };
    if let (Err(why), true) = (&adapter, need_gpu) {
        return Err(format!("backend=gpu, but WebGPU cannot draw here: {why}"));
    }
    // A software adapter (SwiftShader) or the CPU on one thread: a 200 ms budget; a GPU: 60 Hz.
    let slow = adapter.as_ref().map_or(true, |(_, fallback)| *fallback);
    let budget = budget_ms.unwrap_or(if slow { 200.0 } else { 1000.0 / 60.0 });
    let notice = adapter.as_ref().err().map(|why| format!("No WebGPU ({why}): drawing on the CPU, on one thread."));
    INFO.with(|i| {
        i.borrow_mut().adapter = match &adapter {
            Ok((name, _)) => name.clone(),
            Err(why) => format!("none: {why}"),
        }
    });
    // WebGPU draws; the window shows its pictures through WebGL (a read-back a frame, without
    // waiting), or with `present=webgpu` from the device itself. Without a device, the CPU.
    let (drawing, notice) = match (&adapter, present_webgpu) {
        (Err(_), _) => (Drawing::Cpu, notice),
        (Ok(_), true) => (Drawing::SharedDevice, notice),
        (Ok(_), false) => match own_device().await {
            Ok(gpu) => (Drawing::DeviceBesideWindow(gpu), notice),
            Err(why) if need_gpu => return Err(format!("backend=gpu, but the WebGPU device failed: {why}")),
            Err(why) => {
                INFO.with(|i| i.borrow_mut().adapter = format!("none: {why}"));
                (Drawing::Cpu, Some(format!("No WebGPU device ({why}): drawing on the CPU, on one thread.")))
            }
        },
    };
    Ok(Choice { drawing, notice, budget })
}

/// The first volume again, for a second start on the CPU.
pub(crate) type Again = std::pin::Pin<Box<dyn std::future::Future<Output = Result<First, String>>>>;

/// Starts the viewer in `canvas` as `choice` says, on `first`; when a WebGPU window fails to
/// start, starts again on the CPU with `again`'s volume (unless `need_gpu`). Keeps the
/// runner for [`with_app`].
pub(crate) async fn launch(
    canvas: web_sys::HtmlCanvasElement,
    choice: Choice,
    first: First,
    size: Option<(u32, u32)>,
    need_gpu: bool,
    again: Again,
) -> Result<(), String> {
    let Choice { drawing, notice, budget } = choice;
    let retry = !matches!(drawing, Drawing::Cpu) && !need_gpu;
    let runner = match start_on(canvas.clone(), drawing, first, budget, notice, size).await {
        Ok(r) => r,
        Err(e) if retry => {
            // The window could not start: the CPU draws, WebGL shows it.
            let why = fetch::js_error(e);
            INFO.with(|i| i.borrow_mut().adapter = format!("none: WebGPU failed to start ({why})"));
            let notice = Some(format!("WebGPU failed to start ({why}): drawing on the CPU, on one thread."));
            start_on(canvas, Drawing::Cpu, again.await?, budget, notice, size).await.map_err(fetch::js_error)?
        }
        Err(e) => return Err(fetch::js_error(e)),
    };
    RUNNER.with(|r| *r.borrow_mut() = Some(runner));
    Ok(())
}

/// Stops the viewer and frees its canvas (the notebook widget's output cell cleared).
pub(crate) fn stop() {
    if let Some(r) = RUNNER.with(|r| r.borrow_mut().take()) {
        r.destroy();
    }
}

/// Records how long the first mesh took to fetch and read.
pub(crate) fn set_load_ms(ms: f64) {
    INFO.with(|i| i.borrow_mut().load_ms = ms);
}

async fn run() -> Result<(), String> {
    let q = query();
    let doc = web_sys::window().and_then(|w| w.document()).ok_or("no document")?;
    let canvas: web_sys::HtmlCanvasElement = doc
        .get_elements_by_tag_name("canvas")
        .item(0)
        .ok_or("the page has no <canvas>")?
        .dyn_into()
        .map_err(|_| "the first canvas is not a canvas")?;
    let choice = choose(q.cpu, false, q.present_webgpu, q.budget_ms).await?;
    let t0 = crate::api::now();
    let first = first_volume(&q).await?;
    set_load_ms(crate::api::now() - t0);
    let size = q.size;
    launch(canvas, choice, first, size, false, Box::pin(async move { first_volume(&q).await })).await?;
    // `window.pbvr` appears once the viewer runs: scripts wait for it.
    crate::api::install();
    Ok(())
}

/// The page's entry point (`index.html` calls it after loading the module): starts the
/// viewer in the page's first `<canvas>` on what the address asks for.
#[wasm_bindgen(js_name = startPage)]
pub fn start_page() {
    log_to_console();
    wasm_bindgen_futures::spawn_local(async {
        if let Err(e) = run().await {
            banner(&format!("pbvr could not start: {e}"));
        }
    });
}

/// wgpu's and eframe's warnings in the browser's console (once per module).
pub(crate) fn log_to_console() {
    let _ = eframe::WebLogger::init(log::LevelFilter::Warn);
}

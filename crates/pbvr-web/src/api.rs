//! `window.pbvr`, the page's interface for scripts and tests (docs/web.md; checks rely on
//! these names):
//!
//! - `status()`: `{frames, backend: "webgpu"|"cpu", adapter, last_frame_ms,
//!   ensembles_at_rest, error}` — `error` is null or the message of the last failed load or
//!   render (a successful load clears it) — and `load_ms` (the first mesh's fetch and read)
//!   and `budget_ms` (the frame budget), `knobs` (`{particles, level, scale}`: the frame
//!   controller's p_max — null in physical mode —, subpixel level l and render scale) and
//!   `candidates` (the last frame's particle candidates);
//! - `picture()`: a promise of the shown picture as PNG bytes (`Uint8Array`) at the render
//!   size of `saveScene()`'s `image`, read back from the device without blocking;
//! - `saveScene()`: the scene JSON (a string) that `pbvr render` renders to that picture;
//!   its `mesh` is the loaded file's name;
//! - `loadUrl(url)`: a promise that loads the mesh at `url` (relative to the page; a `.pvd`
//!   or `.pvtu` with what it links to), rejected with the error when it fails;
//! - `loadFiles(files)`: the same for `File`s (a file input's `FileList`, or an array);
//! - `setColorMap(name)`: applies a colour-map preset (a colour-only edit); false when unknown;
//! - `showVolume(i)`: shows loaded volume `i` (a series step); false when it cannot;
//! - `volumes()`: the number of volumes loaded;
//! - `orbit(degrees, frames)`: a promise of the measured milliseconds of each of `frames`
//!   frames while the camera orbits `degrees` a frame (as `pbvr view --orbit`): for
//!   benchmarks of the frame budget (`tests/measure.mjs`);
//! - `applyScene(text)`: shows a scene file's text (its `mesh` ignored) on the volume shown;
//!   throws the error when the scene is refused (the view is unchanged then).

use crate::fetch;
use crate::page::{info, with_app};
use wasm_bindgen::prelude::*;
use wasm_bindgen::JsCast;

/// Longest wait of `picture()` and `loadUrl()` for the viewer, ms.
const WAIT_MS: f64 = 120_000.0;

/// A promise resolved after `ms` milliseconds.
async fn sleep(ms: i32) {
    let p = js_sys::Promise::new(&mut |resolve, _| {
        if let Some(w) = web_sys::window() {
            let _ = w.set_timeout_with_callback_and_timeout_and_arguments_0(&resolve, ms);
        }
    });
    let _ = wasm_bindgen_futures::JsFuture::from(p).await;
}

/// The page's clock, ms.
pub(crate) fn now() -> f64 {
    web_sys::window().and_then(|w| w.performance()).map_or(0.0, |p| p.now())
}

fn status() -> Result<JsValue, JsValue> {
    let st = with_app(|a| a.status())?;
    let backend = if st.backend.starts_with("gpu") { "webgpu" } else { "cpu" };
    let v = serde_json::json!({
        "frames": st.frames,
        "backend": backend,
        "adapter": info().adapter,
        "last_frame_ms": st.last_frame_ms,
        "ensembles_at_rest": st.ensembles_at_rest,
        "error": st.error,
        "load_ms": info().load_ms,
        "budget_ms": with_app(|a| a.session().controller.target_ms)?,
        "knobs": {"particles": st.knobs.particles, "level": st.knobs.level, "scale": st.knobs.scale},
        "candidates": st.candidates,
    });
    js_sys::JSON::parse(&v.to_string())
}

async fn picture() -> Result<JsValue, JsValue> {
    with_app(|a| a.request_picture())?.map_err(|e| JsValue::from(format!("{e:#}")))?;
    let t0 = now();
    loop {
        match with_app(|a| a.poll_picture_png()) {
            Ok(Ok(Some(png))) => return Ok(js_sys::Uint8Array::from(png.as_slice()).into()),
            Ok(Err(e)) => return Err(format!("{e:#}").into()),
            // On its way, or the viewer is between frames.
            Ok(Ok(None)) | Err(_) => {}
        }
        if now() - t0 > WAIT_MS {
            return Err("picture(): the read-back did not come back".into());
        }
        sleep(5).await;
    }
}

/// Waits until the viewer has opened what it was given; the promise's result then.
async fn opened() -> Result<JsValue, JsValue> {
    let t0 = now();
    loop {
        sleep(10).await;
        if let Ok(false) = with_app(|a| a.opening()) {
            break;
        }
        if now() - t0 > WAIT_MS {
            return Err("the viewer did not open the files".into());
        }
    }
    match with_app(|a| a.status().error)? {
        Some(e) => Err(e.into()),
        None => Ok(JsValue::TRUE),
    }
}

async fn load_url(url: String) -> Result<JsValue, JsValue> {
    match fetch::files(&url).await {
        Ok(files) => with_app(|a| a.open_files(files))?,
        Err(e) => {
            with_app(|a| a.report_error(e.clone()))?;
            return Err(e.into());
        }
    }
    opened().await
}

async fn load_files(list: JsValue) -> Result<JsValue, JsValue> {
    let items: Vec<web_sys::File> = match list.dyn_ref::<web_sys::FileList>() {
        Some(l) => (0..l.length()).filter_map(|i| l.get(i)).collect(),
        None => js_sys::Array::from(&list).iter().filter_map(|v| v.dyn_into().ok()).collect(),
    };
    let mut files = Vec::new();
    for f in &items {
        match fetch::file(f).await {
            Ok(b) => files.push((std::path::PathBuf::from(f.name()), b)),
            Err(e) => {
                with_app(|a| a.report_error(e.clone()))?;
                return Err(e.into());
            }
        }
    }
    with_app(|a| a.open_files(files))?;
    opened().await
}

async fn orbit(degrees: f64, frames: f64) -> Result<JsValue, JsValue> {
    let frames = if frames.is_finite() && frames >= 0.0 { frames.min(1e6) as u64 } else { 0 };
    with_app(|a| a.start_orbit(degrees, frames))?;
    let t0 = now();
    loop {
        sleep(20).await;
        if let Ok((log, false)) = with_app(|a| {
            let (l, going) = a.orbit_log();
            (l.to_vec(), going)
        }) {
            return Ok(js_sys::Float64Array::from(log.as_slice()).into());
        }
        if now() - t0 > WAIT_MS * 10.0 {
            return Err("orbit(): the viewer did not finish the orbit".into());
        }
    }
}

fn set(obj: &js_sys::Object, name: &str, f: JsValue) {
    let _ = js_sys::Reflect::set(obj, &name.into(), &f);
}

/// Installs `window.pbvr` ([`handle`]).
pub fn install() {
    if let Some(w) = web_sys::window() {
        let _ = js_sys::Reflect::set(&w, &"pbvr".into(), &handle());
    }
}

/// The functions above (and `applyScene(text)`: shows a scene file's text on the volume
/// shown, throwing its error when refused) as one object: `window.pbvr`, or a notebook
/// widget's handle.
pub fn handle() -> js_sys::Object {
    let obj = js_sys::Object::new();
    set(
        &obj,
        "applyScene",
        Closure::<dyn Fn(String) -> Result<JsValue, JsValue>>::new(|text: String| {
            with_app(|a| a.apply_scene_text(&text))?.map_err(|e| JsValue::from(format!("{e:#}")))?;
            Ok(JsValue::TRUE)
        })
        .into_js_value(),
    );
    set(&obj, "status", Closure::<dyn Fn() -> Result<JsValue, JsValue>>::new(status).into_js_value());
    set(
        &obj,
        "picture",
        Closure::<dyn Fn() -> js_sys::Promise>::new(|| wasm_bindgen_futures::future_to_promise(picture()))
            .into_js_value(),
    );
    set(
        &obj,
        "saveScene",
        Closure::<dyn Fn() -> Result<JsValue, JsValue>>::new(|| {
            with_app(|a| a.scene_text())?.map(JsValue::from).map_err(|e| JsValue::from(format!("{e:#}")))
        })
        .into_js_value(),
    );
    set(
        &obj,
        "loadUrl",
        Closure::<dyn Fn(String) -> js_sys::Promise>::new(|url| wasm_bindgen_futures::future_to_promise(load_url(url)))
            .into_js_value(),
    );
    set(
        &obj,
        "loadFiles",
        Closure::<dyn Fn(JsValue) -> js_sys::Promise>::new(|list| {
            wasm_bindgen_futures::future_to_promise(load_files(list))
        })
        .into_js_value(),
    );
    set(
        &obj,
        "setColorMap",
        Closure::<dyn Fn(String) -> Result<JsValue, JsValue>>::new(|name: String| {
            Ok(JsValue::from_bool(with_app(|a| a.apply_preset(&name))?))
        })
        .into_js_value(),
    );
    set(
        &obj,
        "showVolume",
        Closure::<dyn Fn(f64) -> Result<JsValue, JsValue>>::new(|i: f64| {
            let ok = i.is_finite() && i >= 0.0 && with_app(|a| a.show_volume_at(i as usize))?;
            Ok(JsValue::from_bool(ok))
        })
        .into_js_value(),
    );
    set(
        &obj,
        "volumes",
        Closure::<dyn Fn() -> Result<JsValue, JsValue>>::new(|| {
            Ok(JsValue::from_f64(with_app(|a| a.session().volumes().len())? as f64))
        })
        .into_js_value(),
    );
    set(
        &obj,
        "orbit",
        Closure::<dyn Fn(f64, f64) -> js_sys::Promise>::new(|d, n| {
            wasm_bindgen_futures::future_to_promise(orbit(d, n))
        })
        .into_js_value(),
    );
    obj
}

//! The notebook widget's entry (`pbvr.show`, docs/python.md): `mount(canvas, options,
//! headers, buffers)` starts the viewer in a canvas the widget made, on the meshes sent from
//! Python as `pbvr_core::io::wire` buffers (one, or the steps of a series, each mesh's buffers
//! after the last's), and resolves to the widget's handle — the functions of `window.pbvr`
//! ([`crate::api`]) bound to this viewer, and `destroy()`. Each widget loads its own instance
//! of the module, so one viewer a module holds is one viewer a widget.
//!
//! `headers` is a JSON array of the meshes' wire headers. `options` is JSON: `volumes` (one
//! `{name, time}` per mesh: its file, the `mesh` of saved scenes, and its time in a series),
//! `scene` (a scene file's text for the first mesh, or null for ParaView's defaults on it),
//! `backend` (`"auto"`, `"gpu"`: WebGPU or an error, `"cpu"`), `budget_ms` (null: the page's
//! default).

use crate::page;
use pbvr_viewer::session::Volume;
use std::path::PathBuf;
use std::sync::Arc;
use wasm_bindgen::prelude::*;

#[derive(serde::Deserialize)]
struct Named {
    name: String,
    #[serde(default)]
    time: f64,
}

#[derive(serde::Deserialize)]
struct Options {
    volumes: Vec<Named>,
    #[serde(default)]
    scene: Option<String>,
    #[serde(default)]
    backend: Option<String>,
    #[serde(default)]
    budget_ms: Option<f64>,
}

/// The volumes and the first one's scene from the message.
fn volumes(o: &Options, headers: &str, buffers: &[Vec<u8>]) -> Result<(Vec<Volume>, pbvr_core::Scene), String> {
    let headers: Vec<String> = serde_json::from_str(headers).map_err(|e| format!("mount(): bad headers: {e}"))?;
    if headers.is_empty() || headers.len() != o.volumes.len() {
        return Err(format!("mount(): {} mesh headers for {} volumes", headers.len(), o.volumes.len()));
    }
    let refs: Vec<&[u8]> = buffers.iter().map(Vec::as_slice).collect();
    let (mut at, mut out, mut cells_in) = (0, Vec::new(), 0);
    for (h, named) in headers.iter().zip(&o.volumes) {
        let k = pbvr_core::io::wire::buffer_count(h).map_err(|e| e.to_string())?;
        let mine =
            refs.get(at..at + k).ok_or_else(|| format!("{}: fewer buffers than its header lists", named.name))?;
        at += k;
        let (mesh, n) = pbvr_core::io::wire::decode(h, mine).map_err(|e| format!("{}: {e}", named.name))?;
        if out.is_empty() {
            cells_in = n;
        }
        out.push(Volume { mesh: Arc::new(mesh), path: Some(PathBuf::from(&named.name)), time: named.time });
    }
    if at != refs.len() {
        return Err(format!("mount(): {} buffers, the headers list {at}", refs.len()));
    }
    let spec = match &o.scene {
        Some(text) => {
            pbvr_core::scene::SceneSpec::parse(text, std::path::Path::new("")).map_err(|e| format!("the scene: {e}"))?
        }
        None => pbvr_core::scene::SceneSpec::bare(std::path::Path::new(&o.volumes[0].name)),
    };
    let scene =
        pbvr_viewer::session::scene_for(&mut out[0], spec, cells_in).map_err(|e| format!("the scene: {e:#}"))?;
    Ok((out, scene))
}

async fn mount_on(
    canvas: web_sys::HtmlCanvasElement,
    options: String,
    headers: String,
    buffers: js_sys::Array,
) -> Result<JsValue, JsValue> {
    page::log_to_console();
    let o: Options = serde_json::from_str(&options).map_err(|e| format!("mount(): bad options: {e}"))?;
    let backend = o.backend.as_deref().unwrap_or("auto");
    if !matches!(backend, "auto" | "gpu" | "cpu") {
        return Err(format!("backend must be \"auto\", \"gpu\" or \"cpu\", got {backend:?}").into());
    }
    let t0 = crate::api::now();
    let bytes: Vec<Vec<u8>> = buffers.iter().map(|b| js_sys::Uint8Array::new(&b).to_vec()).collect();
    let (volumes, scene) = volumes(&o, &headers, &bytes)?;
    drop(bytes);
    page::set_load_ms(crate::api::now() - t0);
    let need_gpu = backend == "gpu";
    let choice = page::choose(backend == "cpu", need_gpu, false, o.budget_ms).await?;
    let first: page::First = (volumes, scene, Vec::new(), None);
    let again = first.clone();
    page::launch(canvas, choice, first, None, need_gpu, Box::pin(async move { Ok(again) })).await?;
    let handle = crate::api::handle();
    let destroy = Closure::<dyn Fn()>::new(page::stop).into_js_value();
    js_sys::Reflect::set(&handle, &"destroy".into(), &destroy)?;
    Ok(handle.into())
}

/// Starts the viewer in `canvas` on the meshes of `headers` and `buffers` (an array of
/// `Uint8Array`s), as `options` says (module comment); a promise of the widget's handle,
/// rejected with the error when a mesh, the scene or the backend is refused.
#[wasm_bindgen]
pub fn mount(
    canvas: web_sys::HtmlCanvasElement,
    options: String,
    headers: String,
    buffers: js_sys::Array,
) -> js_sys::Promise {
    wasm_bindgen_futures::future_to_promise(mount_on(canvas, options, headers, buffers))
}

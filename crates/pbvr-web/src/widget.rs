//! The notebook widget's entry (`pbvr.show`, docs/python.md): `mount(canvas, options,
//! header, buffers)` starts the viewer in a canvas the widget made, on a mesh sent from Python
//! as `pbvr_core::io::wire` buffers, and resolves to the widget's handle — the functions of
//! `window.pbvr` ([`crate::api`]) bound to this viewer, and `destroy()`. Each widget loads its
//! own instance of the module, so one viewer a module holds is one viewer a widget.
//!
//! `options` is JSON: `name` (the mesh's file, the `mesh` of saved scenes), `scene` (a scene
//! file's text, or null for ParaView's defaults on the mesh), `backend` (`"auto"`, `"gpu"`:
//! WebGPU or an error, `"cpu"`), `budget_ms` (null: the page's default).

use crate::page;
use pbvr_viewer::session::Volume;
use std::path::PathBuf;
use std::sync::Arc;
use wasm_bindgen::prelude::*;

#[derive(serde::Deserialize)]
struct Options {
    name: String,
    #[serde(default)]
    scene: Option<String>,
    #[serde(default)]
    backend: Option<String>,
    #[serde(default)]
    budget_ms: Option<f64>,
}

/// The first volume and its scene from the message.
fn first(o: &Options, header: &str, buffers: &[Vec<u8>]) -> Result<page::First, String> {
    let refs: Vec<&[u8]> = buffers.iter().map(Vec::as_slice).collect();
    let (mesh, cells_in) = pbvr_core::io::wire::decode(header, &refs).map_err(|e| e.to_string())?;
    let path = PathBuf::from(&o.name);
    let mut volume = Volume { mesh: Arc::new(mesh), path: Some(path.clone()), time: 0.0 };
    let spec = match &o.scene {
        Some(text) => {
            let mut spec = pbvr_core::scene::SceneSpec::parse(text, std::path::Path::new(""))
                .map_err(|e| format!("the scene: {e}"))?;
            spec.mesh = Some(path.clone());
            spec
        }
        None => pbvr_core::scene::SceneSpec::bare(&path),
    };
    pbvr_viewer::session::derive_volume(&mut volume, &spec.derived_fields).map_err(|e| format!("the scene: {e:#}"))?;
    let (mut scene, _) = spec.complete(&volume.mesh, cells_in, None).map_err(|e| format!("the scene: {e}"))?;
    scene.mesh = Some(path);
    Ok((volume, scene, Vec::new(), None))
}

async fn mount_on(
    canvas: web_sys::HtmlCanvasElement,
    options: String,
    header: String,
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
    let volume = first(&o, &header, &bytes)?;
    drop(bytes);
    page::set_load_ms(crate::api::now() - t0);
    let need_gpu = backend == "gpu";
    let choice = page::choose(backend == "cpu", need_gpu, false, o.budget_ms).await?;
    let again = volume.clone();
    page::launch(canvas, choice, volume, None, need_gpu, Box::pin(async move { Ok(again) })).await?;
    let handle = crate::api::handle();
    let destroy = Closure::<dyn Fn()>::new(page::stop).into_js_value();
    js_sys::Reflect::set(&handle, &"destroy".into(), &destroy)?;
    Ok(handle.into())
}

/// Starts the viewer in `canvas` on the mesh of `header` and `buffers` (an array of
/// `Uint8Array`s), as `options` says (module comment); a promise of the widget's handle,
/// rejected with the error when the mesh, the scene or the backend is refused.
#[wasm_bindgen]
pub fn mount(
    canvas: web_sys::HtmlCanvasElement,
    options: String,
    header: String,
    buffers: js_sys::Array,
) -> js_sys::Promise {
    wasm_bindgen_futures::future_to_promise(mount_on(canvas, options, header, buffers))
}

//! What the page fetches and hands back: files by URL (a mesh and what a `.pvd` or `.pvtu`
//! links to), files the user opened, and downloads (screenshots, scenes).

use std::path::{Path, PathBuf};
use wasm_bindgen::{JsCast, JsValue};
use wasm_bindgen_futures::JsFuture;

/// A JS error in words.
pub(crate) fn js_error(e: JsValue) -> String {
    e.as_string()
        .or_else(|| e.dyn_ref::<js_sys::Error>().map(|e| String::from(e.message())))
        .unwrap_or_else(|| format!("{e:?}"))
}

fn window() -> Result<web_sys::Window, String> {
    web_sys::window().ok_or_else(|| "no window".to_string())
}

/// The bytes at `url` (relative to the page).
pub(crate) async fn bytes(url: &str) -> Result<Vec<u8>, String> {
    let resp = JsFuture::from(window()?.fetch_with_str(url)).await.map_err(|e| format!("{url}: {}", js_error(e)))?;
    let resp: web_sys::Response = resp.dyn_into().map_err(|_| format!("{url}: not a response"))?;
    if !resp.ok() {
        return Err(format!("{url}: HTTP {} {}", resp.status(), resp.status_text()));
    }
    let buf = JsFuture::from(resp.array_buffer().map_err(js_error)?).await.map_err(js_error)?;
    Ok(js_sys::Uint8Array::new(&buf).to_vec())
}

/// The file at `url` and, for a `.pvd` or `.pvtu`, the files it links to (fetched relative to
/// it), each named by its URL.
pub(crate) async fn files(url: &str) -> Result<Vec<(PathBuf, Vec<u8>)>, String> {
    let first = bytes(url).await?;
    let path = PathBuf::from(url);
    let linked = pbvr_core::io::linked_files(&path, &first).map_err(|e| e.to_string())?;
    let mut out = vec![(path, first)];
    for p in linked {
        let u = p.to_string_lossy().into_owned();
        out.push((p, bytes(&u).await?));
    }
    Ok(out)
}

/// The contents of `file` (a user's `File`).
pub(crate) async fn file(file: &web_sys::File) -> Result<Vec<u8>, String> {
    let buf = JsFuture::from(file.array_buffer()).await.map_err(|e| format!("{}: {}", file.name(), js_error(e)))?;
    Ok(js_sys::Uint8Array::new(&buf).to_vec())
}

/// Offers `bytes` as a download named after `path`'s file name.
pub(crate) fn download(path: &Path, bytes: &[u8]) -> Result<(), String> {
    let name = path.file_name().map_or_else(|| "pbvr-download".into(), |n| n.to_string_lossy().into_owned());
    let parts = js_sys::Array::of1(&js_sys::Uint8Array::from(bytes));
    let blob = web_sys::Blob::new_with_u8_array_sequence(&parts).map_err(js_error)?;
    let url = web_sys::Url::create_object_url_with_blob(&blob).map_err(js_error)?;
    let doc = window()?.document().ok_or("no document")?;
    let a: web_sys::HtmlAnchorElement =
        doc.create_element("a").map_err(js_error)?.dyn_into().map_err(|_| "not an anchor".to_string())?;
    a.set_href(&url);
    a.set_download(&name);
    a.click();
    web_sys::Url::revoke_object_url(&url).map_err(js_error)?;
    Ok(())
}

//! pbvr in the browser (docs/web.md): `pbvr view` on a static web page. The page
//! ([`index.html`](../index.html), built by `scripts/web.sh` into `target/web/`) loads this
//! crate as a wasm module, which runs the viewer of `pbvr-viewer` — the same session,
//! frame-budget controller, transfer-function editor, volumes and scene saving — in the
//! page's first `<canvas>` with eframe's web runner.
//!
//! Frames are drawn by the GPU backend on the user's own GPU through WebGPU (the portable
//! key32 tier; the frame stays on the device and is shown from it), or, without WebGPU
//! (no `navigator.gpu`, no adapter, a refused device, or `?backend=cpu`), by the CPU
//! backend on the page's one thread, with a notice saying so. Files are read in the page
//! and never uploaded: dropped or opened ones, or fetched from `?mesh=URL` (and
//! `&scene=URL`). Scripts and tests drive the page through `window.pbvr` ([`api`]). The
//! page's `index.html` calls `startPage()`; a notebook widget (`pbvr.show`) calls
//! [`widget::mount`] on a canvas of its own with a mesh sent from Python.
//!
//! Natively the crate is empty: everything here is the browser's.

#![deny(missing_docs)]

#[cfg(target_arch = "wasm32")]
pub mod api;
#[cfg(target_arch = "wasm32")]
mod fetch;
#[cfg(target_arch = "wasm32")]
mod page;
#[cfg(target_arch = "wasm32")]
pub mod widget;

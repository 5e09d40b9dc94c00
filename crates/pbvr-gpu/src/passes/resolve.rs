//! Per ensemble and band (`resolve.wgsl`): subpixels to pixels — the nearest particle of
//! each subpixel, or the composite of its K nearest (3D superimposing) — added with the
//! ensemble's weight into the running picture; the keys read are cleared for the next
//! ensemble except after the frame's last. `resolve_again_main` re-resolves the kept keys
//! (a colour-only edit).

use super::{frame_module, frame_parts, Kernel};
use crate::device_caps::ParamSpace;

/// The resolve pass.
pub struct ResolvePass {
    /// One thread per pixel of a band.
    pub resolve: Kernel,
    /// The same over the kept keys, keeping them.
    pub again: Kernel,
}

impl ResolvePass {
    /// Compiles the pass.
    pub fn new(device: &wgpu::Device, params: ParamSpace) -> ResolvePass {
        let m = frame_module(device, params, "resolve", &frame_parts(&[include_str!("resolve.wgsl")]));
        ResolvePass {
            resolve: Kernel::shadable(device, &m, "resolve_main"),
            again: Kernel::shadable(device, &m, "resolve_again_main"),
        }
    }
}

//! Per view (`split.wgsl`): the frustum split of the cells the plan listed, one thread a
//! cell, each kept piece an entry with its own bound, vertices and hash stream — the
//! device's `prepare::clip::split`, in f32.

use super::{frame_module, frame_parts, Kernel, CLIP_WGSL};
use crate::device_caps::ParamSpace;

/// Threads per workgroup of the split.
pub const SPLIT_WG: u32 = 64;

/// The split pass.
pub struct SplitPass {
    /// One thread per listed cell, dispatched indirectly.
    pub split: Kernel,
}

impl SplitPass {
    /// Compiles the pass.
    pub fn new(device: &wgpu::Device, params: ParamSpace) -> SplitPass {
        let m = frame_module(device, params, "split", &frame_parts(&[CLIP_WGSL, include_str!("split.wgsl")]));
        SplitPass { split: Kernel::shadable(device, &m, "split_main") }
    }
}

//! Per view, per base cell (`plan.wgsl`, with the f32 frustum rules of `clip.wgsl`): the
//! cell's culling, expected count and acceptance factor for this view (paper: Eq. 1;
//! physical: its density bound), and in physical mode whether it is split against the
//! frustum — the device's `PlanCache::plan`. Also the split pass's indirect dispatch.

use super::{frame_module, frame_parts, Kernel, CLIP_WGSL};
use crate::device_caps::ParamSpace;

/// The plan pass.
pub struct PlanPass {
    /// One thread per base cell of a group.
    pub plan: Kernel,
    /// One thread per group: the split pass's workgroup grid.
    pub split_args: Kernel,
}

impl PlanPass {
    /// Compiles the pass.
    pub fn new(device: &wgpu::Device, params: ParamSpace) -> PlanPass {
        let m = frame_module(device, params, "plan", &frame_parts(&[CLIP_WGSL, include_str!("plan.wgsl")]));
        PlanPass { plan: Kernel::new(device, &m, "plan_main"), split_args: Kernel::new(device, &m, "split_args_main") }
    }
}

//! Per view (`project.wgsl`): every point's homogeneous subpixel coordinates and the
//! points' farthest depth; and the two one-thread steps of the frame's ensemble counter
//! (`start_main`: the first ensemble, `next_main`: the next).

use super::{frame_module, frame_parts, Kernel};
use crate::device_caps::ParamSpace;

/// The projection and the ensemble steps.
pub struct ProjectPass {
    /// One thread per point.
    pub project: Kernel,
    /// One thread: the frame's first ensemble.
    pub start: Kernel,
    /// One thread: the next ensemble.
    pub next: Kernel,
}

impl ProjectPass {
    /// Compiles the pass.
    pub fn new(device: &wgpu::Device, params: ParamSpace) -> ProjectPass {
        let m = frame_module(device, params, "project", &frame_parts(&[include_str!("project.wgsl")]));
        ProjectPass {
            project: Kernel::new(device, &m, "project_main"),
            start: Kernel::new(device, &m, "start_main"),
            next: Kernel::new(device, &m, "next_main"),
        }
    }
}

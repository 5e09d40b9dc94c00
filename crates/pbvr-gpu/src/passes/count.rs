//! Per ensemble (`count.wgsl`): `pbvr_kernels::count::cell_count` for every entry of a
//! dispatch group (whole cells, then pieces) from its (floor, frac) split of the
//! expectation, keyed by its hash word and stream; it also records the group's entry count.

use super::{frame_module, frame_parts, Kernel};
use crate::device_caps::ParamSpace;

/// The count pass.
pub struct CountPass {
    /// One thread per entry.
    pub count: Kernel,
}

impl CountPass {
    /// Compiles the pass.
    pub fn new(device: &wgpu::Device, params: ParamSpace) -> CountPass {
        let m = frame_module(device, params, "count", &frame_parts(&[include_str!("count.wgsl")]));
        CountPass { count: Kernel::new(device, &m, "count_main") }
    }
}

//! Per ensemble (`count.wgsl`): `pbvr_kernels::count::cell_count` for every entry of a
//! dispatch group (whole cells, then pieces) from its (floor, frac) split of the
//! expectation, keyed by its hash word and stream; it also records the group's entry count.

use super::{frame_parts, module, Kernel};

/// The count pass.
pub struct CountPass {
    /// One thread per entry.
    pub count: Kernel,
}

impl CountPass {
    /// Compiles the pass.
    pub fn new(device: &wgpu::Device) -> CountPass {
        let m = module(device, "count", &frame_parts(&[include_str!("count.wgsl")]));
        CountPass { count: Kernel::new(device, &m, "count_main") }
    }
}

//! Per ensemble and band: generate + reject + project + splat (`splat.wgsl` with the
//! candidate rule of `candidate.wgsl` and the tier's key store: `splat_key64.wgsl`,
//! `splat_key32.wgsl`, and their K-layer cascades `splat_key64_layers.wgsl` (64-bit atomics
//! that return their old value, `SHADER_INT64_ATOMIC_ALL_OPS`) and `splat_key32_layers.wgsl`):
//! every candidate of a dispatch group, dispatched indirectly from the group's total.

use super::{frame_module, frame_parts, Kernel};
use crate::device_caps::{ParamSpace, Tier};

/// Candidates per splat thread (`ITEMS` in splat.wgsl).
pub const ITEMS: u32 = 4;

/// Candidates per splat workgroup.
pub const PER_GROUP: u32 = 256 * ITEMS;

/// The splat pipelines of a tier: one layer, and K layers where the device can.
pub struct SplatPass {
    /// The nearest particle per subpixel.
    pub one: Kernel,
    /// The K nearest per subpixel (`None`: the device's 64-bit atomics cannot return their
    /// old value).
    pub layered: Option<Kernel>,
}

impl SplatPass {
    /// Compiles the pass for `tier` (`layers64`: the device has 64-bit atomics with results).
    pub fn new(device: &wgpu::Device, params: ParamSpace, tier: Tier, layers64: bool) -> SplatPass {
        let parts = |store: &[&'static str]| {
            let mut p = frame_parts(&[include_str!("candidate.wgsl"), include_str!("splat.wgsl")]);
            p.extend_from_slice(store);
            p
        };
        let (one, layered): (Vec<&str>, Option<Vec<&str>>) = match tier {
            Tier::Key64 => (
                parts(&[include_str!("key64.wgsl"), include_str!("splat_key64.wgsl")]),
                layers64.then(|| parts(&[include_str!("key64.wgsl"), include_str!("splat_key64_layers.wgsl")])),
            ),
            Tier::Key32 => {
                (parts(&[include_str!("splat_key32.wgsl")]), Some(parts(&[include_str!("splat_key32_layers.wgsl")])))
            }
        };
        let m = frame_module(device, params, "splat", &one);
        SplatPass {
            one: Kernel::shadable(device, &m, "splat_main"),
            layered: layered
                .map(|p| Kernel::shadable(device, &frame_module(device, params, "splat layers", &p), "splat_main")),
        }
    }
}

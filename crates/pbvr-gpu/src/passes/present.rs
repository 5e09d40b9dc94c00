//! End of a frame (`present.wgsl`, `present_texture.wgsl`): the running picture as 8-bit
//! RGBA, into a buffer for the read-back (rounded as `Picture::to_rgb8` rounds) or into a
//! window's rgba8unorm texture.

use super::{frame_module, Kernel};
use crate::device_caps::ParamSpace;

/// Texture format of [`PresentPass::texture`]: what egui's `register_native_texture` takes.
pub const TEXTURE_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

/// The present pass.
pub struct PresentPass {
    /// One thread per pixel into the RGBA buffer.
    pub rgba: Kernel,
    /// 8 × 8 pixels a workgroup into the texture.
    pub texture: Kernel,
}

impl PresentPass {
    /// Compiles the pass.
    pub fn new(device: &wgpu::Device, params: ParamSpace) -> PresentPass {
        let m = frame_module(device, params, "present", &[super::FRAME_WGSL, include_str!("present.wgsl")]);
        let t =
            frame_module(device, params, "present texture", &[super::FRAME_WGSL, include_str!("present_texture.wgsl")]);
        PresentPass { rgba: Kernel::new(device, &m, "present_main"), texture: Kernel::new(device, &t, "texture_main") }
    }
}

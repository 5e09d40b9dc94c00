//! The rendered picture: linear RGB in f32 per pixel, row 0 at the top, and
//! its 8-bit PNG form. Every renderer (particles, ray caster) ends here.

use crate::error::Result;
use std::path::Path;

/// An RGB image with f32 channels in 0..1.
#[derive(Clone, Debug, PartialEq)]
pub struct Picture {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Row-major pixels, row 0 at the top.
    pub pixels: Vec<[f32; 3]>,
}

impl Picture {
    /// A picture filled with `color`.
    pub fn filled(width: u32, height: u32, color: [f32; 3]) -> Picture {
        Picture { width, height, pixels: vec![color; width as usize * height as usize] }
    }

    /// A picture of 8-bit RGB bytes (row 0 at the top): [`Picture::to_rgb8`] gives them back.
    /// None when `rgb` is not `width × height × 3` bytes.
    pub fn from_rgb8(width: u32, height: u32, rgb: &[u8]) -> Option<Picture> {
        (rgb.len() == width as usize * height as usize * 3).then(|| Picture {
            width,
            height,
            pixels: rgb.chunks_exact(3).map(|c| [c[0], c[1], c[2]].map(|v| v as f32 / 255.0)).collect(),
        })
    }

    /// Pixel at column `x`, row `y` (from the top).
    pub fn at(&self, x: u32, y: u32) -> [f32; 3] {
        self.pixels[y as usize * self.width as usize + x as usize]
    }

    /// 8-bit RGB bytes, each channel clamped to 0..1 and rounded.
    pub fn to_rgb8(&self) -> Vec<u8> {
        self.pixels.iter().flat_map(|p| p.map(|c| (c.clamp(0.0, 1.0) * 255.0 + 0.5) as u8)).collect()
    }

    /// Writes an 8-bit RGB PNG, atomically (a temporary file renamed over `path`).
    pub fn save_png(&self, path: &Path) -> Result<()> {
        let png = crate::io::encode_png(&self.to_rgb8(), self.width, self.height)?;
        crate::io::write_atomic(path, &png)
    }
}

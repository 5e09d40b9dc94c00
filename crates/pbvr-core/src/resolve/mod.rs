//! Resolve (paper §3.3): a pixel is the mean of its l × l subpixels, each the
//! colour of its particle's scalar (looked up now, so the colour map can change
//! without new particles) or the background when empty. With depth
//! enhancement each occupied subpixel is blended towards the background by
//! ζ = (z_max − z)/(z_max − z_min) over the pixel's occupied subpixels
//! (colour ζ·c + (1 − ζ)·background: the nearest keeps its colour, the farthest
//! becomes background; ζ = 1 when all depths are equal). Ensembles are averaged
//! in linear f32 before the 8-bit conversion.

pub mod layers;

use crate::prepare::lighting::FrameShading;
use crate::prepare::Lut;
use crate::splat::{unpack, SplatBuffer, EMPTY};
use rayon::prelude::*;

/// (z_min, z_max) over the occupied subpixels of pixel (`px`, `py`) at level `l`, reading each
/// subpixel's nearest key with `nearest(x, y)`; (∞, 0) when all are empty.
pub fn depth_range(l: usize, px: usize, py: usize, nearest: impl Fn(usize, usize) -> u64) -> (f32, f32) {
    let (mut zmin, mut zmax) = (f32::INFINITY, 0.0f32);
    for sy in 0..l {
        for sx in 0..l {
            let k = nearest(px * l + sx, py * l + sy);
            if k != EMPTY {
                let z = unpack(k).0;
                zmin = zmin.min(z);
                zmax = zmax.max(z);
            }
        }
    }
    (zmin, zmax)
}

pub use pbvr_kernels::resolve::zeta_blend;

/// How a subpixel's particle gets its colour: the colour table at the scalar it carries, or
/// with shading the table's entry at its index, lit by its normal (`pbvr_kernels::shade`; a
/// particle without a normal keeps the entry's colour).
#[derive(Clone, Copy, Debug)]
pub struct Palette<'a> {
    /// The colour table.
    pub colors: &'a Lut<3>,
    /// The frame's lighting, when shaded.
    pub shading: Option<&'a FrameShading<'a>>,
}

impl Palette<'_> {
    /// The colour of the particle carrying `carried` on subpixel (x, y).
    #[inline(always)]
    pub fn color(&self, carried: f32, x: u32, y: u32) -> [f32; 3] {
        let Some(sh) = self.shading else {
            return self.colors.eval(carried);
        };
        let (index, code) = pbvr_kernels::shade::unword(carried.to_bits());
        let c = self.colors.values()[index as usize];
        match pbvr_kernels::shade::decode_normal(code) {
            None => c,
            Some(n) => pbvr_kernels::shade::shade(c, n, sh.light, sh.eye.towards(x, y), &sh.lighting),
        }
    }
}

/// The sum of pixel (`px`, `py`)'s l × l subpixel colours, row by row: each the colour of its
/// particle's scalar (blended by ζ with `depth_enhancement`) or the background when empty.
#[inline]
pub fn pixel_sum(
    buffer: &SplatBuffer,
    l: usize,
    px: usize,
    py: usize,
    colors: &Palette<'_>,
    background: [f32; 3],
    depth_enhancement: bool,
) -> [f32; 3] {
    let (zmin, zmax) = if depth_enhancement {
        depth_range(l, px, py, |x, y| buffer.get(x as u32, y as u32))
    } else {
        (f32::INFINITY, 0.0)
    };
    let mut sum = [0.0f32; 3];
    for sy in 0..l {
        for sx in 0..l {
            let (x, y) = ((px * l + sx) as u32, (py * l + sy) as u32);
            let k = buffer.get(x, y);
            let c = if k == EMPTY {
                background
            } else {
                let (z, s) = unpack(k);
                let c = colors.color(s, x, y);
                if depth_enhancement {
                    zeta_blend(c, z, zmin, zmax, background)
                } else {
                    c
                }
            };
            for i in 0..3 {
                sum[i] += c[i];
            }
        }
    }
    sum
}

/// Resolves `buffer` (subpixel level `level`) and adds `weight` × the result into
/// `acc` (row-major, W × H).
///
/// A pixel whose l × l subpixels are all empty adds the background summed l² times, summed
/// once per call in the same order as a pixel's own loop, so the result is the same bit for
/// bit; only pixels with a particle look colours up. (Most pixels of a frame have none:
/// rfa at 1200×800, l = 5, draws 0.43 M particles into 24 M subpixels.)
pub fn resolve_into(
    buffer: &SplatBuffer,
    level: u32,
    colors: &Palette<'_>,
    background: [f32; 3],
    depth_enhancement: bool,
    weight: f32,
    acc: &mut [[f32; 3]],
) {
    let l = level as usize;
    let w = buffer.width as usize / l;
    let norm = pbvr_kernels::resolve::subpixel_weight(weight, level);
    let mut empty_sum = [0.0f32; 3];
    for _ in 0..l * l {
        for i in 0..3 {
            empty_sum[i] += background[i];
        }
    }
    acc.par_chunks_mut(w).enumerate().for_each(|(py, row)| {
        for (px, out) in row.iter_mut().enumerate() {
            let (x0, y0) = ((px * l) as u32, (py * l) as u32);
            if (0..l as u32).all(|sy| buffer.span_is_empty(x0, y0 + sy, l as u32)) {
                for i in 0..3 {
                    out[i] += norm * empty_sum[i];
                }
                continue;
            }
            let sum = pixel_sum(buffer, l, px, py, colors, background, depth_enhancement);
            for i in 0..3 {
                out[i] += norm * sum[i];
            }
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::splat::{pack, splat, Splat};
    use pbvr_kernels::hash::pcg4d;

    /// The resolve without the empty-pixel shortcut: every pixel summed subpixel by subpixel.
    fn reference(
        buffer: &SplatBuffer,
        level: u32,
        colors: &Palette<'_>,
        bg: [f32; 3],
        de: bool,
        weight: f32,
    ) -> Vec<[f32; 3]> {
        let l = level as usize;
        let (w, h) = (buffer.width as usize / l, buffer.height as usize / l);
        let norm = pbvr_kernels::resolve::subpixel_weight(weight, level);
        let mut acc = vec![[0.0f32; 3]; w * h];
        for py in 0..h {
            for px in 0..w {
                let sum = pixel_sum(buffer, l, px, py, colors, bg, de);
                for i in 0..3 {
                    acc[py * w + px][i] += norm * sum[i];
                }
            }
        }
        acc
    }

    #[test]
    fn empty_pixels_resolve_as_every_subpixel_would() {
        let table = Lut::new(0.0, 1.0, |s| [s, 1.0 - s, 0.25 + 0.5 * s * s]);
        let colors = Palette { colors: &table, shading: None };
        for (level, (w, h), n) in
            [(1u32, (37u32, 23u32), 90u32), (2, (40, 30), 300), (5, (33, 21), 400), (3, (16, 16), 0)]
        {
            let buffer = SplatBuffer::new(w * level, h * level).unwrap();
            let sub = w * level * h * level;
            // Particles in the left half only: whole empty pixels beside partly filled ones.
            let ps: Vec<Splat> = (0..n)
                .map(|i| {
                    let r = pcg4d([i, level, 3, 9]);
                    let (x, y) = (r[0] % (w * level / 2), r[1] % (h * level));
                    Splat {
                        index: y * w * level + x,
                        key: pack(1.0 + (r[2] % 1000) as f32 * 0.01, (r[3] % 1000) as f32 * 1e-3),
                    }
                })
                .collect();
            assert!(sub > 0);
            splat(&ps, &buffer);
            for de in [false, true] {
                for bg in [[0.0, 0.0, 0.0], [0.31, 0.57, 0.93]] {
                    let mut acc = vec![[0.25f32, 0.5, 0.125]; (w * h) as usize];
                    resolve_into(&buffer, level, &colors, bg, de, 0.37, &mut acc);
                    let mut want = reference(&buffer, level, &colors, bg, de, 0.37);
                    for (a, b) in want.iter_mut().zip([[0.25f32, 0.5, 0.125]].iter().cycle()) {
                        for i in 0..3 {
                            a[i] += b[i];
                        }
                    }
                    for (i, (a, b)) in acc.iter().zip(&want).enumerate() {
                        let same = (0..3).all(|c| a[c].to_bits() == b[c].to_bits());
                        assert!(
                            same,
                            "level {level}, ζ {de}, background {bg:?}: pixel {i} is {a:?}, every subpixel gives {b:?}"
                        );
                    }
                }
            }
        }
    }
}

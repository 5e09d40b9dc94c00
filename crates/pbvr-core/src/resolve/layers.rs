//! Resolve of the layered buffer (3D superimposing, docs/superimposing.md): each
//! subpixel composites its K nearest particles front to back, each with opacity
//! β = 1/k (k the density factor), over the background; when all K slots are
//! occupied the K-th particle takes the whole remaining weight (1 − β)^(K−1)
//! instead of the background. A pixel is the mean of its l × l subpixels.
//! Depth enhancement uses each subpixel's nearest depth for ζ (as the plain
//! resolve) and blends the subpixel's composite towards the background by it.

use super::{depth_range, zeta_blend, Palette};
use crate::splat::layers::LayerBuffer;
use crate::splat::{unpack, EMPTY};
use rayon::prelude::*;

/// The colour of one subpixel from its slots (nearest first): front-to-back compositing at
/// opacity `beta`, the last of `layers` full slots absorbing the remainder.
#[inline]
pub fn composite(
    slots: impl Iterator<Item = u64>,
    layers: u32,
    beta: f32,
    colors: &Palette<'_>,
    background: [f32; 3],
    at: (u32, u32),
) -> [f32; 3] {
    let mut c = [0.0f32; 3];
    let mut t = 1.0f32;
    let mut n = 0u32;
    for key in slots {
        if key == EMPTY {
            break;
        }
        n += 1;
        let w = pbvr_kernels::resolve::layer_weight(n, layers, beta, t);
        let col = colors.color(unpack(key).1, at.0, at.1);
        for i in 0..3 {
            c[i] += w * col[i];
        }
        t -= w;
    }
    if n < layers {
        for i in 0..3 {
            c[i] += t * background[i];
        }
    }
    c
}

/// Resolves `buffer` (subpixel level `level`, particle opacity `beta`) and adds `weight` × the
/// result into `acc` (row-major, W × H).
#[allow(clippy::too_many_arguments)]
pub fn resolve_layers_into(
    buffer: &LayerBuffer,
    level: u32,
    beta: f32,
    colors: &Palette<'_>,
    background: [f32; 3],
    depth_enhancement: bool,
    weight: f32,
    acc: &mut [[f32; 3]],
) {
    let l = level as usize;
    let w = buffer.width as usize / l;
    let norm = pbvr_kernels::resolve::subpixel_weight(weight, level);
    let k = buffer.layers;
    let nearest = |x: usize, y: usize| buffer.slots(x as u32, y as u32).next().unwrap_or(EMPTY);
    acc.par_chunks_mut(w).enumerate().for_each(|(py, row)| {
        for (px, out) in row.iter_mut().enumerate() {
            let (zmin, zmax) = if depth_enhancement { depth_range(l, px, py, nearest) } else { (f32::INFINITY, 0.0) };
            let mut sum = [0.0f32; 3];
            for sy in 0..l {
                for sx in 0..l {
                    let (x, y) = ((px * l + sx) as u32, (py * l + sy) as u32);
                    let mut c = composite(buffer.slots(x, y), k, beta, colors, background, (x, y));
                    if depth_enhancement {
                        let key = nearest(x as usize, y as usize);
                        if key != EMPTY {
                            c = zeta_blend(c, unpack(key).0, zmin, zmax, background);
                        }
                    }
                    for i in 0..3 {
                        sum[i] += c[i];
                    }
                }
            }
            for i in 0..3 {
                out[i] += norm * sum[i];
            }
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::splat::pack;

    #[test]
    fn compositing_weights_sum_to_one() {
        let table = crate::prepare::Lut::new(0.0, 1.0, |_| [1.0, 1.0, 1.0]);
        let white = Palette { colors: &table, shading: None };
        let bg = [0.0; 3];
        let keys = |n: usize| (0..n).map(|i| pack(1.0 + i as f32, 0.5)).chain(std::iter::repeat(EMPTY));
        // Two of four slots at β = 0.25: coverage 1 − 0.75².
        let c = composite(keys(2).take(4), 4, 0.25, &white, bg, (0, 0));
        assert!((c[0] - (1.0 - 0.5625)).abs() < 1e-6, "{c:?}");
        // All four full: the last absorbs, coverage 1.
        let c = composite(keys(4).take(4), 4, 0.25, &white, bg, (0, 0));
        assert!((c[0] - 1.0).abs() < 1e-6, "{c:?}");
        // Empty: background.
        let c = composite(keys(0).take(3), 3, 0.5, &white, [0.2, 0.3, 0.4], (0, 0));
        assert_eq!(c, [0.2, 0.3, 0.4]);
        // One layer at β = 1 is the nearest particle's colour (the plain resolve).
        let c = composite(keys(1).take(1), 1, 1.0, &white, [0.2; 3], (0, 0));
        assert_eq!(c, [1.0; 3]);
    }
}

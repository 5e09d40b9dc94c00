//! Occlusion culling's screen tiles: the subpixel grid cut into [`TILE`] × [`TILE`]
//! tiles, each holding the farthest depth its subpixels are occupied at once all
//! of them are (for K layers: once each holds K particles, the farthest K-th
//! nearest), or +∞ while any is not. The sampler draws the plan's depth buckets
//! front to back and refreshes the tiles between buckets ([`Tiles::update`]); a
//! cell or piece whose screen rectangle lies wholly in tiles covered nearer than
//! its nearest depth is skipped ([`Tiles::occludes`]). Keys only fall, so a tile's
//! recorded depth stays an upper bound of every subpixel's current one: a skipped
//! particle would have lost its subpixel's depth test (or, for layers, been
//! dropped by the full K slots), and the picture is the same bit for bit with
//! culling on or off. A GPU backend can build the same tiles (a Hi-Z level).

use rayon::prelude::*;

/// Tile side in subpixels.
pub const TILE: u32 = 16;

/// A subpixel grid whose per-tile coverage can be read (the nearest-only and the layered buffer).
pub trait Coverage: Sync {
    /// The farthest depth at which every subpixel of `[x0, x1) × [y0, y1)` holds all its slots
    /// (one, or K layers), `None` if any does not.
    fn covered_far(&self, x0: u32, y0: u32, x1: u32, y1: u32) -> Option<f32>;

    /// Whether every subpixel of `[x0, x1) × [y0, y1)` holds all its slots with keys below
    /// `limit` (a [`super::pack`]ed depth: then no particle at or behind that depth can enter).
    /// Reads the live buffer and stops at the first subpixel that fails.
    fn covered_before(&self, x0: u32, y0: u32, x1: u32, y1: u32, limit: u64) -> bool;
}

impl Coverage for super::SplatBuffer {
    fn covered_far(&self, x0: u32, y0: u32, x1: u32, y1: u32) -> Option<f32> {
        let mut far = 0u64;
        for y in y0..y1 {
            let row = (y as usize) * self.width as usize;
            for a in &self.data[row + x0 as usize..row + x1 as usize] {
                let k = a.load(std::sync::atomic::Ordering::Relaxed);
                if k == super::EMPTY {
                    return None;
                }
                far = far.max(k);
            }
        }
        Some(super::unpack(far).0)
    }

    fn covered_before(&self, x0: u32, y0: u32, x1: u32, y1: u32, limit: u64) -> bool {
        (y0..y1).all(|y| {
            let row = (y as usize) * self.width as usize;
            self.data[row + x0 as usize..row + x1 as usize]
                .iter()
                .all(|a| a.load(std::sync::atomic::Ordering::Relaxed) < limit)
        })
    }
}

/// Per-tile coverage of one frame's subpixel buffer.
#[derive(Clone, Debug)]
pub struct Tiles {
    /// Subpixels across.
    pub width: u32,
    /// Subpixels down.
    pub height: u32,
    /// Tiles across.
    pub cols: u32,
    /// Farthest occupied depth per tile, row-major; +∞ while the tile is not covered.
    far: Vec<f32>,
}

impl Tiles {
    /// Uncovered tiles over a `width` × `height` subpixel grid.
    pub fn new(width: u32, height: u32) -> Tiles {
        let (cols, rows) = (width.div_ceil(TILE), height.div_ceil(TILE));
        Tiles { width, height, cols, far: vec![f32::INFINITY; cols as usize * rows as usize] }
    }

    /// Marks every tile uncovered.
    pub fn reset(&mut self) {
        self.far.fill(f32::INFINITY);
    }

    /// Tiles covered so far.
    #[cfg(test)]
    pub fn covered(&self) -> usize {
        self.far.iter().filter(|f| f.is_finite()).count()
    }

    /// The farthest recorded depth once every tile is covered, `None` while any is not: a
    /// tetrahedron whose particles are all farther is hidden wherever it lands.
    pub fn farthest(&self) -> Option<f32> {
        self.far.iter().try_fold(0.0f32, |m, &f| f.is_finite().then(|| m.max(f)))
    }

    /// Reads the coverage of the tiles not yet covered from `buffer` (no splat may run meanwhile).
    /// Covered tiles keep their depth: it only grows stale towards the far side, which is safe.
    pub fn update(&mut self, buffer: &(impl Coverage + ?Sized)) {
        let (w, h, cols) = (self.width, self.height, self.cols);
        self.far.par_iter_mut().enumerate().for_each(|(t, far)| {
            if far.is_finite() {
                return;
            }
            let (tx, ty) = (t as u32 % cols, t as u32 / cols);
            let (x0, y0) = (tx * TILE, ty * TILE);
            if let Some(f) = buffer.covered_far(x0, y0, (x0 + TILE).min(w), (y0 + TILE).min(h)) {
                *far = f;
            }
        });
    }

    /// Whether a tetrahedron whose projection lies in the subpixel rectangle
    /// [`x0`, `x1`] × [`y0`, `y1`] and whose particles are no nearer than `limit` (its nearest
    /// depth less the f32 interpolation's margin) is hidden: every tile the rectangle (widened
    /// by a subpixel for the f32 projection) touches is covered at a depth below `limit`.
    #[inline]
    pub fn occludes(&self, x0: f32, y0: f32, x1: f32, y1: f32, limit: f32) -> bool {
        if !(x0.is_finite() && y0.is_finite() && x1.is_finite() && y1.is_finite()) {
            return false;
        }
        let clamp = |v: f32, n: u32| (v.max(0.0) as u32).min(n - 1) / TILE;
        let (tx0, tx1) = (clamp(x0 - 1.0, self.width), clamp(x1 + 1.0, self.width));
        let (ty0, ty1) = (clamp(y0 - 1.0, self.height), clamp(y1 + 1.0, self.height));
        for ty in ty0..=ty1 {
            let row = &self.far[(ty * self.cols) as usize..((ty + 1) * self.cols) as usize];
            for &far in &row[tx0 as usize..=tx1 as usize] {
                if !(far < limit) {
                    return false;
                }
            }
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::splat::layers::{LayerBuffer, SplatTarget};
    use crate::splat::{pack, Splat, SplatBuffer};

    #[test]
    fn a_tile_is_covered_once_every_subpixel_holds_its_layers() {
        let (w, h) = (40, 20);
        let buf = SplatBuffer::new(w, h).unwrap();
        let mut tiles = Tiles::new(w, h);
        assert_eq!((tiles.cols, tiles.far.len()), (3, 6));
        // Fill tile (0, 0) but one subpixel.
        let mut batch = Vec::new();
        for y in 0..TILE {
            for x in 0..TILE {
                if (x, y) != (15, 15) {
                    batch.push(Splat { index: y * w + x, key: pack(1.0 + x as f32 * 0.01, 0.0) });
                }
            }
        }
        buf.splat(&batch);
        tiles.update(&buf);
        assert_eq!(tiles.covered(), 0);
        assert!(!tiles.occludes(2.0, 2.0, 5.0, 5.0, 10.0));
        buf.splat(&[Splat { index: 15 * w + 15, key: pack(3.0, 0.0) }]);
        tiles.update(&buf);
        assert_eq!(tiles.covered(), 1);
        assert!(tiles.occludes(2.0, 2.0, 5.0, 5.0, 3.5));
        assert!(!tiles.occludes(2.0, 2.0, 5.0, 5.0, 3.0), "not behind the farthest subpixel");
        assert!(!tiles.occludes(2.0, 2.0, 15.5, 5.0, 3.5), "the widened rectangle reaches tile (1, 0)");
        // Two layers: covered once every subpixel of the tile holds two.
        let lay = LayerBuffer::new(w, h, 2).unwrap();
        let mut tiles = Tiles::new(w, h);
        lay.splat(&batch);
        lay.splat(&[Splat { index: 15 * w + 15, key: pack(3.0, 0.0) }]);
        tiles.update(&lay);
        assert_eq!(tiles.covered(), 0);
        let second: Vec<Splat> =
            (0..TILE * TILE).map(|i| Splat { index: (i / TILE) * w + i % TILE, key: pack(2.0, 1.0) }).collect();
        lay.splat(&second);
        tiles.update(&lay);
        assert_eq!(tiles.covered(), 1);
        assert!(tiles.occludes(1.0, 1.0, 2.0, 2.0, 3.01));
        assert!(!tiles.occludes(1.0, 1.0, 2.0, 2.0, 2.99), "subpixel (15, 15) holds 2 and 3");
    }

    #[test]
    fn the_farthest_depth_is_known_once_every_tile_is_covered() {
        let (w, h) = (40, 20);
        let buf = SplatBuffer::new(w, h).unwrap();
        let mut tiles = Tiles::new(w, h);
        let depth = |i: u32| 1.0 + ((i * 37) % 101) as f32 / 100.0;
        let all: Vec<Splat> = (0..w * h - 1).map(|i| Splat { index: i, key: pack(depth(i), 0.0) }).collect();
        buf.splat(&all);
        tiles.update(&buf);
        assert_eq!((tiles.covered(), tiles.farthest()), (5, None), "the last tile lacks a subpixel");
        buf.splat(&[Splat { index: w * h - 1, key: pack(depth(w * h - 1), 0.0) }]);
        tiles.update(&buf);
        assert_eq!(tiles.farthest(), Some((0..w * h).map(depth).fold(0.0, f32::max)));
    }
}

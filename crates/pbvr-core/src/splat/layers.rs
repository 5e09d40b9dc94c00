//! The layered subpixel buffer of 3D superimposing (paper §3.3, docs/superimposing.md):
//! K slots per subpixel holding the K nearest particles as packed keys
//! (`depth bits << 32 | scalar bits`, see [`super::pack`]), sorted nearest first once
//! all splats are in. Insertion is a lock-free cascade of `fetch_min`s, whose final
//! contents are the K smallest keys of everything splatted whatever the thread order
//! (proof at [`LayerBuffer::insert`]). Also owns [`SplatTarget`], the trait the sampler
//! splats through, implemented by both this buffer and the nearest-only [`SplatBuffer`].

use super::{Splat, SplatBuffer, EMPTY};
use crate::error::{Error, Result};
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};

use crate::limits::{MAX_LAYERS, MAX_LAYER_BYTES};

/// Where the sampler's splats go: a subpixel grid that keeps some of the nearest particles.
pub trait SplatTarget: Sync {
    /// Splats a batch of particles.
    fn splat(&self, batch: &[Splat]);

    /// Whether subpixel `index` holds all its slots (one, or K layers) with keys below `limit`:
    /// then no particle of key `limit` or more can enter (keys only fall), now or later.
    fn holds_before(&self, index: u32, limit: u64) -> bool;

    /// Whether no particle at `depth` can enter subpixel `index` any more: [`Self::holds_before`]
    /// the smallest key at that depth (what the early depth test asks).
    #[inline(always)]
    fn hides(&self, index: u32, depth: f32) -> bool {
        self.holds_before(index, super::pack(depth, 0.0))
    }
}

impl SplatTarget for SplatBuffer {
    #[inline]
    fn splat(&self, batch: &[Splat]) {
        super::splat(batch, self)
    }

    #[inline(always)]
    fn holds_before(&self, index: u32, limit: u64) -> bool {
        self.data[index as usize].load(Ordering::Relaxed) < limit
    }
}

/// K nearest particles per subpixel.
pub struct LayerBuffer {
    /// Subpixels across.
    pub width: u32,
    /// Subpixels down.
    pub height: u32,
    /// K, slots per subpixel.
    pub layers: u32,
    /// Subpixel-major: slots `i·K .. (i+1)·K` belong to subpixel `i`.
    data: Vec<AtomicU64>,
}

impl LayerBuffer {
    /// An empty buffer of `layers` slots per subpixel; refused when `layers` is outside
    /// 1..=[`MAX_LAYERS`] or K × subpixels × 8 B exceeds [`MAX_LAYER_BYTES`].
    pub fn new(width: u32, height: u32, layers: u32) -> Result<LayerBuffer> {
        if !(1..=MAX_LAYERS).contains(&layers) {
            return Err(Error::Refused(format!("layers must be in 1..={MAX_LAYERS}, got {layers}")));
        }
        let n = width as u64 * height as u64 * layers as u64;
        if n * 8 > MAX_LAYER_BYTES {
            return Err(Error::Refused(format!(
                "{layers} layers of {width}x{height} subpixels need {:.2} GiB (K x subpixels x 8 B, at most {} GiB): \
                 lower the layers, the size or the subpixel level",
                (n * 8) as f64 / (1u64 << 30) as f64,
                MAX_LAYER_BYTES >> 30
            )));
        }
        Ok(LayerBuffer { width, height, layers, data: (0..n).map(|_| AtomicU64::new(EMPTY)).collect() })
    }

    /// Empties every slot.
    pub fn clear(&self) {
        self.data.par_iter().for_each(|a| a.store(EMPTY, Ordering::Relaxed));
    }

    /// Inserts `key` into subpixel `index`.
    ///
    /// The value carried down the slots is `x`; at slot j, `old = fetch_min(x)` and the
    /// cascade goes on with `max(old, x)` (the loser) until it is [`EMPTY`] or past slot K−1.
    /// Every key offered to slot j is, at the end, either held by slot j or passed on exactly
    /// once, and slot j ends with the minimum of what it was offered (fetch_min is atomic and
    /// monotone). So slot 0 ends with the smallest key of all, slot 1 with the smallest of
    /// the rest, …: slot j with the (j+1)-th smallest, for any interleaving of threads.
    /// Equal keys are the same particle payload, so ties need no rule. Shortcuts that keep
    /// this: a key ≥ the current last slot is dropped (the K slots already hold K keys
    /// ≤ it: each slot's value was passed on by the slot above while that held a smaller one,
    /// and values only fall), and a slot whose current value is ≤ x is passed by a load.
    #[inline]
    pub fn insert(&self, index: u32, key: u64) {
        let k = self.layers as usize;
        let base = index as usize * k;
        let slots = &self.data[base..base + k];
        if key >= slots[k - 1].load(Ordering::Relaxed) {
            return;
        }
        let mut x = key;
        for slot in slots {
            if slot.load(Ordering::Relaxed) <= x {
                continue;
            }
            let old = slot.fetch_min(x, Ordering::Relaxed);
            x = x.max(old);
            if x == EMPTY {
                return;
            }
        }
    }

    /// All slots (subpixel-major, K per subpixel, nearest first) as plain `u64`s to read or
    /// overwrite; written slots must keep that order (nearest first, [`EMPTY`] last).
    pub fn keys_mut(&mut self) -> &mut [u64] {
        // SAFETY: `AtomicU64` has the size and alignment of `u64`, and `&mut self` makes the
        // access exclusive.
        unsafe { std::slice::from_raw_parts_mut(self.data.as_mut_ptr() as *mut u64, self.data.len()) }
    }

    /// The K slots of subpixel (x, y), nearest first ([`EMPTY`] past the occupied ones).
    #[inline]
    pub fn slots(&self, x: u32, y: u32) -> impl Iterator<Item = u64> + '_ {
        let k = self.layers as usize;
        let base = ((y as usize) * self.width as usize + x as usize) * k;
        self.data[base..base + k].iter().map(|a| a.load(Ordering::Relaxed))
    }
}

impl super::tiles::Coverage for LayerBuffer {
    /// The farthest K-th nearest depth: once every subpixel's last slot is held, a particle
    /// behind it would be dropped by [`LayerBuffer::insert`].
    fn covered_far(&self, x0: u32, y0: u32, x1: u32, y1: u32) -> Option<f32> {
        let k = self.layers as usize;
        let mut far = 0u64;
        for y in y0..y1 {
            for x in x0..x1 {
                let i = (y as usize * self.width as usize + x as usize) * k + k - 1;
                let key = self.data[i].load(Ordering::Relaxed);
                if key == EMPTY {
                    return None;
                }
                far = far.max(key);
            }
        }
        Some(super::unpack(far).0)
    }

    /// Every subpixel's K-th slot below `limit`.
    fn covered_before(&self, x0: u32, y0: u32, x1: u32, y1: u32, limit: u64) -> bool {
        let k = self.layers as usize;
        (y0..y1).all(|y| {
            (x0..x1).all(|x| {
                let i = (y as usize * self.width as usize + x as usize) * k + k - 1;
                self.data[i].load(Ordering::Relaxed) < limit
            })
        })
    }
}

impl SplatTarget for LayerBuffer {
    #[inline]
    fn splat(&self, batch: &[Splat]) {
        for s in batch {
            self.insert(s.index, s.key);
        }
    }

    /// The K-th slot below `limit` (a key ≥ the last slot is dropped by [`LayerBuffer::insert`]).
    #[inline(always)]
    fn holds_before(&self, index: u32, limit: u64) -> bool {
        let k = self.layers as usize;
        self.data[index as usize * k + k - 1].load(Ordering::Relaxed) < limit
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::splat::{pack, unpack};

    /// Keys from a small LCG, with repeats.
    fn keys(n: usize, seed: u64) -> Vec<u64> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                pack(1.0 + ((s >> 40) % 200) as f32, ((s >> 20) % 7) as f32)
            })
            .collect()
    }

    #[test]
    fn keeps_the_k_nearest_sorted_in_any_order_and_across_threads() {
        for k in [1u32, 2, 5, 16] {
            let all = keys(3000, k as u64);
            let mut want = all.clone();
            want.sort_unstable();
            want.truncate(k as usize);
            // Serial, reversed, and 4 threads racing on the same subpixel.
            for variant in 0..3 {
                let buf = LayerBuffer::new(2, 1, k).unwrap();
                match variant {
                    0 => all.iter().for_each(|&x| buf.insert(1, x)),
                    1 => all.iter().rev().for_each(|&x| buf.insert(1, x)),
                    _ => std::thread::scope(|sc| {
                        for part in all.chunks(all.len() / 4 + 1) {
                            let b = &buf;
                            sc.spawn(move || part.iter().for_each(|&x| b.insert(1, x)));
                        }
                    }),
                }
                let got: Vec<u64> = buf.slots(1, 0).collect();
                assert_eq!(got, want, "k = {k}, variant {variant}");
                assert!(buf.slots(0, 0).all(|x| x == EMPTY));
            }
        }
        // Fewer particles than layers: the rest stay empty.
        let buf = LayerBuffer::new(1, 1, 4).unwrap();
        buf.insert(0, pack(3.0, 1.0));
        buf.insert(0, pack(2.0, 5.0));
        let got: Vec<u64> = buf.slots(0, 0).collect();
        assert_eq!(unpack(got[0]), (2.0, 5.0));
        assert_eq!(unpack(got[1]), (3.0, 1.0));
        assert_eq!(&got[2..], &[EMPTY, EMPTY]);
    }

    #[test]
    fn refuses_bad_layer_counts_and_huge_buffers() {
        assert!(LayerBuffer::new(4, 4, 0).is_err());
        assert!(LayerBuffer::new(4, 4, MAX_LAYERS + 1).is_err());
        let e = LayerBuffer::new(6000, 6000, 16).err().unwrap().to_string();
        assert!(e.contains("GiB"), "{e}");
    }
}

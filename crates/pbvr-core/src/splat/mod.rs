//! The subpixel buffer and the splat: (W·l) × (H·l) subpixels, each one u64
//! holding the nearest particle so far as `depth bits << 32 | scalar bits`
//! (depth > 0, so its f32 bits order like the depths). `AtomicU64::fetch_min`
//! makes the result independent of thread order; equal depths are broken by the
//! scalar bits. The scalar (not a colour) is stored so a colour-only change of
//! the transfer function needs no new particles.

pub mod layers;

use crate::error::{Error, Result};
use layers::SplatTarget;
use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};

pub mod binned;
pub mod tiles;

/// An empty subpixel (the kernels' u64 key).
pub use pbvr_kernels::key::EMPTY64 as EMPTY;
/// The u64 subpixel key and its inverse: one definition, in the kernels.
pub use pbvr_kernels::key::{pack64 as pack, unpack64 as unpack};

pub use crate::limits::MAX_BUFFER_BYTES;

/// One projected particle: its subpixel index and key.
#[derive(Clone, Copy, Debug, Default)]
pub struct Splat {
    /// Row-major subpixel index.
    pub index: u32,
    /// [`pack`]ed depth and scalar.
    pub key: u64,
}

/// The nearest particle per subpixel.
pub struct SplatBuffer {
    /// Subpixels across.
    pub width: u32,
    /// Subpixels down.
    pub height: u32,
    data: Vec<AtomicU64>,
    /// One lock per 2^[`binned::LOCK_SHIFT`] subpixels, held by a binned flush while it
    /// applies a tile with plain (unlocked) loads and stores.
    locks: Vec<std::sync::atomic::AtomicBool>,
}

impl SplatBuffer {
    /// An empty buffer; refused when larger than [`MAX_BUFFER_BYTES`].
    pub fn new(width: u32, height: u32) -> Result<SplatBuffer> {
        let n = width as u64 * height as u64;
        if n * 8 > MAX_BUFFER_BYTES {
            return Err(Error::Refused(format!(
                "a {width}x{height} subpixel buffer needs {:.1} GiB (at most {} GiB): lower the size or subpixel level",
                (n * 8) as f64 / (1u64 << 30) as f64,
                MAX_BUFFER_BYTES >> 30
            )));
        }
        let data = binned::huge_page_vec(n as usize, || AtomicU64::new(EMPTY));
        let locks = (0..(n >> binned::LOCK_SHIFT) + 1).map(|_| Default::default()).collect();
        Ok(SplatBuffer { width, height, data, locks })
    }

    /// Empties every subpixel.
    pub fn clear(&self) {
        self.data.par_iter().for_each(|a| a.store(EMPTY, Ordering::Relaxed));
    }

    /// Empties every subpixel with non-temporal (streaming) stores where the CPU has them
    /// (x86-64): the buffer's lines are not read first, about half the memory traffic of
    /// [`SplatBuffer::clear`]. Needs `&mut self`: nobody may splat meanwhile.
    pub fn clear_streaming(&mut self) {
        // SAFETY: `AtomicU64` has the size and alignment of `u64`, and `&mut self` makes the
        // access exclusive, so viewing the keys as plain `u64`s is sound.
        let keys: &mut [u64] =
            unsafe { std::slice::from_raw_parts_mut(self.data.as_mut_ptr() as *mut u64, self.data.len()) };
        keys.par_chunks_mut(1 << 18).for_each(fill_streaming);
    }

    /// The key of subpixel (x, y).
    #[inline]
    pub fn get(&self, x: u32, y: u32) -> u64 {
        self.data[(y as usize) * self.width as usize + x as usize].load(Ordering::Relaxed)
    }

    /// Whether the `n` subpixels from (x, y) along row y are all empty (the resolve's test for
    /// a pixel without particles).
    #[inline]
    pub fn span_is_empty(&self, x: u32, y: u32, n: u32) -> bool {
        let at = (y as usize) * self.width as usize + x as usize;
        self.data[at..at + n as usize].iter().all(|a| a.load(Ordering::Relaxed) == EMPTY)
    }

    /// All keys, row-major, as plain `u64`s to read or overwrite (a distributed renderer sends
    /// them and writes the composited keys back before resolving).
    pub fn keys_mut(&mut self) -> &mut [u64] {
        // SAFETY: `AtomicU64` has the size and alignment of `u64`, and `&mut self` makes the
        // access exclusive.
        unsafe { std::slice::from_raw_parts_mut(self.data.as_mut_ptr() as *mut u64, self.data.len()) }
    }

    /// All keys, row-major.
    pub fn keys(&self) -> impl IndexedParallelIterator<Item = u64> + '_ {
        self.data.par_iter().map(|a| a.load(Ordering::Relaxed))
    }
}

/// Fills `keys` with [`EMPTY`] using streaming stores (x86-64) or plain stores.
fn fill_streaming(keys: &mut [u64]) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{__m128i, _mm_set1_epi64x, _mm_sfence, _mm_stream_si128};
        let head = keys.as_ptr().align_offset(16).min(keys.len());
        let (a, rest) = keys.split_at_mut(head);
        a.fill(EMPTY);
        let pairs = rest.len() / 2;
        // SAFETY: SSE2 is part of x86-64; `rest[..2 * pairs]` is 16-byte aligned and ours.
        unsafe {
            let ones = _mm_set1_epi64x(-1);
            let p = rest.as_mut_ptr() as *mut __m128i;
            for i in 0..pairs {
                _mm_stream_si128(p.add(i), ones);
            }
            _mm_sfence();
        }
        rest[2 * pairs..].fill(EMPTY);
    }
    #[cfg(not(target_arch = "x86_64"))]
    keys.fill(EMPTY);
}

/// Splats a batch: each subpixel keeps the smallest key (nearest particle).
#[inline]
pub fn splat(batch: &[Splat], buffer: &SplatBuffer) {
    for s in batch {
        let cell = &buffer.data[s.index as usize];
        if s.key < cell.load(Ordering::Relaxed) {
            cell.fetch_min(s.key, Ordering::Relaxed);
        }
    }
}

/// A fixed-size batch of splats filled by one worker and flushed when full (no allocation per particle).
pub struct Batch {
    items: [Splat; Batch::SIZE],
    len: usize,
}

impl Default for Batch {
    fn default() -> Self {
        Batch { items: [Splat::default(); Batch::SIZE], len: 0 }
    }
}

impl Batch {
    /// Splats per flush.
    pub const SIZE: usize = 512;

    /// Adds a splat, flushing into `buffer` when full.
    #[inline(always)]
    pub fn push(&mut self, s: Splat, buffer: &impl SplatTarget) {
        self.items[self.len] = s;
        self.len += 1;
        if self.len == Batch::SIZE {
            self.flush(buffer);
        }
    }

    /// Splats what is held.
    pub fn flush(&mut self, buffer: &impl SplatTarget) {
        buffer.splat(&self.items[..self.len]);
        self.len = 0;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_wins_whatever_the_order() {
        let buf = SplatBuffer::new(4, 3).unwrap();
        let near = Splat { index: 5, key: pack(1.5, 7.0) };
        let far = Splat { index: 5, key: pack(2.5, -3.0) };
        let farther = Splat { index: 5, key: pack(100.0, 1.0) };
        splat(&[far, near, farther], &buf);
        assert_eq!(unpack(buf.get(1, 1)), (1.5, 7.0));
        buf.clear();
        splat(&[farther, far], &buf);
        splat(&[near], &buf);
        assert_eq!(unpack(buf.get(1, 1)), (1.5, 7.0));
        assert_eq!(buf.get(0, 0), EMPTY);
        // Depth order is kept by the packed key for positive depths.
        let mut d = 1e-30f32;
        while d < 1e30 {
            assert!(pack(d, -5.0) < pack(d * 1.001, -5.0));
            d *= 3.7;
        }
    }

    #[test]
    fn streaming_clear_empties_everything() {
        for (w, h) in [(1, 1), (3, 5), (517, 301)] {
            let mut buf = SplatBuffer::new(w, h).unwrap();
            let all: Vec<Splat> = (0..w * h).map(|i| Splat { index: i, key: pack(1.0, i as f32) }).collect();
            splat(&all, &buf);
            assert!(buf.keys().all(|k| k != EMPTY));
            buf.clear_streaming();
            assert!(buf.keys().all(|k| k == EMPTY));
        }
    }

    #[test]
    fn refuses_huge_buffers() {
        assert!(SplatBuffer::new(16384 * 16, 16384 * 16).is_err());
    }
}

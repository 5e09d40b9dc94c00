//! A cell's candidate count. The plan gives each sampled cell an expectation
//! e (Eq. 1: p_cell = V_cell / V_grid · p_max; physical: V_cell · ρ_max); the
//! count drawn is ⌊e⌋ + 1 with probability e − ⌊e⌋, decided in integers: the
//! fraction as a 32-bit fixed-point number compared with the cell's hash word
//! (so every device rounds alike). The counts' prefix sum is held per dispatch
//! as u32 offsets; a candidate finds its cell by binary search in them.

use crate::hash::{particle_words, CELL_STREAM};

/// A cell's expectation split for stochastic rounding: `floor` + `frac` / 2³².
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Expected {
    /// ⌊e⌋.
    pub floor: u32,
    /// The fraction e − ⌊e⌋ in units of 2⁻³² (rounded down).
    pub frac: u32,
}

impl Expected {
    /// Splits `e` (finite, 0 ≤ e < [`CELL_STREAM`]; the plan checks) into floor and fixed-point fraction.
    #[inline]
    pub fn of(e: f64) -> Expected {
        let floor = e as u32;
        let f = (e - floor as f64) * 4_294_967_296.0;
        let frac = if f >= 4_294_967_295.0 { u32::MAX } else { f as u32 };
        Expected { floor, frac }
    }

    /// The same from an f32 expectation (for devices without f64). A port may compute it in
    /// f32 alone: e − ⌊e⌋ and the scaling by 2³² are exact in any binary format, so the result
    /// is [`Expected::of`] of the f32 value; it differs from `of` of an f64 expectation only by
    /// that expectation's rounding to f32.
    #[inline]
    pub fn of_f32(e: f32) -> Expected {
        Expected::of(e as f64)
    }
}

/// The candidate count of `cell` in `ensemble`: `floor`, plus one when the cell's hash word
/// (word 0 of particle [`CELL_STREAM`]) is below `frac`.
#[inline(always)]
pub fn cell_count(e: Expected, seed: u32, cell: u32, ensemble: u32) -> u32 {
    let r = particle_words(seed, cell, ensemble, CELL_STREAM)[0];
    e.floor + (r < e.frac) as u32
}

/// How many of a bisected piece's `n` candidates go to its first half (heap child 2·id; the
/// second, 2·id + 1, gets the rest): ⌊n/2⌋, plus one for an odd `n` when bit 31 of word 1 of the
/// piece's [`CELL_STREAM`] particle is set (`stream`: the piece's ensemble word, as its own
/// candidates use; word 0 rounds counts). The halves have equal volumes, so every candidate stays
/// uniform over the piece in expectation: a stratified split, used for deep cells.
#[inline(always)]
pub fn split_count(n: u32, seed: u32, cell: u32, stream: u32) -> u32 {
    let r = particle_words(seed, cell, stream, CELL_STREAM)[1];
    n / 2 + (n & 1 & (r >> 31))
}

/// The index `i` of the cell holding candidate `j`, for exclusive prefix sums `offsets`
/// (`offsets[i]..offsets[i + 1]` are cell i's candidates, `offsets[0] = 0`): the last `i` with
/// `offsets[i] <= j`. The binary search a GPU workgroup does (lower bound over `offsets[1..]`).
#[inline]
pub fn locate(offsets: &[u32], j: u32) -> usize {
    // Lower bound: the first start greater than j, over the cells' starts offsets[..n].
    let (mut lo, mut hi) = (0usize, offsets.len() - 1);
    while lo < hi {
        let mid = (lo + hi) / 2;
        if offsets[mid] <= j {
            lo = mid + 1;
        } else {
            hi = mid;
        }
    }
    lo - 1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rounding_is_unbiased() {
        // Mean count over many cells of the same expectation is e (binomial bound).
        for e in [0.0, 0.25, 1.5, 7.999, 12.0625] {
            let x = Expected::of(e);
            let n = 200_000u32;
            let sum: u64 = (0..n).map(|c| cell_count(x, 5, c, 0) as u64).sum();
            let mean = sum as f64 / n as f64;
            let f = e - e.floor();
            let sd = (f * (1.0 - f) / n as f64).sqrt();
            assert!((mean - e).abs() <= 5.0 * sd + 1e-12, "e {e}: mean {mean}");
        }
        assert_eq!(Expected::of(3.0), Expected { floor: 3, frac: 0 });
        assert_eq!(Expected::of(0.5), Expected { floor: 0, frac: 1 << 31 });
    }

    #[test]
    fn split_counts_add_up_and_halve_odd_counts_evenly() {
        let mut extra = 0u32;
        for c in 0..20_000u32 {
            let n = 2 * (c % 50) + 1;
            let a = split_count(n, 3, c, 7);
            assert!(a == n / 2 || a == n / 2 + 1, "n {n}: {a}");
            extra += a - n / 2;
            assert_eq!(split_count(n - 1, 3, c, 7), (n - 1) / 2, "even counts split exactly");
        }
        // The odd candidate goes to either half with probability 1/2 (binomial bound, 5 sd).
        assert!((extra as f64 - 10_000.0).abs() < 5.0 * 70.8, "{extra} of 20000");
    }

    #[test]
    fn locate_matches_a_linear_scan() {
        let offsets = [0u32, 0, 3, 3, 3, 7, 8, 12];
        for j in 0..12 {
            let want = (0..offsets.len() - 1).rev().find(|&i| offsets[i] <= j && j < offsets[i + 1]).unwrap();
            assert_eq!(locate(&offsets, j), want, "j {j}");
        }
    }
}

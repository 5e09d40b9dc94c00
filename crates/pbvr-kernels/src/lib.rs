//! pbvr-kernels: every rule of the particle pipeline that must give the same
//! bits wherever it runs — the CPU sampler of `pbvr-core` calls these
//! functions, and the WGSL shaders of `pbvr-gpu` are line-by-line ports of them
//! (pbrt-v4's idea: one definition of each sampling rule). Only 32-bit integer
//! and f32 arithmetic, in the order written here (no fused multiply-add on the
//! CPU; see `golden/README.md` for what a port must match and where a GPU may
//! differ).
//!
//! In the order of the paper's pipeline:
//! - [`hash`]: the counter-based random words of each (seed, cell, ensemble, particle) and their uniforms;
//! - [`count`]: a cell's candidate count (Eq. 1's expectation rounded stochastically, in integers),
//!   and locating a candidate's cell in the per-dispatch u32 offsets;
//! - [`fold`]: Rocchini's cube folding of three uniforms into barycentric weights, the linear
//!   scalar and the projection at those weights;
//! - [`accept`]: the rejection tests (paper: opacity; physical: ρ/ρ_max);
//! - [`key`]: the subpixel key packings (u64 depth|scalar; portable u32 depth|scalar index);
//! - [`lut`]: lookup-table indexing;
//! - [`resolve`]: subpixels to a pixel (mean, ζ depth enhancement);
//! - [`shade`]: shading — the normal a particle carries (octahedral code beside its colour
//!   index) and the Blinn–Phong lighting applied to it;
//! - [`particle`]: the whole per-candidate rule composed from the above, one candidate at a time
//!   ([`particle::candidate`], with an optional early depth test: [`particle::candidate_unless`])
//!   or [`particle::LANES`] side by side ([`particle::candidates_unless`], the same outcomes).
//!
//! The contract is executable: `golden/vectors.json` holds inputs and the exact outputs of an
//! independent implementation (`scripts/golden_vectors.py`, IEEE single precision emulated in
//! Python); `tests/golden.rs` checks this crate against it, and any port must pass the same file.

#![cfg_attr(not(feature = "std"), no_std)]
#![deny(missing_docs)]
#![allow(clippy::neg_cmp_op_on_partial_ord)] // `!(x < y)` deliberately treats NaN as failing the test

pub mod accept;
pub mod count;
pub mod fold;
pub mod hash;
pub mod key;
pub mod lut;
pub mod particle;
pub mod resolve;
pub mod shade;

/// √x in f32, correctly rounded (IEEE 754 square root; WGSL's `sqrt` on a GPU may differ by an ulp).
#[inline(always)]
pub fn sqrt(x: f32) -> f32 {
    #[cfg(feature = "std")]
    {
        x.sqrt()
    }
    #[cfg(not(feature = "std"))]
    {
        libm::sqrtf(x)
    }
}

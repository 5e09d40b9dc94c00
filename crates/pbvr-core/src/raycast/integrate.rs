//! The emission–absorption integral along one ray segment on which the scalar
//! is linear: splitting at transfer-function breakpoints, and the integral on
//! each piece (colour and opacity linear in t) with a bounded quadrature error.
//!
//! On a piece of length ℓ with colour c(x) = c0 + (c1 − c0)x/ℓ and opacity
//! a(x) linear (b = 1 − a linear), τ = −ln b / u and the optical depth
//! D(x) = ∫₀ˣ τ = −(x/u)·⟨ln b⟩ where ⟨ln b⟩ is the mean of ln over
//! [b0, b(x)] (closed form, evaluated without cancellation). Integrating by
//! parts, using d/dx e^(−D) = −τ e^(−D):
//!
//! ∫₀^ℓ c τ e^(−D) dx = c0 − c1·T + (c1 − c0)·(1/ℓ)∫₀^ℓ e^(−D) dx,  T = e^(−D(ℓ)),
//!
//! so only one scalar integral J = (1/ℓ)∫ e^(−D) remains, shared by the three
//! channels. J is exact in closed form when a is constant; otherwise it is
//! integrated with 4-point Gauss–Legendre on sub-intervals over which ln b
//! changes by at most 1/4 and D by at most 1/4 (see `docs/raycast.md` and the
//! test `piece_matches_brute_force` for the bound: < 1e-8 per piece, colour units).

use crate::scene::tf::{TransferFunction, MAX_OPACITY};

/// Colour and opacity at the transfer function's breakpoints: linear between them.
#[derive(Clone, Debug)]
pub struct Table {
    /// Sorted breakpoints (every colour and opacity point).
    pub xs: Vec<f64>,
    /// Colour at each breakpoint.
    pub rgb: Vec<[f64; 3]>,
    /// Opacity at each breakpoint (clamped to [0, MAX_OPACITY]).
    pub a: Vec<f64>,
    /// World length the opacities refer to.
    pub unit: f64,
}

/// Largest change of ln(1 − a) and of the optical depth per quadrature sub-interval.
const STEP: f64 = 0.25;
/// Optical depth beyond which the rest of a piece is dropped (e^-40 ≈ 4e-18).
const DEPTH_CUTOFF: f64 = 40.0;
/// Most quadrature sub-intervals per piece.
const MAX_SUB: usize = 512;

const GL_X: [f64; 4] =
    [0.5 - 0.430568155797026, 0.5 - 0.169990521792428, 0.5 + 0.169990521792428, 0.5 + 0.430568155797026];
const GL_W: [f64; 4] = [0.173927422568727, 0.326072577431273, 0.326072577431273, 0.173927422568727];

impl Table {
    /// Tabulates `tf` at its breakpoints.
    pub fn new(tf: &TransferFunction) -> Table {
        let xs = tf.breakpoints();
        let rgb = xs.iter().map(|&x| tf.color(x)).collect();
        let a = xs.iter().map(|&x| tf.opacity(x)).collect();
        Table { xs, rgb, a, unit: tf.unit_distance }
    }

    /// As [`Table::eval`], given `i` = the number of breakpoints ≤ `s`.
    #[inline]
    fn eval_at(&self, i: usize, s: f64) -> ([f64; 3], f64) {
        let n = self.xs.len();
        if i == 0 {
            return (self.rgb[0], self.a[0]);
        }
        if i >= n {
            return (self.rgb[n - 1], self.a[n - 1]);
        }
        let (x0, x1) = (self.xs[i - 1], self.xs[i]);
        let w = (s - x0) / (x1 - x0);
        let (c0, c1) = (self.rgb[i - 1], self.rgb[i]);
        let a = self.a[i - 1] + w * (self.a[i] - self.a[i - 1]);
        ([0, 1, 2].map(|k| c0[k] + w * (c1[k] - c0[k])), a.clamp(0.0, MAX_OPACITY))
    }

    /// Composites the segment of length `len` on which the scalar goes linearly
    /// from `s0` to `s1` onto `acc` (colour so far, transmittance so far), front to back.
    /// Returns the number of pieces integrated.
    #[inline]
    pub fn segment(&self, s0: f64, s1: f64, len: f64, acc: &mut Accum) -> usize {
        if !(len > 0.0) {
            return 0;
        }
        let i0 = self.xs.partition_point(|&x| x <= s0);
        let i1 = if s1 == s0 { i0 } else { self.xs.partition_point(|&x| x <= s1) };
        let ev0 = self.eval_at(i0, s0);
        let ev1 = self.eval_at(i1, s1);
        if i0 == i1 {
            // no breakpoint inside: one piece (nothing at all when transparent)
            if ev0.1 > 0.0 || ev1.1 > 0.0 {
                composite(acc, piece(len, ev0.0, ev0.1, ev1.0, ev1.1, self.unit));
            }
            return 1;
        }
        let (mut x_start, mut prev, mut pieces) = (0.0, ev0, 0);
        let ds = s1 - s0;
        let mut emit = |next: ([f64; 3], f64), x_end: f64, acc: &mut Accum| {
            let l = x_end - x_start;
            if l > 0.0 {
                if prev.1 > 0.0 || next.1 > 0.0 {
                    composite(acc, piece(l, prev.0, prev.1, next.0, next.1, self.unit));
                }
                pieces += 1;
            }
            x_start = x_end;
            prev = next;
        };
        let mut place = |j: usize, acc: &mut Accum| {
            let xt = ((self.xs[j] - s0) / ds * len).clamp(0.0, len);
            emit((self.rgb[j], self.a[j]), xt, acc);
        };
        // breakpoints strictly between the ends, in the order the ray meets them
        if i1 > i0 {
            (i0..i1).for_each(|j| place(j, acc));
        } else {
            (i1..i0).rev().for_each(|j| place(j, acc));
        }
        emit(ev1, len, acc);
        pieces
    }
}

impl Table {
    /// Colour and opacity at scalar `s` (linear between breakpoints, clamped outside).
    #[inline]
    pub fn eval(&self, s: f64) -> ([f64; 3], f64) {
        self.eval_at(self.xs.partition_point(|&x| x <= s), s)
    }

    /// [`Table::segment`] for a scene coloured by another field than its opacity: along the
    /// segment the colour field goes linearly from `c0` to `c1` and the opacity field from
    /// `s0` to `s1`. The segment is split wherever either meets a breakpoint (`splits` is
    /// scratch), so colour and opacity are linear on every piece and each piece is
    /// integrated as in [`Table::segment`]. Returns the number of pieces.
    #[allow(clippy::too_many_arguments)]
    pub fn segment2(
        &self,
        c0: f64,
        c1: f64,
        s0: f64,
        s1: f64,
        len: f64,
        acc: &mut Accum,
        splits: &mut Vec<f64>,
    ) -> usize {
        if !(len > 0.0) {
            return 0;
        }
        splits.clear();
        splits.push(0.0);
        for (a, b) in [(c0, c1), (s0, s1)] {
            let (lo, hi) = if a < b { (a, b) } else { (b, a) };
            if hi > lo {
                let from = self.xs.partition_point(|&x| x <= lo);
                for &x in self.xs[from..].iter().take_while(|&&x| x < hi) {
                    splits.push(((x - a) / (b - a) * len).clamp(0.0, len));
                }
            }
        }
        splits.push(len);
        splits.sort_by(f64::total_cmp);
        let at = |x: f64| {
            let f = x / len;
            (self.eval(c0 + (c1 - c0) * f).0, self.eval(s0 + (s1 - s0) * f).1)
        };
        let mut pieces = 0;
        let mut prev = (0.0, at(0.0));
        for &x in splits[1..].iter() {
            if x > prev.0 {
                let next = at(x);
                if prev.1 .1 > 0.0 || next.1 > 0.0 {
                    composite(acc, piece(x - prev.0, prev.1 .0, prev.1 .1, next.0, next.1, self.unit));
                }
                pieces += 1;
                prev = (x, next);
            }
        }
        pieces
    }
}

#[inline]
fn composite(acc: &mut Accum, (e, t): ([f64; 3], f64)) {
    for k in 0..3 {
        acc.color[k] += acc.transmittance * e[k];
    }
    acc.transmittance *= t;
}

/// Front-to-back compositing state of one ray.
#[derive(Clone, Copy, Debug)]
pub struct Accum {
    /// Colour accumulated so far.
    pub color: [f64; 3],
    /// Transmittance from the eye to the current point.
    pub transmittance: f64,
}

impl Default for Accum {
    fn default() -> Self {
        Accum { color: [0.0; 3], transmittance: 1.0 }
    }
}

/// Mean of ln over [p, q] (p, q > 0), without cancellation when p ≈ q.
#[inline]
fn log_mean(p: f64, q: f64) -> f64 {
    let m = 0.5 * (p + q);
    let h = (q - p) / (2.0 * m);
    if h.abs() < 1e-2 {
        let h2 = h * h;
        m.ln() - h2 * (1.0 / 6.0 + h2 * (1.0 / 20.0 + h2 * (1.0 / 42.0)))
    } else {
        (q * q.ln() - p * p.ln()) / (q - p) - 1.0
    }
}

/// Emission (per channel) and transmittance of one piece of length `len` on
/// which colour goes linearly from `c0` to `c1` and opacity from `a0` to `a1`
/// (opacity per `unit` of length).
pub fn piece(len: f64, c0: [f64; 3], a0: f64, c1: [f64; 3], a1: f64, unit: f64) -> ([f64; 3], f64) {
    if !(a0 > 0.0 || a1 > 0.0) || !(len > 0.0) {
        return ([0.0; 3], 1.0);
    }
    let (b0, b1) = (1.0 - a0.clamp(0.0, MAX_OPACITY), 1.0 - a1.clamp(0.0, MAX_OPACITY));
    // Optical depth from the piece start to x.
    let depth = |x: f64| {
        let b = b0 + (b1 - b0) * (x / len);
        -(x / unit) * log_mean(b0, b.max(1e-300))
    };
    let total = depth(len);
    let t = (-total).exp();
    let j = if (b1 - b0).abs() <= 1e-13 * b0 {
        // Constant τ: J = (1 − e^−Δ)/Δ.
        if total > 1e-12 {
            -(-total).exp_m1() / total
        } else {
            1.0 - 0.5 * total
        }
    } else {
        quadrature(len, b0, b1, total, &depth)
    };
    let e = [0, 1, 2].map(|k| c0[k] - c1[k] * t + (c1[k] - c0[k]) * j);
    (e, t)
}

/// J = (1/ℓ)∫₀^ℓ e^(−D(x)) dx by Gauss–Legendre on sub-intervals geometric in b
/// (|Δ ln b| ≤ STEP), each split further so that D changes by ≤ STEP.
fn quadrature(len: f64, b0: f64, b1: f64, total: f64, depth: &dyn Fn(f64) -> f64) -> f64 {
    let ratio = (b1 / b0).ln();
    let ng = ((ratio.abs() / STEP).ceil() as usize).clamp(1, MAX_SUB);
    let mut sum = 0.0;
    let mut x0 = 0.0;
    let mut d0 = 0.0;
    let mut used = 0usize;
    for g in 1..=ng {
        let xg = if g == ng { len } else { len * (b0 * (ratio * g as f64 / ng as f64).exp() - b0) / (b1 - b0) };
        let dg = if g == ng { total } else { depth(xg) };
        let nu = (((dg - d0) / STEP).ceil() as usize).clamp(1, MAX_SUB.saturating_sub(used).max(1));
        let h = (xg - x0) / nu as f64;
        for u in 0..nu {
            let xa = x0 + h * u as f64;
            let mut s = 0.0;
            for q in 0..4 {
                s += GL_W[q] * (-depth(xa + h * GL_X[q])).exp();
            }
            sum += s * h;
        }
        used += nu;
        x0 = xg;
        d0 = dg;
        if d0 > DEPTH_CUTOFF {
            break;
        }
    }
    sum / len
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Independent brute force: midpoint rule on the raw definition with
    /// τ(x) = −ln(1 − a(x))/u accumulated numerically.
    fn brute(len: f64, c0: [f64; 3], a0: f64, c1: [f64; 3], a1: f64, unit: f64) -> ([f64; 3], f64) {
        let n = 200_000;
        let h = len / n as f64;
        let (mut e, mut d) = ([0.0; 3], 0.0f64);
        for i in 0..n {
            let x = (i as f64 + 0.5) / n as f64;
            let a = a0 + (a1 - a0) * x;
            let tau = -(1.0 - a).ln() / unit;
            // exact transmittance over this tiny step, midpoint colour
            let step = tau * h;
            let w = (-d).exp() * -(-step).exp_m1();
            for k in 0..3 {
                e[k] += (c0[k] + (c1[k] - c0[k]) * x) * w;
            }
            d += step;
        }
        (e, (-d).exp())
    }

    #[test]
    fn piece_matches_brute_force() {
        let cs = [([1.0, 0.0, 0.5], [0.0, 1.0, 0.5]), ([0.2, 0.2, 0.2], [0.2, 0.2, 0.2])];
        let mut worst: f64 = 0.0;
        for &(a0, a1) in &[(0.0, 0.3), (0.5, 0.01), (0.0, 0.999), (0.9, 0.2), (0.3, 0.3), (0.05, 0.06), (1e-6, 0.0)] {
            for &len in &[0.01, 0.3, 2.0, 17.0] {
                for &(c0, c1) in &cs {
                    let (e, t) = piece(len, c0, a0, c1, a1, 0.7);
                    let (eb, tb) = brute(len, c0, a0, c1, a1, 0.7);
                    worst = worst.max((t - tb).abs());
                    for k in 0..3 {
                        worst = worst.max((e[k] - eb[k]).abs());
                    }
                }
            }
        }
        eprintln!("piece worst {worst:e}");
        // the brute force itself is accurate to ~1e-10 (exact per step, midpoint colour, 2e5 steps)
        assert!(worst < 1e-8, "worst piece error {worst:e}");
    }

    #[test]
    fn constant_piece_is_closed_form() {
        let (e, t) = piece(2.0, [0.4, 0.5, 0.6], 0.5, [0.4, 0.5, 0.6], 0.5, 1.0);
        assert!((t - 0.25).abs() < 1e-14);
        for (k, c) in [0.4, 0.5, 0.6].iter().enumerate() {
            assert!((e[k] - c * 0.75).abs() < 1e-14);
        }
    }

    #[test]
    fn splitting_a_segment_is_seamless() {
        let tf = TransferFunction::new(
            [0.0, 10.0],
            vec![(0.0, [0.0, 0.0, 1.0]), (3.0, [0.0, 1.0, 0.0]), (10.0, [1.0, 0.0, 0.0])],
            vec![(0.0, 0.0), (4.0, 0.5), (6.0, 0.0), (10.0, 0.3)],
            0.5,
        )
        .unwrap();
        let t = Table::new(&tf);
        let mut whole = Accum::default();
        t.segment(9.5, 0.5, 3.0, &mut whole);
        let mut parts = Accum::default();
        t.segment(9.5, 6.5, 1.0, &mut parts);
        t.segment(6.5, 2.0, 1.5, &mut parts);
        t.segment(2.0, 0.5, 0.5, &mut parts);
        assert!((whole.transmittance - parts.transmittance).abs() < 1e-12);
        for k in 0..3 {
            assert!((whole.color[k] - parts.color[k]).abs() < 1e-9, "{whole:?} {parts:?}");
        }
    }
}

//! Transfer function: piecewise-linear colour and opacity of the scalar, as
//! ParaView's `RGBPoints` and `vtkPiecewiseFunction` (clamped to the end
//! values outside their points), with opacity per `unit_distance` of ray
//! length and the extinction τ = −ln(1 − a) / unit_distance that the scene format (docs/scene.md) defines.

use crate::error::{Error, Result};

/// Largest opacity used, so that τ stays finite (a = 1 would be an opaque wall).
pub const MAX_OPACITY: f64 = 1.0 - 1e-6;

/// Colour and opacity as functions of the scalar.
#[derive(Clone, Debug, PartialEq)]
pub struct TransferFunction {
    /// Scalar range the points are given in.
    pub range: [f64; 2],
    /// `(x, [r, g, b])`, sorted by x, at least one point.
    pub rgb_points: Vec<(f64, [f64; 3])>,
    /// `(x, a)`, sorted by x, at least one point, a in [0, 1].
    pub opacity_points: Vec<(f64, f64)>,
    /// World length that opacities refer to.
    pub unit_distance: f64,
    /// The opacity field's range the opacity points were made over (`opacity_range`), when
    /// the opacity comes from another field than the colour; `None`: [`Self::range`].
    /// Drawing does not read it (the points are absolute); editors and defaults do.
    pub opacity_range: Option<[f64; 2]>,
}

/// Evaluates a clamped piecewise-linear function given by sorted points.
fn lerp_points<const N: usize>(pts: &[(f64, [f64; N])], s: f64) -> [f64; N] {
    let first = pts[0];
    if s.is_nan() || s <= first.0 {
        return first.1;
    }
    let i = pts.partition_point(|p| p.0 <= s);
    if i >= pts.len() {
        return pts[pts.len() - 1].1;
    }
    let (a, b) = (pts[i - 1], pts[i]);
    let t = if b.0 > a.0 { (s - a.0) / (b.0 - a.0) } else { 1.0 };
    std::array::from_fn(|k| a.1[k] + t * (b.1[k] - a.1[k]))
}

impl TransferFunction {
    /// Builds and validates a transfer function (points sorted by x, values in [0, 1]).
    pub fn new(
        range: [f64; 2],
        rgb_points: Vec<(f64, [f64; 3])>,
        opacity_points: Vec<(f64, f64)>,
        unit_distance: f64,
    ) -> Result<TransferFunction> {
        if !(range[0].is_finite() && range[1].is_finite() && range[0] < range[1]) {
            return Err(Error::scene("transfer_function.range", format!("needs min < max, got {range:?}")));
        }
        if !(unit_distance.is_finite() && unit_distance > 0.0) {
            return Err(Error::scene("transfer_function.unit_distance", format!("must be > 0, got {unit_distance}")));
        }
        if rgb_points.is_empty() {
            return Err(Error::scene("transfer_function.rgb_points", "needs at least one point"));
        }
        if opacity_points.is_empty() {
            return Err(Error::scene("transfer_function.opacity_points", "needs at least one point"));
        }
        for w in rgb_points.windows(2) {
            if !(w[0].0 <= w[1].0) {
                return Err(Error::scene("transfer_function.rgb_points", "x values must be non-decreasing"));
            }
        }
        for w in opacity_points.windows(2) {
            if !(w[0].0 <= w[1].0) {
                return Err(Error::scene("transfer_function.opacity_points", "x values must be non-decreasing"));
            }
        }
        if rgb_points.iter().any(|(x, c)| !x.is_finite() || c.iter().any(|v| !(0.0..=1.0).contains(v))) {
            return Err(Error::scene("transfer_function.rgb_points", "colours must be in 0..1 and x finite"));
        }
        if opacity_points.iter().any(|(x, a)| !x.is_finite() || !(0.0..=1.0).contains(a)) {
            return Err(Error::scene("transfer_function.opacity_points", "opacities must be in 0..1 and x finite"));
        }
        Ok(TransferFunction { range, rgb_points, opacity_points, unit_distance, opacity_range: None })
    }

    /// The range of the opacity points' field: `opacity_range`, else `range`.
    pub fn opacity_range(&self) -> [f64; 2] {
        self.opacity_range.unwrap_or(self.range)
    }

    /// Colour at scalar `s`.
    pub fn color(&self, s: f64) -> [f64; 3] {
        lerp_points(&self.rgb_points, s)
    }

    /// Opacity per unit distance at scalar `s`, clamped to [0, MAX_OPACITY].
    pub fn opacity(&self, s: f64) -> f64 {
        let p = &self.opacity_points;
        let a = if s.is_nan() || s <= p[0].0 {
            p[0].1
        } else {
            let i = p.partition_point(|q| q.0 <= s);
            if i >= p.len() {
                p[p.len() - 1].1
            } else {
                let (a, b) = (p[i - 1], p[i]);
                let t = if b.0 > a.0 { (s - a.0) / (b.0 - a.0) } else { 1.0 };
                a.1 + t * (b.1 - a.1)
            }
        };
        a.clamp(0.0, MAX_OPACITY)
    }

    /// Extinction coefficient τ(s) = −ln(1 − a(s)) / unit_distance (per world length).
    pub fn extinction(&self, s: f64) -> f64 {
        -(1.0 - self.opacity(s)).ln() / self.unit_distance
    }

    /// Sorted, de-duplicated x of every colour and opacity point: between two
    /// consecutive breakpoints both functions are linear in the scalar.
    pub fn breakpoints(&self) -> Vec<f64> {
        let mut xs: Vec<f64> =
            self.rgb_points.iter().map(|p| p.0).chain(self.opacity_points.iter().map(|p| p.0)).collect();
        xs.sort_by(f64::total_cmp);
        xs.dedup();
        xs
    }

    /// Largest opacity over the scalar interval `[lo, hi]` (ends and interior breakpoints).
    pub fn max_opacity_in(&self, lo: f64, hi: f64) -> f64 {
        let mut a = self.opacity(lo).max(self.opacity(hi));
        let i0 = self.opacity_points.partition_point(|p| p.0 <= lo);
        for p in &self.opacity_points[i0..] {
            if p.0 >= hi {
                break;
            }
            a = a.max(p.1.min(MAX_OPACITY));
        }
        a
    }

    /// Mean opacity over `[lo, hi]` of the scalar (exact for the piecewise-linear function).
    pub fn mean_opacity_in(&self, lo: f64, hi: f64) -> f64 {
        if !(hi > lo) {
            return self.opacity(lo);
        }
        // Trapezoids between lo, the interior breakpoints and hi (no allocation: called per cell).
        let inner = self.opacity_points.iter().map(|p| p.0).filter(|&x| x > lo && x < hi);
        let (mut integral, mut x0, mut a0) = (0.0, lo, self.opacity(lo));
        for x in inner.chain(std::iter::once(hi)) {
            let a = self.opacity(x);
            integral += 0.5 * (a0 + a) * (x - x0);
            (x0, a0) = (x, a);
        }
        integral / (hi - lo)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tf() -> TransferFunction {
        TransferFunction::new(
            [0.0, 10.0],
            vec![(0.0, [0.0, 0.0, 1.0]), (10.0, [1.0, 0.0, 0.0])],
            vec![(0.0, 0.0), (4.0, 0.5), (10.0, 0.1)],
            2.0,
        )
        .unwrap()
    }

    #[test]
    fn piecewise_linear_and_clamped() {
        let t = tf();
        assert_eq!(t.color(5.0), [0.5, 0.0, 0.5]);
        assert_eq!(t.color(-3.0), [0.0, 0.0, 1.0]);
        assert_eq!(t.color(30.0), [1.0, 0.0, 0.0]);
        assert!((t.opacity(2.0) - 0.25).abs() < 1e-12);
        assert!((t.opacity(7.0) - 0.3).abs() < 1e-12);
        assert!((t.extinction(4.0) - (-(0.5f64).ln() / 2.0)).abs() < 1e-12);
    }

    #[test]
    fn max_and_mean_include_interior_breakpoints() {
        let t = tf();
        assert!((t.max_opacity_in(1.0, 9.0) - 0.5).abs() < 1e-12);
        // ∫_0^10 a = 0.5*4*0.5 + 0.5*6*(0.5+0.1) = 1 + 1.8
        assert!((t.mean_opacity_in(0.0, 10.0) - 0.28).abs() < 1e-12);
    }
}

//! Shading by the field's gradient: the normal a particle carries and the
//! lighting applied to it at resolve (and to each sample of the exact ray
//! caster), one definition for every backend.
//!
//! - The normal is n = −∇s/|∇s| (towards lower values), the gradient interpolated linearly in
//!   the cell from per-vertex gradients (smooth) or the cell's own (flat). It travels as a
//!   20-bit octahedral code ([`encode_normal`]: two 10-bit coordinates, steps of 2/1022 on the
//!   octahedron's square, under 0.25° at worst) beside the colour scalar's table index in the
//!   32 bits a key carries ([`word`]); [`UNSHADED`] marks a particle whose gradient is below the
//!   frame's floor (|∇s|² < `g_min2`, or not finite): it is drawn with its unshaded colour.
//! - Lighting ([`shade`]) is Blinn–Phong with VTK's names: `c·(ambient + diffuse·max(n·l, 0)) +
//!   specular·max(n·h, 0)^power`, white specular, zero specular where n·l ≤ 0;
//!   two-sided lighting takes |n·l| and |n·h| instead. `l` points towards the light, `v` towards
//!   the eye and h = (l + v)/|l + v|; all three unit vectors in one space.
//!
//! Encoding and decoding are exact f32 arithmetic in the order written (the golden vectors hold
//! their bits); [`shade`] uses `powf`, which a port may round differently by an ulp or so.

use crate::lut::Table;

/// Bits of the octahedral normal code in a carried word.
pub const NORMAL_BITS: u32 = 20;

/// Steps of each octahedral coordinate over [−1, 1]: codes 0..=1022 (1022 is even, so 0 is exact).
pub const OCT_STEPS: u32 = 1022;

/// Half of [`OCT_STEPS`]: the code of coordinate 0.
const HALF: f32 = (OCT_STEPS / 2) as f32;

/// The code of a particle drawn unshaded (its first coordinate 1023, never a normal's).
pub const UNSHADED: u32 = (1 << NORMAL_BITS) - 1;

#[inline(always)]
fn sign(x: f32) -> f32 {
    if x >= 0.0 {
        1.0
    } else {
        -1.0
    }
}

#[inline(always)]
fn quantise(t: f32) -> u32 {
    // t in [−1, 1] to 0..=OCT_STEPS, rounded to nearest (HALF maps to 0).
    let q = t * HALF + HALF + 0.5;
    (q.max(0.0) as u32).min(OCT_STEPS)
}

/// The octahedral code of the normal −g/|g| of gradient `g`, or [`UNSHADED`] when
/// |g|² < `g_min2` or `g` is not finite.
#[inline(always)]
pub fn encode_normal(g: [f32; 3], g_min2: f32) -> u32 {
    let m2 = g[0] * g[0] + g[1] * g[1] + g[2] * g[2];
    if !(m2 >= g_min2) || !(m2 > 0.0) || !(m2 < f32::INFINITY) {
        return UNSHADED;
    }
    let n = [-g[0], -g[1], -g[2]];
    let l1 = n[0].abs() + n[1].abs() + n[2].abs();
    let (mut u, mut v) = (n[0] / l1, n[1] / l1);
    if n[2] < 0.0 {
        let (au, av) = (u.abs(), v.abs());
        u = (1.0 - av) * sign(u);
        v = (1.0 - au) * sign(v);
    }
    quantise(u) | quantise(v) << 10
}

/// The unit normal of a code, `None` for [`UNSHADED`].
#[inline(always)]
pub fn decode_normal(code: u32) -> Option<[f32; 3]> {
    let (qu, qv) = (code & 0x3ff, (code >> 10) & 0x3ff);
    if qu > OCT_STEPS || qv > OCT_STEPS {
        return None;
    }
    let (mut u, mut v) = ((qu as f32 - HALF) / HALF, (qv as f32 - HALF) / HALF);
    let z = 1.0 - u.abs() - v.abs();
    if z < 0.0 {
        let (au, av) = (u.abs(), v.abs());
        u = (1.0 - av) * sign(u);
        v = (1.0 - au) * sign(v);
    }
    let r = 1.0 / crate::sqrt(u * u + v * v + z * z);
    Some([u * r, v * r, z * r])
}

/// The 32 bits a shaded particle carries into its key: the colour scalar's table index (12
/// bits, [`Table::nearest`]) above its normal code.
#[inline(always)]
pub fn word(index: u32, code: u32) -> u32 {
    (index << NORMAL_BITS) | (code & UNSHADED)
}

/// (table index, normal code) of a carried word.
#[inline(always)]
pub fn unword(w: u32) -> (u32, u32) {
    (w >> NORMAL_BITS, w & UNSHADED)
}

/// What a shaded particle needs besides its cell's gradient: where its colour scalar falls in
/// the colour table, and the gradient floor.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Normals {
    /// The colour table's indexing.
    pub table: Table,
    /// |∇s|² below which a particle is drawn unshaded.
    pub g_min2: f32,
}

impl Normals {
    /// The word of a particle with colour scalar `c` and gradient `g`, as f32 bits (what the
    /// key's low half holds; never computed with).
    #[inline(always)]
    pub fn carried(&self, c: f32, g: [f32; 3]) -> f32 {
        f32::from_bits(word(self.table.nearest(c), encode_normal(g, self.g_min2)))
    }
}

/// Blinn–Phong coefficients (vtkVolumeProperty's names).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Lighting {
    /// Ambient coefficient.
    pub ambient: f32,
    /// Diffuse coefficient.
    pub diffuse: f32,
    /// Specular coefficient (white).
    pub specular: f32,
    /// Specular exponent.
    pub specular_power: f32,
    /// |n·l| and |n·h| instead of the clamped products.
    pub two_sided: bool,
}

/// The two factors of the lighting at normal `n`: (ambient + diffuse·(n·l)⁺, specular·(n·h)⁺^p),
/// so the lit colour is `c·first + second`.
#[inline(always)]
pub fn factors(n: [f32; 3], l: [f32; 3], v: [f32; 3], k: &Lighting) -> (f32, f32) {
    let dot = |a: [f32; 3], b: [f32; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let h = [l[0] + v[0], l[1] + v[1], l[2] + v[2]];
    let hh = dot(h, h);
    let nl = dot(n, l);
    let nh = if hh > 0.0 { dot(n, h) / crate::sqrt(hh) } else { 0.0 };
    let (nl, nh) = if k.two_sided {
        (nl.abs(), nh.abs())
    } else if nl > 0.0 {
        (nl, nh.max(0.0))
    } else {
        (0.0, 0.0)
    };
    let spec = if k.specular > 0.0 && nh > 0.0 { k.specular * powf(nh, k.specular_power) } else { 0.0 };
    (k.ambient + k.diffuse * nl, spec)
}

/// The lit colour `c·(ambient + diffuse·(n·l)⁺) + specular·(n·h)⁺^p` (module docs).
#[inline(always)]
pub fn shade(c: [f32; 3], n: [f32; 3], l: [f32; 3], v: [f32; 3], k: &Lighting) -> [f32; 3] {
    let (d, s) = factors(n, l, v, k);
    [c[0] * d + s, c[1] * d + s, c[2] * d + s]
}

#[inline(always)]
fn powf(x: f32, p: f32) -> f32 {
    #[cfg(feature = "std")]
    {
        x.powf(p)
    }
    #[cfg(not(feature = "std"))]
    {
        libm::powf(x, p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normals_round_trip_within_a_quarter_degree() {
        let mut worst = 0.0f64;
        for i in 0..20000u32 {
            let r = crate::hash::pcg4d([i, 1, 2, 3]);
            let g = [0, 1, 2].map(|k| crate::hash::unit(r[k]) * 2.0 - 1.0);
            let code = encode_normal(g, 0.0);
            if g == [0.0; 3] {
                continue;
            }
            let n = decode_normal(code).expect("a normal");
            let m = (g[0] * g[0] + g[1] * g[1] + g[2] * g[2]).sqrt();
            let cos = -(n[0] * g[0] + n[1] * g[1] + n[2] * g[2]) / m;
            worst = worst.max((cos.min(1.0) as f64).acos().to_degrees());
            assert!(((n[0] * n[0] + n[1] * n[1] + n[2] * n[2]) - 1.0).abs() < 1e-6);
        }
        assert!(worst < 0.25, "worst {worst}°");
        // The axes exactly.
        for (g, n) in [
            ([0.0, 0.0, -1.0], [0.0, 0.0, 1.0]),
            ([0.0, 0.0, 2.0], [0.0, 0.0, -1.0]),
            ([-3.0, 0.0, 0.0], [1.0, 0.0, 0.0]),
        ] {
            assert_eq!(decode_normal(encode_normal(g, 0.0)), Some(n));
        }
    }

    #[test]
    fn small_or_broken_gradients_are_unshaded() {
        assert_eq!(encode_normal([1e-3, 0.0, 0.0], 1e-4), UNSHADED);
        assert_ne!(encode_normal([1e-1, 0.0, 0.0], 1e-4), UNSHADED);
        assert_eq!(encode_normal([0.0; 3], 0.0), UNSHADED);
        assert_eq!(encode_normal([f32::NAN, 1.0, 0.0], 0.0), UNSHADED);
        assert_eq!(encode_normal([f32::INFINITY, 1.0, 0.0], 0.0), UNSHADED);
        assert_eq!(decode_normal(UNSHADED), None);
        assert_eq!(unword(word(4095, 12345)), (4095, 12345));
        assert_eq!(unword(word(7, UNSHADED)), (7, UNSHADED));
    }

    #[test]
    fn blinn_phong_by_hand() {
        let k = Lighting { ambient: 0.1, diffuse: 0.7, specular: 0.2, specular_power: 10.0, two_sided: false };
        let n = [0.0, 0.0, 1.0];
        let l = [0.6, 0.0, 0.8];
        let v = [0.0, 0.0, 1.0];
        let h = [0.6f64, 0.0, 1.8];
        let nh = 1.8 / (h[0] * h[0] + h[2] * h[2]).sqrt();
        let c = shade([0.5, 0.25, 1.0], n, l, v, &k);
        let d = 0.1 + 0.7 * 0.8;
        let s = 0.2 * nh.powf(10.0);
        for (got, base) in c.iter().zip([0.5, 0.25, 1.0]) {
            assert!((*got as f64 - (base * d + s)).abs() < 1e-6);
        }
        // Lit from behind: ambient only one-sided, mirrored two-sided.
        let back = [0.0, 0.0, -1.0];
        assert_eq!(factors(back, l, v, &k), (0.1, 0.0));
        let two = Lighting { two_sided: true, ..k };
        let (d2, s2) = factors(back, l, v, &two);
        assert!((d2 as f64 - d).abs() < 1e-6 && (s2 as f64 - s).abs() < 1e-6);
    }
}

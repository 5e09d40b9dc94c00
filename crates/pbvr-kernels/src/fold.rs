//! Particle position and value (paper §3.1, Eq. 2): Rocchini & Cignoni's cube
//! folding maps three uniforms in the unit cube to barycentric weights uniform
//! in the tetrahedron; at those weights the scalar is interpolated linearly and
//! the cell's four homogeneous subpixel coordinates (X·w, Y·w, z, w) are
//! interpolated too (exact for perspective, since the map is affine in the world).

/// Rocchini & Cignoni (2000) cube folding: three uniforms in the unit cube to barycentric
/// weights (of vertices 1, 2, 3; vertex 0 gets the rest) uniform in the tetrahedron.
///
/// Written with selects rather than branches (every case is computed, one is kept): the same
/// arithmetic as the two-branch form, so the same bits, and no unpredictable branch, so a run
/// of candidates vectorises ([`crate::particle::candidates_unless`]).
#[inline(always)]
pub fn fold(s: f32, t: f32, u: f32) -> [f32; 3] {
    // Fold across the plane s + t = 1.
    let c1 = s + t > 1.0;
    let (s, t) = (if c1 { 1.0 - s } else { s }, if c1 { 1.0 - t } else { t });
    // Then across t + u = 1, or else across s + t + u = 1.
    let c2 = t + u > 1.0;
    let c3 = s + t + u > 1.0;
    let across_tu = [s, 1.0 - u, 1.0 - s - t];
    let across_stu = [1.0 - t - u, t, s + t + u - 1.0];
    if c2 {
        across_tu
    } else if c3 {
        across_stu
    } else {
        [s, t, u]
    }
}

/// One cell's constants: vertex 0's value and the differences to vertices 1..3, for a value
/// interpolated at barycentric weights (`v0 + b0·d0 + b1·d1 + b2·d2`, left to right).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Linear<T> {
    /// Value at vertex 0.
    pub v0: T,
    /// Value at vertex k+1 minus value at vertex 0.
    pub d: [T; 3],
}

impl Linear<f32> {
    /// From the values at the four vertices.
    #[inline(always)]
    pub fn new(v: [f32; 4]) -> Linear<f32> {
        Linear { v0: v[0], d: [v[1] - v[0], v[2] - v[0], v[3] - v[0]] }
    }

    /// The value at barycentric weights `b` (of vertices 1..3).
    #[inline(always)]
    pub fn at(&self, b: [f32; 3]) -> f32 {
        self.v0 + b[0] * self.d[0] + b[1] * self.d[1] + b[2] * self.d[2]
    }
}

impl Linear<[f32; 4]> {
    /// From the homogeneous coordinates of the four vertices.
    #[inline(always)]
    pub fn new(h: [[f32; 4]; 4]) -> Linear<[f32; 4]> {
        let sub = |a: [f32; 4], b: [f32; 4]| [a[0] - b[0], a[1] - b[1], a[2] - b[2], a[3] - b[3]];
        Linear { v0: h[0], d: [sub(h[1], h[0]), sub(h[2], h[0]), sub(h[3], h[0])] }
    }

    /// (X·w, Y·w, z, w) at barycentric weights `b`, each component as [`Linear::<f32>::at`].
    #[inline(always)]
    pub fn at(&self, b: [f32; 3]) -> [f32; 4] {
        let c = |k: usize| self.v0[k] + self.d[0][k] * b[0] + self.d[1][k] * b[1] + self.d[2][k] * b[2];
        [c(0), c(1), c(2), c(3)]
    }
}

impl Linear<[f32; 3]> {
    /// From three-component values (a gradient) at the four vertices.
    #[inline(always)]
    pub fn new(g: [[f32; 3]; 4]) -> Linear<[f32; 3]> {
        let sub = |a: [f32; 3], b: [f32; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
        Linear { v0: g[0], d: [sub(g[1], g[0]), sub(g[2], g[0]), sub(g[3], g[0])] }
    }

    /// The value at barycentric weights `b`, each component as [`Linear::<f32>::at`].
    #[inline(always)]
    pub fn at(&self, b: [f32; 3]) -> [f32; 3] {
        let c = |k: usize| self.v0[k] + b[0] * self.d[0][k] + b[1] * self.d[1][k] + b[2] * self.d[2][k];
        [c(0), c(1), c(2)]
    }
}

/// Subpixel coordinates (X, Y) of homogeneous `h` (the perspective divide as one reciprocal).
#[inline(always)]
pub fn subpixel(h: [f32; 4]) -> (f32, f32) {
    let inv_w = 1.0 / h[3];
    (h[0] * inv_w, h[1] * inv_w)
}

/// Row-major index of the subpixel holding (x, y) in a `width` × `height` grid, `None` off it.
#[inline(always)]
pub fn subpixel_index(x: f32, y: f32, width: u32, height: u32) -> Option<u32> {
    if x >= 0.0 && x < width as f32 && y >= 0.0 && y < height as f32 {
        Some((y as u32) * width + x as u32)
    } else {
        None
    }
}

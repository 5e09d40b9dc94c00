// particle.rs in WGSL: the whole per-candidate rule, for the shaders that
// define `weight_eval(s)` and `vertex(i)` and bind `offsets` (splat.wgsl, probe.wgsl).

// count.rs: locate — the last i < n with offsets[i] <= j (offsets[0] = 0 <= j): the cell of
// candidate j, by binary search over the including shader's `offsets`.
fn locate(j: u32, n: u32) -> u32 {
    var lo = 0u;
    var hi = n;
    while (lo < hi) {
        let mid = (lo + hi) / 2u;
        if (offsets[mid] <= j) {
            lo = mid + 1u;
        } else {
            hi = mid;
        }
    }
    return lo - 1u;
}

// particle.rs: FrameConsts (density 0 paper, 1 physical orthographic, 2 physical perspective).
struct Frame {
    seed: u32,
    ensemble: u32,
    width: u32,
    height: u32,
    z_near: f32,
    density: u32,
    cx: f32,
    cy: f32,
    c: f32,
}

// particle.rs: Outcome (kind 0 rejected, 1 off-screen, 2 drawn).
struct Outcome {
    kind: u32,
    index: u32,
    depth: f32,
    scalar: f32,
}

// particle.rs: candidate. Candidate j of `cell` (scalars `sv` at its four vertices,
// acceptance factor k, point indices t; with `colored`, the colour field `cv` at its vertices,
// which a drawn particle carries instead of the scalar: CellConsts::color). The including
// shader defines `weight_eval(s)` (the weight table) and `vertex(i)` (a point's homogeneous
// subpixel coordinates); positions are read only for accepted candidates.
fn candidate(f: Frame, cell: u32, sv: vec4<f32>, colored: bool, cv: vec4<f32>, k: f32, t: vec4<u32>, j: u32) -> Outcome {
    let r = particle_words(f.seed, cell, f.ensemble, j);
    let b = fold(unit(r.x), unit(r.y), unit(r.z));
    let s = linear_at(sv.x, vec3<f32>(sv.y - sv.x, sv.z - sv.x, sv.w - sv.x), b);
    let w = weight_eval(s);
    let u = unit(r.w);
    if (f.density != 2u && !(u < w * k)) {
        return Outcome(0u, 0u, 0.0, 0.0);
    }
    let h0 = vertex(t.x);
    let h = position_at(h0, vertex(t.y) - h0, vertex(t.z) - h0, vertex(t.w) - h0, b);
    let z = h.z;
    if (!(z >= f.z_near)) {
        return Outcome(0u, 0u, 0.0, 0.0);
    }
    let inv_w = 1.0 / h.w;
    let x = h.x * inv_w;
    let y = h.y * inv_w;
    if (f.density == 2u && !(u < perspective_ratio(w, k, x, y, z, f.cx, f.cy, f.c))) {
        return Outcome(0u, 0u, 0.0, 0.0);
    }
    // fold.rs: subpixel_index.
    if (x >= 0.0 && x < f32(f.width) && y >= 0.0 && y < f32(f.height)) {
        var carried = s;
        if (colored) {
            carried = linear_at(cv.x, vec3<f32>(cv.y - cv.x, cv.z - cv.x, cv.w - cv.x), b);
        }
        return Outcome(2u, u32(y) * f.width + u32(x), z, carried);
    }
    return Outcome(1u, 0u, 0.0, 0.0);
}

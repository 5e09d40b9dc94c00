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

// shade.rs: Normals — the colour table's indexing and the gradient floor (shaded: 1).
struct Normals {
    shaded: u32,
    c_lo: f32,
    c_scale: f32,
    g_min2: f32,
}

// A cell's gradient at its four vertices, component by component.
struct Grad {
    x: vec4<f32>,
    y: vec4<f32>,
    z: vec4<f32>,
}

// particle.rs: Outcome (kind 0 rejected, 1 off-screen, 2 drawn); `word` is what a drawn
// particle carries as bits: the scalar's, or with shading its colour index and normal code.
struct Outcome {
    kind: u32,
    index: u32,
    depth: f32,
    scalar: f32,
    word: u32,
}

fn lin4(v: vec4<f32>, b: vec3<f32>) -> f32 {
    return linear_at(v.x, vec3<f32>(v.y - v.x, v.z - v.x, v.w - v.x), b);
}

// particle.rs: candidate. Candidate j of `cell` (scalars `sv` at its four vertices,
// acceptance factor k, point indices t; with `colored`, the colour field `cv` at its vertices,
// which a drawn particle carries instead of the scalar: CellConsts::color; shaded, the word of
// its colour value and its gradient `g`: CellConsts::carried). The including
// shader defines `weight_eval(s)` (the weight table) and `vertex(i)` (a point's homogeneous
// subpixel coordinates); positions are read only for accepted candidates.
fn candidate(f: Frame, cell: u32, sv: vec4<f32>, colored: bool, cv: vec4<f32>, nm: Normals, g: Grad, k: f32,
             t: vec4<u32>, j: u32) -> Outcome {
    let r = particle_words(f.seed, cell, f.ensemble, j);
    let b = fold(unit(r.x), unit(r.y), unit(r.z));
    let s = linear_at(sv.x, vec3<f32>(sv.y - sv.x, sv.z - sv.x, sv.w - sv.x), b);
    let w = weight_eval(s);
    let u = unit(r.w);
    if (f.density != 2u && !(u < w * k)) {
        return Outcome(0u, 0u, 0.0, 0.0, 0u);
    }
    let h0 = vertex(t.x);
    let h = position_at(h0, vertex(t.y) - h0, vertex(t.z) - h0, vertex(t.w) - h0, b);
    let z = h.z;
    if (!(z >= f.z_near)) {
        return Outcome(0u, 0u, 0.0, 0.0, 0u);
    }
    let inv_w = 1.0 / h.w;
    let x = h.x * inv_w;
    let y = h.y * inv_w;
    if (f.density == 2u && !(u < perspective_ratio(w, k, x, y, z, f.cx, f.cy, f.c))) {
        return Outcome(0u, 0u, 0.0, 0.0, 0u);
    }
    // fold.rs: subpixel_index.
    if (x >= 0.0 && x < f32(f.width) && y >= 0.0 && y < f32(f.height)) {
        var carried = s;
        if (colored) {
            carried = lin4(cv, b);
        }
        var word = bitcast<u32>(carried);
        if (nm.shaded == 1u) {
            let gb = vec3<f32>(lin4(g.x, b), lin4(g.y, b), lin4(g.z, b));
            word = (table_nearest(nm.c_lo, nm.c_scale, carried) << NORMAL_BITS) | encode_normal(gb, nm.g_min2);
        }
        return Outcome(2u, u32(y) * f.width + u32(x), z, carried, word);
    }
    return Outcome(1u, 0u, 0.0, 0.0, 0u);
}

// prepare/mod.rs and prepare/clip.rs in f32 (the CPU plans in f64): a tetrahedron's place
// against the view frustum, its physical density bound, and the split decision, for the
// plan pass (whole cells) and the split pass (their pieces). Homogeneous vertices are
// (X*w, Y*w, z, w) with X, Y in subpixels and z the view depth.

// clip.rs: MIN_SPLIT, LAZY_SIDES, LAZY_DEPTH, DEPTH_RATIO, MAX_DEPTH.
const MIN_SPLIT: f32 = 64.0;
const LAZY_SIDES: f32 = 1024.0;
const LAZY_DEPTH: f32 = 1.0;
const DEPTH_RATIO: f32 = 1.5;
const MAX_DEPTH: u32 = 30u;

const SIDE_INSIDE: u32 = 0u;
const SIDE_OUTSIDE: u32 = 1u;
const SIDE_STRADDLES: u32 = 2u;

const SPLIT_WHOLE: u32 = 0u;
const SPLIT_DROP: u32 = 1u;
const SPLIT_SPLIT: u32 = 2u;

struct Tet4 {
    v: array<vec4<f32>, 4>,
}

// A plane of the frustum at a vertex (clip.rs: classify's plane functions).
fn plane(k: u32, v: vec4<f32>) -> f32 {
    switch (k) {
        case 0u: { return v.z - fp.z_near; }
        case 1u: { return v.x; }
        case 2u: { return f32(fp.width) * v.w - v.x; }
        case 3u: { return v.y; }
        default: { return f32(fp.height) * v.w - v.y; }
    }
}

// clip.rs: classify.
fn classify(h: Tet4) -> u32 {
    var straddles = false;
    for (var k = 0u; k < 5u; k++) {
        var all_out = true;
        for (var i = 0u; i < 4u; i++) {
            let x = plane(k, h.v[i]);
            all_out = all_out && x <= 0.0;
            straddles = straddles || x < 0.0;
        }
        if (all_out) {
            return SIDE_OUTSIDE;
        }
    }
    if (straddles) {
        return SIDE_STRADDLES;
    }
    return SIDE_INSIDE;
}

fn z_min(h: Tet4) -> f32 {
    return min(min(h.v[0].z, h.v[1].z), min(h.v[2].z, h.v[3].z));
}

fn z_max(h: Tet4) -> f32 {
    return max(max(h.v[0].z, h.v[1].z), max(h.v[2].z, h.v[3].z));
}

// mod.rs: ScreenRect::of(h, z_near).area(), or -1 when a vertex is nearer than z_near.
fn rect_area(h: Tet4) -> f32 {
    var x0 = bitcast<f32>(0x7f7fffffu);
    var y0 = bitcast<f32>(0x7f7fffffu);
    var x1 = -bitcast<f32>(0x7f7fffffu);
    var y1 = -bitcast<f32>(0x7f7fffffu);
    for (var i = 0u; i < 4u; i++) {
        let v = h.v[i];
        if (!(v.z >= fp.z_near && v.w > 0.0)) {
            return -1.0;
        }
        let x = v.x / v.w;
        let y = v.y / v.w;
        x0 = min(x0, x);
        x1 = max(x1, x);
        y0 = min(y0, y);
        y1 = max(y1, y);
    }
    return max((x1 - x0) * (y1 - y0), 1.0);
}

// clip.rs: lazy_sides.
fn lazy_sides(h: Tet4, e: f32) -> bool {
    if (e <= LAZY_SIDES || z_min(h) < fp.z_near) {
        return false;
    }
    let a = rect_area(h);
    return a > 0.0 && e > LAZY_DEPTH * a;
}

// clip.rs: decide (the caller checks e > MIN_SPLIT first).
fn decide(h: Tet4, e: f32) -> u32 {
    let side = classify(h);
    if (side == SIDE_OUTSIDE) {
        return SPLIT_DROP;
    }
    if (side == SIDE_STRADDLES && !lazy_sides(h, e)) {
        return SPLIT_SPLIT;
    }
    if (z_max(h) / z_min(h) > DEPTH_RATIO) {
        return SPLIT_SPLIT;
    }
    return SPLIT_WHOLE;
}

// mod.rs: physical_bound -> (expected candidates, acceptance factor).
fn physical_bound(tau: f32, volume: f32, h: Tet4, clipped: bool) -> vec2<f32> {
    if (fp.density == 1u) {
        return vec2<f32>(volume * tau / fp.ortho_s2, 1.0 / tau);
    }
    let z0 = max(z_min(h), fp.z_near);
    var g = fp.g_corner;
    if (!clipped) {
        var gm = 1.0;
        for (var i = 0u; i < 4u; i++) {
            let u = (h.v[i].x / h.v[i].w - fp.cx) * fp.c;
            let v = (h.v[i].y / h.v[i].w - fp.cy) * fp.c;
            gm = max(gm, sqrt(1.0 + u * u + v * v));
        }
        g = min(gm, fp.g_corner);
    }
    let rho = tau * g / (fp.c * fp.c * z0 * z0);
    return vec2<f32>(volume * rho, z0 * z0 / (tau * g));
}

// count.rs: Expected::of_f32 -> (floor, frac).
fn expected_of(e: f32) -> vec2<u32> {
    let fl = u32(e);
    let f = (e - f32(fl)) * 4294967296.0;
    var frac = 0xffffffffu;
    if (f < 4294967295.0) {
        frac = u32(f);
    }
    return vec2<u32>(fl, frac);
}

// Whether e fits one cell's counter stream (mod.rs: fits_cell_stream).
fn fits_stream(e: f32) -> bool {
    return e < 4294967294.0;
}

// pbvr-kernels in WGSL: line-by-line ports of crates/pbvr-kernels/src/*.rs
// (hash, unit, count, fold, accept, table, keys, zeta; locate, which reads the
// offsets binding, is in candidate.wgsl). Every pass shader is this file
// followed by the pass's own WGSL. Integer rules are
// exact; f32 expressions keep the Rust order, but the shader compiler may fuse
// a multiply and an add (FMA) and WGSL's sqrt and division need not be
// correctly rounded (docs/gpu.md).

// hash.rs: CELL_STREAM.
const CELL_STREAM: u32 = 0xffffffffu;
// lut.rs: TABLE_SIZE.
const TABLE_SIZE: u32 = 4096u;
// key.rs: SCALAR_BITS, DEPTH_MAX_Q.
const SCALAR_BITS: u32 = 12u;
const DEPTH_MAX_Q: u32 = 1048574u;

// hash.rs: pcg4d (Jarzynski & Olano 2020).
fn pcg4d(v_in: vec4<u32>) -> vec4<u32> {
    var v = v_in * 1664525u + 1013904223u;
    v.x += v.y * v.w;
    v.y += v.z * v.x;
    v.z += v.x * v.y;
    v.w += v.y * v.z;
    v ^= v >> vec4<u32>(16u);
    v.x += v.y * v.w;
    v.y += v.z * v.x;
    v.z += v.x * v.y;
    v.w += v.y * v.z;
    return v;
}

// hash.rs: particle_words.
fn particle_words(seed: u32, cell: u32, ensemble: u32, index: u32) -> vec4<u32> {
    return pcg4d(vec4<u32>(index, cell, ensemble, seed));
}

// hash.rs: piece_stream (a piece's ensemble word: ensemble + piece * 0x9E3779B9, wrapping).
fn piece_stream(ensemble: u32, piece: u32) -> u32 {
    return ensemble + piece * 0x9E3779B9u;
}

// hash.rs: unit (top 24 bits times 2^-24, exact).
fn unit(x: u32) -> f32 {
    return f32(x >> 8u) * (1.0 / 16777216.0);
}

// count.rs: cell_count (floor + (hash word < frac)).
fn cell_count(floor_: u32, frac: u32, seed: u32, cell: u32, ensemble: u32) -> u32 {
    let r = particle_words(seed, cell, ensemble, CELL_STREAM).x;
    return floor_ + select(0u, 1u, r < frac);
}

// fold.rs: Rocchini & Cignoni cube folding.
fn fold(s_in: f32, t_in: f32, u_in: f32) -> vec3<f32> {
    var s = s_in;
    var t = t_in;
    var u = u_in;
    if (s + t > 1.0) {
        s = 1.0 - s;
        t = 1.0 - t;
    }
    if (t + u > 1.0) {
        let tmp = u;
        u = 1.0 - s - t;
        t = 1.0 - tmp;
    } else if (s + t + u > 1.0) {
        let tmp = u;
        u = s + t + u - 1.0;
        s = 1.0 - t - tmp;
    }
    return vec3<f32>(s, t, u);
}

// fold.rs: Linear<f32>::at (v0 + b0·d0 + b1·d1 + b2·d2, left to right).
fn linear_at(v0: f32, d: vec3<f32>, b: vec3<f32>) -> f32 {
    return v0 + b.x * d.x + b.y * d.y + b.z * d.z;
}

// fold.rs: Linear<[f32; 4]>::at.
fn position_at(h0: vec4<f32>, e0: vec4<f32>, e1: vec4<f32>, e2: vec4<f32>, b: vec3<f32>) -> vec4<f32> {
    return h0 + e0 * b.x + e1 * b.y + e2 * b.z;
}

// accept.rs: perspective_ratio.
fn perspective_ratio(weight: f32, k: f32, x: f32, y: f32, z: f32, cx: f32, cy: f32, c: f32) -> f32 {
    let du = (x - cx) * c;
    let dv = (y - cy) * c;
    return weight * k * sqrt(1.0 + du * du + dv * dv) / (z * z);
}

// lut.rs: Table::coord -> (index, fraction); NaN and scalars below lo give (0, 0)
// (Rust's f32::max/min ignore NaN; WGSL's are undefined on NaN, hence the tests).
struct Coord {
    i: u32,
    f: f32,
}

fn table_coord(lo: f32, scale: f32, s: f32) -> Coord {
    let last = f32(TABLE_SIZE - 1u);
    var t = (s - lo) * scale;
    if (!(t >= 0.0)) {
        t = 0.0;
    }
    if (t > last) {
        t = last;
    }
    let i = min(u32(t), TABLE_SIZE - 2u);
    return Coord(i, t - f32(i));
}

// lut.rs: Table::nearest.
fn table_nearest(lo: f32, scale: f32, s: f32) -> u32 {
    let c = table_coord(lo, scale, s);
    return c.i + select(0u, 1u, c.f >= 0.5);
}

// key.rs: DepthRange::quantise.
fn quantise(z_lo: f32, scale: f32, z: f32) -> u32 {
    var t = (z - z_lo) * scale;
    if (!(t >= 0.0)) {
        t = 0.0;
    }
    if (t > f32(DEPTH_MAX_Q)) {
        t = f32(DEPTH_MAX_Q);
    }
    return u32(t);
}

// key.rs: DepthRange::depth (the centre of step q).
fn step_depth(z_lo: f32, scale: f32, q: u32) -> f32 {
    return z_lo + (f32(q) + 0.5) / scale;
}

// key.rs: pack32.
fn pack32(depth_q: u32, scalar_index: u32) -> u32 {
    return (depth_q << SCALAR_BITS) | (scalar_index & ((1u << SCALAR_BITS) - 1u));
}

// resolve.rs: zeta_blend.
fn zeta_blend(c: vec3<f32>, z: f32, z_min: f32, z_max: f32, background: vec3<f32>) -> vec3<f32> {
    if (z_max > z_min) {
        let zeta = (z_max - z) / (z_max - z_min);
        return vec3<f32>(
            zeta * c.x + (1.0 - zeta) * background.x,
            zeta * c.y + (1.0 - zeta) * background.y,
            zeta * c.z + (1.0 - zeta) * background.z,
        );
    }
    return c;
}

// shade.rs: the normal code and the lighting.
const NORMAL_BITS: u32 = 20u;
const OCT_STEPS: u32 = 1022u;
const OCT_HALF: f32 = 511.0;
const UNSHADED: u32 = 0xfffffu;

fn oct_sign(x: f32) -> f32 {
    return select(-1.0, 1.0, x >= 0.0);
}

fn oct_quantise(t: f32) -> u32 {
    let q = t * OCT_HALF + OCT_HALF + 0.5;
    return min(u32(max(q, 0.0)), OCT_STEPS);
}

// shade.rs: encode_normal (UNSHADED below the floor, for zero or non-finite gradients).
fn encode_normal(g: vec3<f32>, g_min2: f32) -> u32 {
    let m2 = g.x * g.x + g.y * g.y + g.z * g.z;
    if (!(m2 >= g_min2) || !(m2 > 0.0) || !(m2 <= bitcast<f32>(0x7f7fffffu))) {
        return UNSHADED;
    }
    let n = -g;
    let l1 = abs(n.x) + abs(n.y) + abs(n.z);
    var u = n.x / l1;
    var v = n.y / l1;
    if (n.z < 0.0) {
        let au = abs(u);
        let av = abs(v);
        u = (1.0 - av) * oct_sign(u);
        v = (1.0 - au) * oct_sign(v);
    }
    return oct_quantise(u) | (oct_quantise(v) << 10u);
}

// shade.rs: decode_normal; w = 0 for UNSHADED.
fn decode_normal(code: u32) -> vec4<f32> {
    let qu = code & 0x3ffu;
    let qv = (code >> 10u) & 0x3ffu;
    if (qu > OCT_STEPS || qv > OCT_STEPS) {
        return vec4<f32>(0.0);
    }
    var u = (f32(qu) - OCT_HALF) / OCT_HALF;
    var v = (f32(qv) - OCT_HALF) / OCT_HALF;
    let z = 1.0 - abs(u) - abs(v);
    if (z < 0.0) {
        let au = abs(u);
        let av = abs(v);
        u = (1.0 - av) * oct_sign(u);
        v = (1.0 - au) * oct_sign(v);
    }
    let r = 1.0 / sqrt(u * u + v * v + z * z);
    return vec4<f32>(u * r, v * r, z * r, 1.0);
}

// shade.rs: factors — (ambient + diffuse (n.l)+, specular (n.h)+^p); k = (ambient, diffuse,
// specular, power).
fn shade_factors(n: vec3<f32>, l: vec3<f32>, v: vec3<f32>, k: vec4<f32>, two_sided: bool) -> vec2<f32> {
    let h = l + v;
    let hh = dot(h, h);
    let nl0 = dot(n, l);
    var nh = 0.0;
    if (hh > 0.0) {
        nh = dot(n, h) / sqrt(hh);
    }
    var nl = 0.0;
    if (two_sided) {
        nl = abs(nl0);
        nh = abs(nh);
    } else if (nl0 > 0.0) {
        nl = nl0;
        nh = max(nh, 0.0);
    } else {
        nh = 0.0;
    }
    var spec = 0.0;
    if (k.z > 0.0 && nh > 0.0) {
        spec = k.z * pow(nh, k.w);
    }
    return vec2<f32>(k.x + k.y * nl, spec);
}

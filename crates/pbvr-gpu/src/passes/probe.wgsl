// The kernel probe: runs one rule of kernels.wgsl per case on given inputs, for
// the golden test (crates/pbvr-kernels/golden/vectors.json). A case is IN words
// in, OUT words out; `op` picks the rule.

struct ProbeParams {
    op: u32,
    n: u32,
    t_lo: f32,
    t_scale: f32,
    z_lo: f32,
    z_scale: f32,
    n_offsets: u32,
    pad: u32,
}

const IN: u32 = 32u;
const OUT: u32 = 8u;

@group(0) @binding(0) var<uniform> pp: ProbeParams;
@group(0) @binding(1) var<storage, read> inp: array<u32>;
@group(0) @binding(2) var<storage, read_write> outp: array<u32>;
@group(0) @binding(3) var<storage, read> table_values: array<f32>;
@group(0) @binding(4) var<storage, read> offsets: array<u32>;

var<private> g_base: u32;

fn word(k: u32) -> u32 {
    return inp[g_base + k];
}

fn num(k: u32) -> f32 {
    return bitcast<f32>(inp[g_base + k]);
}

fn weight_eval(s: f32) -> f32 {
    let co = table_coord(pp.t_lo, pp.t_scale, s);
    let a = table_values[co.i];
    let b = table_values[co.i + 1u];
    return a + co.f * (b - a);
}

// Candidate cases carry the cell's four homogeneous vertices at words 16..32.
fn vertex(i: u32) -> vec4<f32> {
    let o = 16u + 4u * i;
    return vec4<f32>(num(o), num(o + 1u), num(o + 2u), num(o + 3u));
}

@compute @workgroup_size(64)
fn probe_main(@builtin(global_invocation_id) g: vec3<u32>) {
    let c = g.x;
    if (c >= pp.n) {
        return;
    }
    g_base = c * IN;
    let o = c * OUT;
    switch pp.op {
        case 0u: {
            let h = pcg4d(vec4<u32>(word(0u), word(1u), word(2u), word(3u)));
            outp[o] = h.x;
            outp[o + 1u] = h.y;
            outp[o + 2u] = h.z;
            outp[o + 3u] = h.w;
        }
        case 1u: {
            outp[o] = bitcast<u32>(unit(word(0u)));
        }
        case 2u: {
            let b = fold(num(0u), num(1u), num(2u));
            outp[o] = bitcast<u32>(b.x);
            outp[o + 1u] = bitcast<u32>(b.y);
            outp[o + 2u] = bitcast<u32>(b.z);
        }
        case 3u: {
            outp[o] = cell_count(word(0u), word(1u), word(2u), word(3u), word(4u));
        }
        case 4u: {
            outp[o] = locate(word(0u), pp.n_offsets - 1u);
        }
        case 5u: {
            let co = table_coord(pp.t_lo, pp.t_scale, num(0u));
            outp[o] = co.i;
            outp[o + 1u] = bitcast<u32>(co.f);
            outp[o + 2u] = bitcast<u32>(weight_eval(num(0u)));
        }
        case 6u: {
            let k = probe_pack64(num(0u), num(1u));
            outp[o] = k.x;
            outp[o + 1u] = k.y;
        }
        case 7u: {
            let q = quantise(pp.z_lo, pp.z_scale, num(0u));
            let i = table_nearest(pp.t_lo, pp.t_scale, num(1u));
            outp[o] = q;
            outp[o + 1u] = i;
            outp[o + 2u] = pack32(q, i);
        }
        case 8u: {
            let r = zeta_blend(vec3<f32>(num(0u), num(1u), num(2u)), num(3u), num(4u), num(5u),
                               vec3<f32>(num(6u), num(7u), num(8u)));
            outp[o] = bitcast<u32>(r.x);
            outp[o + 1u] = bitcast<u32>(r.y);
            outp[o + 2u] = bitcast<u32>(r.z);
        }
        case 9u: {
            let f = Frame(word(0u), word(1u), word(2u), word(3u), num(4u), word(5u), num(6u), num(7u), num(8u));
            let sv = vec4<f32>(num(10u), num(11u), num(12u), num(13u));
            let nm = Normals(0u, 0.0, 0.0, 0.0);
            let g = Grad(vec4<f32>(0.0), vec4<f32>(0.0), vec4<f32>(0.0));
            let r = candidate(f, word(9u), sv, false, sv, nm, g, num(14u), vec4<u32>(0u, 1u, 2u, 3u), word(15u));
            outp[o] = r.kind;
            outp[o + 1u] = r.index;
            outp[o + 2u] = bitcast<u32>(r.depth);
            outp[o + 3u] = bitcast<u32>(r.scalar);
        }
        case 10u: {
            let code = encode_normal(vec3<f32>(num(0u), num(1u), num(2u)), num(3u));
            let n = decode_normal(code);
            outp[o] = code;
            outp[o + 1u] = bitcast<u32>(n.x);
            outp[o + 2u] = bitcast<u32>(n.y);
            outp[o + 3u] = bitcast<u32>(n.z);
            outp[o + 4u] = u32(n.w);
        }
        default: {}
    }
}

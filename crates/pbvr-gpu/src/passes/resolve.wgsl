// Per ensemble and band: resolve (resolve.rs; pbvr-core resolve_into and, for K layers,
// resolve_layers_into), one thread per pixel of the band. One layer: the mean of its l x l
// subpixels (background where empty), each blended by zeta towards the background with
// depth enhancement. K layers: each subpixel composites its K nearest particles front to
// back at opacity beta, the K-th of K full slots taking the remainder (layer_weight), over
// the background; zeta from each subpixel's nearest. Added times norm = weight / l^2 into the
// running picture (3 f32 per pixel). The keys read are cleared for the next ensemble, except
// after the frame's last ensemble in its last band (a colour-only edit resolves them again).

@group(0) @binding(0) var<storage, read> fp: FrameParams;
@group(0) @binding(1) var<storage, read> bp: BandParams;
@group(0) @binding(2) var<storage, read> tables: array<f32>;
@group(0) @binding(3) var<storage, read_write> sub: array<u32>;
@group(0) @binding(4) var<storage, read_write> acc: array<f32>;
@group(0) @binding(5) var<storage, read_write> counters: array<atomic<u32>>;

// 1 when the keys are kept after reading (set by resolve_main from the ensemble and band;
// resolve_again keeps them always).
var<private> keep: bool;
var<private> dr: Depths;

struct Key {
    empty: bool,
    z: f32,
    color: vec3<f32>,
}

fn color_at(i: u32) -> vec3<f32> {
    let b = TABLE_SIZE + 4u * i;
    return vec3<f32>(tables[b], tables[b + 1u], tables[b + 2u]);
}

fn color_eval(s: f32) -> vec3<f32> {
    let co = table_coord(fp.c_lo, fp.c_scale, s);
    let a = color_at(co.i);
    let b = color_at(co.i + 1u);
    return vec3<f32>(a.x + co.f * (b.x - a.x), a.y + co.f * (b.y - a.y), a.z + co.f * (b.z - a.z));
}

// Slot k of the band's subpixel (x, y) (band-relative row y). Shaded (fp.grad_off != 0), the
// colour is the table's entry at the particle's index lit by its normal (frame.wgsl: lit).
fn key_at(x: u32, y: u32, k: u32) -> Key {
    let i = (y * fp.width + x) * fp.layers + k;
    let shaded = SHADED && fp.grad_off != 0u;
    if (fp.key32 == 0u) {
        let lo = sub[2u * i];
        let hi = sub[2u * i + 1u];
        if (lo == 0u && hi == 0u) {
            return Key(true, 0.0, vec3<f32>(0.0));
        }
        let z = bitcast<f32>(~hi);
        if (shaded) {
            let w = ~lo;
            return Key(false, z, lit(color_at(w >> NORMAL_BITS), w & UNSHADED, x, y + bp.y0));
        }
        return Key(false, z, color_eval(bitcast<f32>(~lo)));
    }
    let v = sub[i];
    if (v == 0u) {
        return Key(true, 0.0, vec3<f32>(0.0));
    }
    let key = ~v;
    let q = key >> SCALAR_BITS;
    let idx = key & ((1u << SCALAR_BITS) - 1u);
    var c = color_at(idx);
    if (shaded) {
        // splat_key32.wgsl: the normal's two coordinates after the band's keys.
        let n = (bp.y1 - bp.y0) * fp.width;
        let u = (~sub[n + 2u * i]) & 0x3ffu;
        let w = (~sub[n + 2u * i + 1u]) & 0x3ffu;
        c = lit(c, u | (w << 10u), x, y + bp.y0);
    }
    return Key(false, step_depth(dr.lo, dr.scale, q), c);
}

fn clear_slots(x: u32, y: u32) {
    if (keep) {
        return;
    }
    let w = select(2u, 1u, fp.key32 == 1u);
    let i = (y * fp.width + x) * fp.layers * w;
    for (var k = 0u; k < fp.layers * w; k++) {
        sub[i + k] = 0u;
    }
    if (SHADED && fp.key32 == 1u && fp.grad_off != 0u) {
        let n = (bp.y1 - bp.y0) * fp.width;
        let j = y * fp.width + x;
        sub[n + 2u * j] = 0u;
        sub[n + 2u * j + 1u] = 0u;
    }
}

// The colour of subpixel (x, y): its nearest particle's (one layer) or the composite of its
// K slots over the background.
fn subpixel(x: u32, y: u32, bg: vec3<f32>) -> vec3<f32> {
    if (fp.layers == 1u) {
        let k = key_at(x, y, 0u);
        if (k.empty) {
            return bg;
        }
        return k.color;
    }
    var c = vec3<f32>(0.0);
    var t = 1.0;
    var n = 0u;
    for (var k = 0u; k < fp.layers; k++) {
        let key = key_at(x, y, k);
        if (key.empty) {
            break;
        }
        n += 1u;
        var w = t * fp.beta;
        if (n == fp.layers) {
            w = t;
        }
        c = vec3<f32>(c.x + w * key.color.x, c.y + w * key.color.y, c.z + w * key.color.z);
        t -= w;
    }
    if (n < fp.layers) {
        c = vec3<f32>(c.x + t * bg.x, c.y + t * bg.y, c.z + t * bg.z);
    }
    return c;
}

fn resolve_pixel(n: u32) {
    if (n >= fp.pix_width * bp.rows) {
        return;
    }
    dr = depths(fp.z_near);
    let px = n % fp.pix_width;
    let py = n / fp.pix_width;
    let l = fp.level;
    var zmin = bitcast<f32>(0x7f7fffffu);
    var zmax = 0.0;
    if (fp.depth_enhancement == 1u) {
        for (var sy = 0u; sy < l; sy++) {
            for (var sx = 0u; sx < l; sx++) {
                let k = key_at(px * l + sx, py * l + sy, 0u);
                if (!k.empty) {
                    zmin = min(zmin, k.z);
                    zmax = max(zmax, k.z);
                }
            }
        }
    }
    let bg = fp.background.xyz;
    var sum = vec3<f32>(0.0);
    for (var sy = 0u; sy < l; sy++) {
        for (var sx = 0u; sx < l; sx++) {
            let x = px * l + sx;
            let y = py * l + sy;
            var c = subpixel(x, y, bg);
            if (fp.depth_enhancement == 1u) {
                let k = key_at(x, y, 0u);
                if (!k.empty) {
                    c = zeta_blend(c, k.z, zmin, zmax, bg);
                }
            }
            sum = sum + c;
            clear_slots(x, y);
        }
    }
    let o = 3u * ((bp.row0 + py) * fp.pix_width + px);
    acc[o] = acc[o] + fp.norm * sum.x;
    acc[o + 1u] = acc[o + 1u] + fp.norm * sum.y;
    acc[o + 2u] = acc[o + 2u] + fp.norm * sum.z;
}

@compute @workgroup_size(64)
fn resolve_main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nw: vec3<u32>,
                @builtin(local_invocation_index) lid: u32) {
    keep = bp.y1 == fp.height && current_ensemble() == fp.ensemble_last;
    resolve_pixel((wid.x + wid.y * nw.x) * 64u + lid);
}

// A colour-only edit: the kept keys resolved again (and kept).
@compute @workgroup_size(64)
fn resolve_again_main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nw: vec3<u32>,
                      @builtin(local_invocation_index) lid: u32) {
    keep = true;
    resolve_pixel((wid.x + wid.y * nw.x) * 64u + lid);
}

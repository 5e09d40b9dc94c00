// Per ensemble and band: generate + reject + project + splat (particle.rs: candidate), one
// thread per candidate (ITEMS per thread) over a dispatch group's entries, dispatched
// indirectly from the group's total. A workgroup's 256 * ITEMS candidates are consecutive:
// one thread finds the workgroup's first and last entries by binary search in the offsets,
// the workgroup loads the offsets of the entries between (at most 1024) into workgroup
// memory, and each candidate finds its entry there in log2(span) steps (a global search only
// when the workgroup spans more entries). Then the rule
// in its order: hash -> fold -> scalar -> (paper/orthographic) acceptance -> position ->
// near clip -> subpixel -> (perspective) acceptance -> on-screen -> key. A whole entry's
// vertices are the projected points of its cell, a piece's are in the plan buffer. The key
// store (`store`, per tier and layer count) is appended by the host; only rows of the band
// [y0, y1) are stored.

const ITEMS: u32 = 4u;
const PER_WG: u32 = 1024u;

@group(0) @binding(0) var<storage, read> fp: FrameParams;
@group(0) @binding(1) var<storage, read> gp: GroupParams;
@group(0) @binding(2) var<storage, read> bp: BandParams;
// Weight table (TABLE_SIZE f32), then the colour table (TABLE_SIZE x 4 f32).
@group(0) @binding(3) var<storage, read> tables: array<f32>;
@group(0) @binding(4) var<storage, read> offsets: array<u32>;
@group(0) @binding(5) var<storage, read> plan: array<vec4<u32>>;
@group(0) @binding(6) var<storage, read> tets: array<vec4<u32>>;
@group(0) @binding(7) var<storage, read> scal: array<f32>;
@group(0) @binding(8) var<storage, read> hpoints: array<vec4<f32>>;
@group(0) @binding(9) var<storage, read_write> counters: array<atomic<u32>>;
// binding 10: the band's subpixel keys (the tier's store).

var<workgroup> sh_off: array<u32, 1025>;
var<workgroup> sh_first: u32;
var<workgroup> sh_n: u32;
var<workgroup> sh_span: u32;
// Candidates | accepted << 11 | drawn << 22 of the workgroup (each at most 1024).
var<workgroup> wg_stats: atomic<u32>;

// lut.rs: Table::eval of the weight table (a(s) in paper mode, tau(s) in physical mode).
fn weight_eval(s: f32) -> f32 {
    let co = table_coord(fp.w_lo, fp.w_scale, s);
    let a = tables[co.i];
    let b = tables[co.i + 1u];
    return a + co.f * (b - a);
}

// A vertex of the candidate's tetrahedron: a projected point, or (PIECE bit) a piece's
// vertex in the plan buffer.
fn vertex(i: u32) -> vec4<f32> {
    if ((i & PIECE) != 0u) {
        return bitcast<vec4<f32>>(plan[i & ~PIECE]);
    }
    return hpoints[i];
}

@compute @workgroup_size(256)
fn splat_main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nw: vec3<u32>,
              @builtin(local_invocation_index) lid: u32) {
    let base = (wid.x + wid.y * nw.x) * PER_WG;
    if (lid == 0u) {
        let n = atomicLoad(&counters[group_word(gp, G_ENTRIES)]);
        sh_n = n;
        let f = locate(base, n);
        sh_first = f;
        // The entries the workgroup's candidates span (at most PER_WG kept here).
        let end = min(base + PER_WG, offsets[n]);
        var span = 1u;
        if (end > base + 1u) {
            span = locate(end - 1u, n) - f + 1u;
        }
        sh_span = min(span, PER_WG);
        atomicStore(&wg_stats, 0u);
    }
    let n = workgroupUniformLoad(&sh_n);
    let first = workgroupUniformLoad(&sh_first);
    let span = workgroupUniformLoad(&sh_span);
    for (var k = lid; k <= span; k += 256u) {
        let at = first + k;
        var o = 0xffffffffu;
        if (at <= n) {
            o = offsets[at];
        }
        sh_off[k] = o;
    }
    workgroupBarrier();
    let total = offsets[n];
    let last = sh_off[span];
    let e = current_ensemble();
    var n_cand = 0u;
    var n_acc = 0u;
    var n_drawn = 0u;
    let band_lo = bp.y0 * fp.width;
    let band_hi = bp.y1 * fp.width;
    let geom = 2u * (gp.len + gp.cap);
    for (var it = 0u; it < ITEMS; it++) {
        let j = base + it * 256u + lid;
        if (j >= total) {
            break;
        }
        n_cand += 1u;
        var i = 0u;
        var start = 0u;
        if (j < last) {
            // The largest m with sh_off[m] <= j (sh_off[0] <= base <= j).
            var lo = 0u;
            var hi = span - 1u;
            while (lo < hi) {
                let mid = (lo + hi + 1u) / 2u;
                if (sh_off[mid] <= j) {
                    lo = mid;
                } else {
                    hi = mid - 1u;
                }
            }
            i = first + lo;
            start = sh_off[lo];
        } else {
            i = locate(j, n);
            start = offsets[i];
        }
        let a = plan[2u * i];
        var stream = e;
        if (a.w != 0u) {
            stream = piece_stream(e, a.w);
        }
        var t: vec4<u32>;
        var sv: vec4<f32>;
        var cv: vec4<f32>;
        var gr = Grad(vec4<f32>(0.0), vec4<f32>(0.0), vec4<f32>(0.0));
        // Values per point or cell (frame.wgsl: scal_stride, colored, grad_off).
        let st = fp.scal_stride;
        let go = select(0u, fp.grad_off, SHADED);
        if ((a.x & PIECE) != 0u) {
            let g = geom + PIECE_VEC4S * (a.x & ~PIECE);
            t = vec4<u32>(g, g + 1u, g + 2u, g + 3u) | vec4<u32>(PIECE);
            sv = bitcast<vec4<f32>>(plan[g + 4u]);
            if (fp.colored == 1u) {
                cv = bitcast<vec4<f32>>(plan[g + 5u]);
            }
            if (go != 0u) {
                gr = Grad(bitcast<vec4<f32>>(plan[g + 6u]), bitcast<vec4<f32>>(plan[g + 7u]),
                          bitcast<vec4<f32>>(plan[g + 8u]));
            }
        } else {
            t = tets[a.x - gp.c0];
            // (The colour values and gradients are read only where there are any.)
            if (fp.cell_scalars == 1u) {
                let c = st * (a.x - gp.c0);
                sv = vec4<f32>(scal[c]);
                if (fp.colored == 1u) {
                    cv = vec4<f32>(scal[c + 1u]);
                }
                if (go != 0u) {
                    // A cell's gradient at its 4 vertices: x, y, z of vertex 0, then vertex 1, ...
                    let q = vec4<u32>(c + go) + vec4<u32>(0u, 3u, 6u, 9u);
                    gr = Grad(vec4<f32>(scal[q.x], scal[q.y], scal[q.z], scal[q.w]),
                              vec4<f32>(scal[q.x + 1u], scal[q.y + 1u], scal[q.z + 1u], scal[q.w + 1u]),
                              vec4<f32>(scal[q.x + 2u], scal[q.y + 2u], scal[q.z + 2u], scal[q.w + 2u]));
                }
            } else {
                let q = st * t;
                sv = vec4<f32>(scal[q.x], scal[q.y], scal[q.z], scal[q.w]);
                if (fp.colored == 1u) {
                    cv = vec4<f32>(scal[q.x + 1u], scal[q.y + 1u], scal[q.z + 1u], scal[q.w + 1u]);
                }
                if (go != 0u) {
                    let r = q + vec4<u32>(go);
                    gr = Grad(vec4<f32>(scal[r.x], scal[r.y], scal[r.z], scal[r.w]),
                              vec4<f32>(scal[r.x + 1u], scal[r.y + 1u], scal[r.z + 1u], scal[r.w + 1u]),
                              vec4<f32>(scal[r.x + 2u], scal[r.y + 2u], scal[r.z + 2u], scal[r.w + 2u]));
                }
            }
        }
        let f = Frame(fp.seed, stream, fp.width, fp.height, fp.z_near, fp.density, fp.cx, fp.cy, fp.c);
        let nm = Normals(select(0u, 1u, go != 0u), fp.c_lo, fp.c_scale, fp.g_min2);
        let o = candidate(f, a.y, sv, fp.colored == 1u, cv, nm, gr, bitcast<f32>(a.z), t, j - start);
        if (o.kind == 0u) {
            continue;
        }
        n_acc += 1u;
        if (o.kind == 2u && o.index >= band_lo && o.index < band_hi) {
            n_drawn += 1u;
            store(o.index - band_lo, o.depth, o.scalar, o.word);
        }
    }
    if (bp.y0 != 0u) {
        n_cand = 0u;
        n_acc = 0u;
    }
    atomicAdd(&wg_stats, n_cand | (n_acc << 11u) | (n_drawn << 22u));
    workgroupBarrier();
    if (lid == 0u) {
        let s = atomicLoad(&wg_stats);
        add64(C_CAND, s & 0x7ffu);
        add64(C_ACC, (s >> 11u) & 0x7ffu);
        add64(C_DRAWN, s >> 22u);
    }
}

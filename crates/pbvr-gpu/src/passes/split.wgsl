// Per view, one thread per cell of the split list (clip.rs: split on the device, in f32):
// the cell is bisected at its longest edge (world length; ties to the first edge in the
// fixed order) until each piece is outside the frustum (dropped), inside it and tight
// (depth ratio at most DEPTH_RATIO), small (at most MIN_SPLIT expected candidates) or
// MAX_DEPTH bisections deep; each kept piece becomes an entry of the group after its whole
// entries, with its own bound, its homogeneous vertices and vertex scalars (the pieces'
// geometry, after the entries in the plan buffer), and its heap number, which keys its
// hash stream (kernels: piece_stream). Depth-first with an explicit stack.

@group(0) @binding(0) var<storage, read> fp: FrameParams;
@group(0) @binding(1) var<storage, read> gp: GroupParams;
@group(0) @binding(2) var<storage, read> base: array<vec2<u32>>;
@group(0) @binding(3) var<storage, read> tets: array<vec4<u32>>;
@group(0) @binding(4) var<storage, read> cellinfo: array<vec2<u32>>;
@group(0) @binding(5) var<storage, read> points: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read> scal: array<f32>;
@group(0) @binding(7) var<storage, read_write> plan: array<vec4<u32>>;
@group(0) @binding(8) var<storage, read> split_list: array<u32>;
@group(0) @binding(9) var<storage, read_write> counters: array<atomic<u32>>;

struct Node {
    p: array<vec3<f32>, 4>,
    // Barycentric weights of the node's vertices in the cell (row k: vertex k).
    s: array<vec4<f32>, 4>,
    id: u32,
    depth: u32,
    volume: f32,
}

const STACK: u32 = 32u;

fn homogeneous(p: array<vec3<f32>, 4>) -> Tet4 {
    var h: Tet4;
    for (var k = 0u; k < 4u; k++) {
        h.v[k] = fp.m * vec4<f32>(p[k], 1.0);
    }
    return h;
}

fn dist2(a: vec3<f32>, b: vec3<f32>) -> f32 {
    let d = a - b;
    return d.x * d.x + d.y * d.y + d.z * d.z;
}

@compute @workgroup_size(64)
fn split_main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nw: vec3<u32>,
              @builtin(local_invocation_index) lid: u32) {
    let q = (wid.x + wid.y * nw.x) * 64u + lid;
    if (q >= atomicLoad(&counters[group_word(gp, G_SPLIT)])) {
        return;
    }
    let i = split_list[q];
    let b = base[gp.start + i];
    let c = b.x;
    let tau = bitcast<f32>(b.y);
    let t = tets[c - gp.c0];
    let info = cellinfo[c - gp.c0];
    // The cell's vertex scalars and colour values (the same unless the scalars buffer holds a
    // colour value after each scalar: fp.colored 1).
    let st = fp.scal_stride;
    let co = fp.colored;
    let go = select(0u, fp.grad_off, SHADED);
    var cs = vec4<f32>(scal[st * (c - gp.c0)]);
    var cc = vec4<f32>(scal[st * (c - gp.c0) + co]);
    // Shaded: the cell's gradient at its vertices, component by component (cells hold theirs at
    // their 4 vertices; points one each).
    var gq = vec4<u32>(st * (c - gp.c0) + go) + vec4<u32>(0u, 3u, 6u, 9u);
    if (fp.cell_scalars == 0u) {
        let q = st * t;
        cs = vec4<f32>(scal[q.x], scal[q.y], scal[q.z], scal[q.w]);
        let r = q + vec4<u32>(co);
        cc = vec4<f32>(scal[r.x], scal[r.y], scal[r.z], scal[r.w]);
        gq = q + vec4<u32>(go);
    }
    var cg = array<vec4<f32>, 3>(vec4<f32>(0.0), vec4<f32>(0.0), vec4<f32>(0.0));
    if (go != 0u) {
        for (var k = 0u; k < 3u; k++) {
            cg[k] = vec4<f32>(scal[gq.x + k], scal[gq.y + k], scal[gq.z + k], scal[gq.w + k]);
        }
    }
    var stack: array<Node, STACK>;
    var sp = 1u;
    stack[0] = Node(
        array<vec3<f32>, 4>(points[t.x].xyz, points[t.y].xyz, points[t.z].xyz, points[t.w].xyz),
        array<vec4<f32>, 4>(vec4<f32>(1.0, 0.0, 0.0, 0.0), vec4<f32>(0.0, 1.0, 0.0, 0.0),
                            vec4<f32>(0.0, 0.0, 1.0, 0.0), vec4<f32>(0.0, 0.0, 0.0, 1.0)),
        1u, 0u, bitcast<f32>(info.x));
    var floor_sum = 0u;
    var frac_sum = 0u;
    var kept = 0u;
    while (sp > 0u) {
        sp -= 1u;
        let n = stack[sp];
        let h = homogeneous(n.p);
        let side = classify(h);
        if (side == SIDE_OUTSIDE) {
            continue;
        }
        let zmin = z_min(h);
        let ea = physical_bound(tau, n.volume, h, zmin < fp.z_near);
        let e = ea.x;
        let sides_ok = side == SIDE_INSIDE || lazy_sides(h, e);
        let tight = sides_ok && z_max(h) / zmin <= DEPTH_RATIO;
        if (tight || e <= MIN_SPLIT || n.depth >= MAX_DEPTH || sp + 2u > STACK) {
            if (e > 0.0) {
                if (!fits_stream(e)) {
                    atomicOr(&counters[C_OVERFLOW], OVER_CELL);
                    continue;
                }
                let k = atomicAdd(&counters[group_word(gp, G_PIECES)], 1u);
                if (k >= gp.cap) {
                    atomicOr(&counters[C_OVERFLOW], OVER_PIECES);
                    continue;
                }
                let ex = expected_of(e);
                floor_sum += ex.x;
                frac_sum += ex.y >> 16u;
                kept += 1u;
                let at = gp.len + k;
                plan[2u * at] = vec4<u32>(PIECE | k, info.y, bitcast<u32>(ea.y), n.id);
                plan[2u * at + 1u] = vec4<u32>(ex.x, ex.y, 0u, 0u);
                let g = 2u * (gp.len + gp.cap) + PIECE_VEC4S * k;
                for (var v = 0u; v < 4u; v++) {
                    plan[g + v] = bitcast<vec4<u32>>(h.v[v]);
                }
                // clip.rs: scalars_at (each vertex's weights times the cell's vertex scalars).
                var sv: vec4<f32>;
                var cv: vec4<f32>;
                for (var v = 0u; v < 4u; v++) {
                    let w = n.s[v];
                    sv[v] = w.x * cs.x + w.y * cs.y + w.z * cs.z + w.w * cs.w;
                    cv[v] = w.x * cc.x + w.y * cc.y + w.z * cc.z + w.w * cc.w;
                }
                plan[g + 4u] = bitcast<vec4<u32>>(sv);
                plan[g + 5u] = bitcast<vec4<u32>>(cv);
                if (go != 0u) {
                    for (var k = 0u; k < 3u; k++) {
                        var gv: vec4<f32>;
                        let ck = cg[k];
                        for (var v = 0u; v < 4u; v++) {
                            let w = n.s[v];
                            gv[v] = w.x * ck.x + w.y * ck.y + w.z * ck.z + w.w * ck.w;
                        }
                        plan[g + 6u + k] = bitcast<vec4<u32>>(gv);
                    }
                }
            }
            continue;
        }
        // clip.rs: longest_edge, then halves (first half: the midpoint replaces vertex j,
        // heap child 2 id; second: it replaces vertex i, child 2 id + 1).
        var ei = 0u;
        var ej = 1u;
        var best = dist2(n.p[0], n.p[1]);
        for (var a = 0u; a < 3u; a++) {
            for (var bb = a + 1u; bb < 4u; bb++) {
                let d = dist2(n.p[a], n.p[bb]);
                if (d > best) {
                    best = d;
                    ei = a;
                    ej = bb;
                }
            }
        }
        let mp = 0.5 * (n.p[ei] + n.p[ej]);
        let ms = 0.5 * (n.s[ei] + n.s[ej]);
        var na = n;
        var nb = n;
        na.p[ej] = mp;
        na.s[ej] = ms;
        nb.p[ei] = mp;
        nb.s[ei] = ms;
        na.id = n.id * 2u;
        nb.id = n.id * 2u + 1u;
        na.depth = n.depth + 1u;
        nb.depth = n.depth + 1u;
        na.volume = 0.5 * n.volume;
        nb.volume = 0.5 * n.volume;
        stack[sp] = nb;
        stack[sp + 1u] = na;
        sp += 2u;
    }
    add64(C_EXP_FLOOR, floor_sum);
    add64(C_EXP_FRAC, frac_sum);
    atomicAdd(&counters[C_PIECES], kept);
}

// Per view, per base cell of a dispatch group (prepare/mod.rs: PlanCache::plan on the
// device): project its four vertices (already in hpoints), cull it when it lies off screen
// or before the near plane, set its expected count (paper: V_cell * p_max / V_grid;
// physical: its density bound for this view) and acceptance factor, and in physical mode
// decide whether it is split against the frustum (clip.rs: decide) — a split cell goes to
// the split list and draws nothing whole. Writes the cell's whole entry (zero counts when it
// draws nothing) and counts what was decided.

@group(0) @binding(0) var<storage, read> fp: FrameParams;
@group(0) @binding(1) var<storage, read> gp: GroupParams;
// (cell, tau_max bits) per base cell (tau unused in paper mode).
@group(0) @binding(2) var<storage, read> base: array<vec2<u32>>;
@group(0) @binding(3) var<storage, read> tets: array<vec4<u32>>;
// (volume bits, hash word) per mesh cell.
@group(0) @binding(4) var<storage, read> cellinfo: array<vec2<u32>>;
@group(0) @binding(5) var<storage, read> hpoints: array<vec4<f32>>;
@group(0) @binding(6) var<storage, read_write> plan: array<vec4<u32>>;
@group(0) @binding(7) var<storage, read_write> split_list: array<u32>;
@group(0) @binding(8) var<storage, read_write> counters: array<atomic<u32>>;

var<workgroup> wg: array<atomic<u32>, 8>;

const W_SAMPLED: u32 = 0u;
const W_CULLED: u32 = 1u;
const W_NEAR: u32 = 2u;
const W_SPLIT: u32 = 3u;
const W_SKIPPED: u32 = 4u;

fn put(i: u32, cell: u32, word: u32, a: f32, ex: vec2<u32>) {
    plan[2u * i] = vec4<u32>(cell, word, bitcast<u32>(a), 0u);
    plan[2u * i + 1u] = vec4<u32>(ex.x, ex.y, 0u, 0u);
}

@compute @workgroup_size(256)
fn plan_main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nw: vec3<u32>,
             @builtin(local_invocation_index) lid: u32) {
    let i = (wid.x + wid.y * nw.x) * 256u + lid;
    if (lid < 8u) {
        atomicStore(&wg[lid], 0u);
    }
    workgroupBarrier();
    var floor_sum = 0u;
    var frac_sum = 0u;
    if (i < gp.len) {
        let b = base[gp.start + i];
        let c = b.x;
        let t = tets[c - gp.c0];
        let h = Tet4(array<vec4<f32>, 4>(hpoints[t.x], hpoints[t.y], hpoints[t.z], hpoints[t.w]));
        let info = cellinfo[c - gp.c0];
        let zmin = z_min(h);
        let clipped = zmin < fp.z_near;
        var off = z_max(h) < fp.z_near;
        if (!off && !clipped) {
            let w = f32(fp.width);
            let hh = f32(fp.height);
            var all_l = true;
            var all_r = true;
            var all_t = true;
            var all_b = true;
            for (var k = 0u; k < 4u; k++) {
                let x = h.v[k].x / h.v[k].w;
                let y = h.v[k].y / h.v[k].w;
                all_l = all_l && x < 0.0;
                all_r = all_r && x >= w;
                all_t = all_t && y < 0.0;
                all_b = all_b && y >= hh;
            }
            off = all_l || all_r || all_t || all_b;
        }
        var e = 0.0;
        var a = 1.0;
        var status = W_CULLED;
        if (!off) {
            let volume = bitcast<f32>(info.x);
            if (fp.density == 0u) {
                e = volume * fp.per_volume;
            } else {
                let ea = physical_bound(bitcast<f32>(b.y), volume, h, clipped);
                e = ea.x;
                a = ea.y;
            }
            status = W_SAMPLED;
            if (!(e > 0.0)) {
                status = W_SKIPPED;
            } else if (fp.density != 0u && e > MIN_SPLIT) {
                let d = decide(h, e);
                if (d == SPLIT_DROP) {
                    status = W_CULLED;
                } else if (d == SPLIT_SPLIT) {
                    status = W_SPLIT;
                }
            }
        }
        if (status == W_SAMPLED && !fits_stream(e)) {
            atomicOr(&counters[C_OVERFLOW], OVER_CELL);
            status = W_CULLED;
        }
        if (status == W_SAMPLED) {
            let ex = expected_of(e);
            floor_sum = ex.x;
            frac_sum = ex.y >> 16u;
            put(i, c, info.y, a, ex);
        } else {
            put(i, c, info.y, a, vec2<u32>(0u, 0u));
        }
        if (status == W_SPLIT) {
            let k = atomicAdd(&counters[group_word(gp, G_SPLIT)], 1u);
            split_list[k] = i;
            atomicAdd(&wg[W_SAMPLED], 1u);
        }
        if (status == W_SAMPLED || status == W_SPLIT) {
            if (clipped) {
                atomicAdd(&wg[W_NEAR], 1u);
            }
        }
        atomicAdd(&wg[status], 1u);
    }
    add64(C_EXP_FLOOR, floor_sum);
    add64(C_EXP_FRAC, frac_sum);
    workgroupBarrier();
    if (lid == 0u) {
        atomicAdd(&counters[C_SAMPLED], atomicLoad(&wg[W_SAMPLED]));
        atomicAdd(&counters[C_CULLED], atomicLoad(&wg[W_CULLED]));
        atomicAdd(&counters[C_NEAR], atomicLoad(&wg[W_NEAR]));
        atomicAdd(&counters[C_SPLIT], atomicLoad(&wg[W_SPLIT]));
        atomicAdd(&counters[C_SKIPPED], atomicLoad(&wg[W_SKIPPED]));
    }
}

// One thread per group: the split pass's indirect dispatch (64 cells a workgroup).
@group(0) @binding(9) var<storage, read_write> indirect: array<u32>;

@compute @workgroup_size(1)
fn split_args_main() {
    let n = atomicLoad(&counters[group_word(gp, G_SPLIT)]);
    let groups = (n + 63u) / 64u;
    let x = min(groups, gp.max_dim);
    var y = 0u;
    if (x > 0u) {
        y = (groups + x - 1u) / x;
    }
    indirect[4] = x;
    indirect[5] = y;
    indirect[6] = 1u;
}

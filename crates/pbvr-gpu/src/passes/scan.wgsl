// Exclusive prefix sum of u32 counts, reduce-then-scan (portable: no
// subgroup or forward-progress assumptions): `scan_reduce` sums each block of
// BLOCK counts, `scan_blocks` (one workgroup) scans the block sums in place and
// writes the total to offsets[n] and the splat's indirect dispatch arguments,
// `scan_down` scans each block and adds its block's start. The count of entries
// is read on the device (the group's G_ENTRIES counter, written by the count
// pass), the dispatches are sized for the most (`n_max`). A total of 2^31
// candidates or more is an overflow: flagged, and the splat dispatch is empty.

struct ScanParams {
    n_max: u32,
    n_blocks_max: u32,
    // Candidates per splat workgroup, and the most workgroups per dimension.
    per_group: u32,
    max_dim: u32,
    // The group's counter slot.
    slot: u32,
    pad0: u32,
    pad1: u32,
    pad2: u32,
}

const WG: u32 = 256u;
const ITEMS: u32 = 4u;
const BLOCK: u32 = 1024u;

@group(0) @binding(0) var<uniform> sp: ScanParams;
@group(0) @binding(1) var<storage, read> counts: array<u32>;
@group(0) @binding(2) var<storage, read_write> block_sums: array<u32>;
@group(0) @binding(3) var<storage, read_write> offsets: array<u32>;
@group(0) @binding(4) var<storage, read_write> indirect: array<u32>;
@group(0) @binding(5) var<storage, read_write> counters: array<atomic<u32>>;

// frame.wgsl: C_GROUPS, G_ENTRIES, C_OVERFLOW, OVER_CANDIDATES (the scan is also run alone).
const SCAN_C_GROUPS: u32 = 32u;
const SCAN_G_ENTRIES: u32 = 2u;
const SCAN_C_OVERFLOW: u32 = 16u;
const SCAN_OVER_CANDIDATES: u32 = 2u;

fn scan_n() -> u32 {
    return min(atomicLoad(&counters[SCAN_C_GROUPS + 4u * sp.slot + SCAN_G_ENTRIES]), sp.n_max);
}

var<workgroup> sh: array<u32, 256>;
var<workgroup> sh_n: u32;

// Saturating sum at 2^31 (a total that reaches it is an overflow).
const SAT: u32 = 0x80000000u;

fn sat(a: u32, b: u32) -> u32 {
    let s = a + b;
    if (s < a || s >= SAT) {
        return SAT;
    }
    return s;
}

// Exclusive prefix of v over the workgroup's threads (Hillis-Steele); the total is left in sh[WG - 1].
fn wg_exclusive(lid: u32, v: u32) -> u32 {
    workgroupBarrier();
    sh[lid] = v;
    workgroupBarrier();
    for (var o = 1u; o < WG; o = o << 1u) {
        var t = 0u;
        if (lid >= o) {
            t = sh[lid - o];
        }
        workgroupBarrier();
        sh[lid] = sat(sh[lid], t);
        workgroupBarrier();
    }
    return sh[lid] - v;
}

fn block_index(wid: vec3<u32>, nw: vec3<u32>) -> u32 {
    return wid.x + wid.y * nw.x;
}

fn load(i: u32, n: u32) -> u32 {
    if (i < n) {
        return counts[i];
    }
    return 0u;
}

@compute @workgroup_size(256)
fn scan_reduce(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nw: vec3<u32>,
               @builtin(local_invocation_index) lid: u32) {
    let b = block_index(wid, nw);
    let n = scan_n();
    let base = b * BLOCK + lid * ITEMS;
    var s = 0u;
    for (var k = 0u; k < ITEMS; k++) {
        s = sat(s, load(base + k, n));
    }
    let ex = wg_exclusive(lid, s);
    if (lid == WG - 1u && b < (n + BLOCK - 1u) / BLOCK) {
        block_sums[b] = sat(ex, s);
    }
}

@compute @workgroup_size(256)
fn scan_blocks(@builtin(local_invocation_index) lid: u32) {
    var carry = 0u;
    var over = false;
    if (lid == 0u) {
        sh_n = scan_n();
    }
    // The loop below meets barriers: its bound must be uniform.
    let n = workgroupUniformLoad(&sh_n);
    let n_blocks = (n + BLOCK - 1u) / BLOCK;
    let tiles = (n_blocks + BLOCK - 1u) / BLOCK;
    for (var t = 0u; t < tiles; t++) {
        let base = t * BLOCK + lid * ITEMS;
        var v: array<u32, 4>;
        var s = 0u;
        for (var k = 0u; k < ITEMS; k++) {
            var x = 0u;
            if (base + k < n_blocks) {
                x = block_sums[base + k];
            }
            v[k] = x;
            s = sat(s, x);
        }
        var run = carry + wg_exclusive(lid, s);
        for (var k = 0u; k < ITEMS; k++) {
            if (base + k < n_blocks) {
                block_sums[base + k] = run;
            }
            run += v[k];
        }
        // Sums saturate at 2^31: a total that reaches it is an overflow.
        carry = sat(carry, sh[WG - 1u]);
        over = over || carry >= SAT;
    }
    if (lid == 0u) {
        offsets[n] = carry;
        var groups = (carry + sp.per_group - 1u) / sp.per_group;
        if (over) {
            atomicOr(&counters[SCAN_C_OVERFLOW], SCAN_OVER_CANDIDATES);
            groups = 0u;
        }
        let x = min(groups, sp.max_dim);
        var y = 0u;
        if (x > 0u) {
            y = (groups + x - 1u) / x;
        }
        indirect[0] = x;
        indirect[1] = y;
        indirect[2] = 1u;
    }
}

@compute @workgroup_size(256)
fn scan_down(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nw: vec3<u32>,
             @builtin(local_invocation_index) lid: u32) {
    let b = block_index(wid, nw);
    let n = scan_n();
    let base = b * BLOCK + lid * ITEMS;
    var v: array<u32, 4>;
    var s = 0u;
    for (var k = 0u; k < ITEMS; k++) {
        v[k] = load(base + k, n);
        s += v[k];
    }
    var start = 0u;
    if (b < (n + BLOCK - 1u) / BLOCK) {
        start = block_sums[b];
    }
    var run = start + wg_exclusive(lid, s);
    for (var k = 0u; k < ITEMS; k++) {
        if (base + k < n) {
            offsets[base + k] = run;
        }
        run += v[k];
    }
}

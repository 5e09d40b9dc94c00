// Per ensemble, per entry of a dispatch group (count.rs: cell_count): the candidate count of
// every whole entry and piece from its (floor, frac) split of the expectation, keyed by its
// hash word and stream (the ensemble; a piece's: piece_stream(ensemble, heap id)). Also
// records the group's entry count (whole entries + pieces kept) for the scan and the splat.

@group(0) @binding(0) var<storage, read> fp: FrameParams;
@group(0) @binding(1) var<storage, read> gp: GroupParams;
@group(0) @binding(2) var<storage, read> plan: array<vec4<u32>>;
@group(0) @binding(3) var<storage, read_write> counts: array<u32>;
@group(0) @binding(4) var<storage, read_write> counters: array<atomic<u32>>;

@compute @workgroup_size(256)
fn count_main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nw: vec3<u32>,
              @builtin(local_invocation_index) lid: u32) {
    let i = (wid.x + wid.y * nw.x) * 256u + lid;
    let n = gp.len + min(atomicLoad(&counters[group_word(gp, G_PIECES)]), gp.cap);
    if (i == 0u) {
        atomicStore(&counters[group_word(gp, G_ENTRIES)], n);
    }
    if (i >= n) {
        return;
    }
    let e = current_ensemble();
    let a = plan[2u * i];
    let x = plan[2u * i + 1u];
    var stream = e;
    if (a.w != 0u) {
        stream = piece_stream(e, a.w);
    }
    counts[i] = cell_count(x.x, x.y, fp.seed, a.y, stream);
}

// Per view: every point's homogeneous subpixel coordinates (X*w, Y*w, z, w) from its
// position relative to the mesh's centre, by the frame's f32 matrix (frame/mod.rs builds it
// from the view's f64 matrix and the centre), and the farthest depth of the points (the
// key32 depth range), as the CPU sampler projects each vertex once.

@group(0) @binding(0) var<storage, read> fp: FrameParams;
@group(0) @binding(1) var<storage, read> points: array<vec4<f32>>;
@group(0) @binding(2) var<storage, read_write> hpoints: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> counters: array<atomic<u32>>;

var<workgroup> wg_zmax: atomic<u32>;

@compute @workgroup_size(256)
fn project_main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nw: vec3<u32>,
                @builtin(local_invocation_index) lid: u32) {
    let i = (wid.x + wid.y * nw.x) * 256u + lid;
    if (lid == 0u) {
        atomicStore(&wg_zmax, 0u);
    }
    workgroupBarrier();
    if (i < fp.n_points) {
        let p = points[i];
        let h = fp.m * vec4<f32>(p.xyz, 1.0);
        hpoints[i] = h;
        // Bits of non-negative floats order like the floats.
        atomicMax(&wg_zmax, bitcast<u32>(max(h.z, 0.0)));
    }
    workgroupBarrier();
    if (lid == 0u) {
        atomicMax(&counters[C_ZFAR], atomicLoad(&wg_zmax));
    }
}

// One thread: the frame's first ensemble (after the counters are cleared).
@compute @workgroup_size(1)
fn start_main() {
    atomicStore(&counters[C_ENSEMBLE], fp.ensemble0);
}

// One thread: the next ensemble.
@compute @workgroup_size(1)
fn next_main() {
    atomicAdd(&counters[C_ENSEMBLE], 1u);
}

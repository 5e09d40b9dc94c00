// Helpers over the counters buffer (frame.wgsl's layout) for the passes that bind it as
// `counters: array<atomic<u32>>`.

// Adds v to the 64-bit counter at words (w, w + 1).
fn add64(w: u32, v: u32) {
    if (v == 0u) {
        return;
    }
    let old = atomicAdd(&counters[w], v);
    if (old > 0xffffffffu - v) {
        atomicAdd(&counters[w + 1u], 1u);
    }
}

// The frame's key32 depth range (key.rs: DepthRange::new(z_near, max(z_far, z_near))).
fn depths(z_near: f32) -> Depths {
    let z_far = max(bitcast<f32>(atomicLoad(&counters[C_ZFAR])), z_near);
    var span = 1.0;
    if (z_far > z_near) {
        span = z_far - z_near;
    }
    return Depths(z_near, f32(DEPTH_MAX_Q) / span);
}

// The current ensemble.
fn current_ensemble() -> u32 {
    return atomicLoad(&counters[C_ENSEMBLE]);
}

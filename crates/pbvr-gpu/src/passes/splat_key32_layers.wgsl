// Tier key32 with K layers (3D superimposing): the K nearest keys of a subpixel, nearest
// first, by the cascade of splat_key64_layers.wgsl with 32-bit atomics.

@group(0) @binding(10) var<storage, read_write> sub: array<atomic<u32>>;

// (Shading is refused with layers on this tier: no room for the normal.)
fn store(i: u32, z: f32, s: f32, w: u32) {
    let d = depths(fp.z_near);
    var v = ~pack32(quantise(d.lo, d.scale, z), table_nearest(fp.c_lo, fp.c_scale, s));
    for (var k = 0u; k < fp.layers; k++) {
        let old = atomicMax(&sub[i * fp.layers + k], v);
        v = min(old, v);
        if (v == 0u) {
            break;
        }
    }
}

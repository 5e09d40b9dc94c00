// Tier key64 (key.rs: pack64, in key64.wgsl), one layer: the u64 key stored complemented
// (empty = 0) and kept by 64-bit atomic max (= min of the key). naga allows 64-bit atomic
// max only with its result unused (SHADER_INT64_ATOMIC_MIN_MAX), so the atomic is not
// skipped.

@group(0) @binding(10) var<storage, read_write> sub: array<atomic<u64>>;

// `w` is what the particle carries as bits (its scalar's, or shaded its word).
fn store(i: u32, z: f32, s: f32, w: u32) {
    atomicMax(&sub[i], ~pack64_bits(z, w));
}

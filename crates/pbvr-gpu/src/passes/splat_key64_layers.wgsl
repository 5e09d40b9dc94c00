// Tier key64 with K layers (3D superimposing; SHADER_INT64_ATOMIC_ALL_OPS): the K nearest
// keys of a subpixel in slots k = 0..K, nearest first (layers.rs: LayerBuffer::insert). Each
// slot keeps the larger complemented key by atomic max, and the loser, min(old, new), goes on
// to the next slot until it is empty (0): whatever the order, slot k ends with the k-th
// nearest.

@group(0) @binding(10) var<storage, read_write> sub: array<atomic<u64>>;

fn store(i: u32, z: f32, s: f32, w: u32) {
    var v = ~pack64_bits(z, w);
    for (var k = 0u; k < fp.layers; k++) {
        let old = atomicMax(&sub[i * fp.layers + k], v);
        v = min(old, v);
        if (v == 0lu) {
            break;
        }
    }
}

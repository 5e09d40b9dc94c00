// Tier key32 (key.rs: pack32): 20-bit depth step | 12-bit colour table index, stored
// complemented (empty = 0) and kept by 32-bit atomic max; the atomic is skipped when the
// stored key already wins. The depth range is the frame's (counters.wgsl: depths).

@group(0) @binding(10) var<storage, read_write> sub: array<atomic<u32>>;

fn store(i: u32, z: f32, s: f32) {
    let d = depths(fp.z_near);
    let key = pack32(quantise(d.lo, d.scale, z), table_nearest(fp.c_lo, fp.c_scale, s));
    let inv = ~key;
    if (inv > atomicLoad(&sub[i])) {
        atomicMax(&sub[i], inv);
    }
}

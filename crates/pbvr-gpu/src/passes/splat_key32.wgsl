// Tier key32 (key.rs: pack32): 20-bit depth step | 12-bit colour table index, stored
// complemented (empty = 0) and kept by 32-bit atomic max; the atomic is skipped when the
// stored key already wins. The depth range is the frame's (counters.wgsl: depths). Shaded,
// the index comes from the particle's word and its normal code goes to two more words per
// subpixel after the band's keys, each 20-bit depth step | one 10-bit octahedral coordinate,
// kept the same way: the nearest particle's (two particles in one depth step may mix theirs).

@group(0) @binding(10) var<storage, read_write> sub: array<atomic<u32>>;

fn store(i: u32, z: f32, s: f32, w: u32) {
    let d = depths(fp.z_near);
    let q = quantise(d.lo, d.scale, z);
    var idx = table_nearest(fp.c_lo, fp.c_scale, s);
    if (SHADED && fp.grad_off != 0u) {
        idx = w >> NORMAL_BITS;
    }
    let inv = ~pack32(q, idx);
    if (inv > atomicLoad(&sub[i])) {
        atomicMax(&sub[i], inv);
        if (SHADED && fp.grad_off != 0u) {
            let n = (bp.y1 - bp.y0) * fp.width;
            atomicMax(&sub[n + 2u * i], ~pack32(q, w & 0x3ffu));
            atomicMax(&sub[n + 2u * i + 1u], ~pack32(q, (w >> 10u) & 0x3ffu));
        }
    }
}

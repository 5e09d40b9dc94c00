// key.rs: pack64 (depth bits << 32 | scalar bits), for the key64 tier (SHADER_INT64).
fn pack64(depth: f32, scalar: f32) -> u64 {
    return (u64(bitcast<u32>(depth)) << 32u) | u64(bitcast<u32>(scalar));
}

// key.rs: pack64 with the low half given as bits (the scalar's, or a shaded particle's word).
fn pack64_bits(depth: f32, low: u32) -> u64 {
    return (u64(bitcast<u32>(depth)) << 32u) | u64(low);
}

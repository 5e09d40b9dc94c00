// End of a frame: the running picture times `scale` as 8-bit RGBA — one u32 per pixel,
// channels clamped to 0..1 and rounded as picture.rs (Picture::to_rgb8) rounds — for the
// read-back, or into an rgba8unorm storage texture that a window samples.

@group(0) @binding(0) var<storage, read> fp: FrameParams;
@group(0) @binding(1) var<storage, read> acc: array<f32>;
@group(0) @binding(2) var<storage, read_write> rgba: array<u32>;

fn byte(c: f32) -> u32 {
    return u32(clamp(c, 0.0, 1.0) * 255.0 + 0.5);
}

fn pixel(i: u32) -> vec3<f32> {
    return vec3<f32>(acc[3u * i] * fp.scale, acc[3u * i + 1u] * fp.scale, acc[3u * i + 2u] * fp.scale);
}

@compute @workgroup_size(64)
fn present_main(@builtin(workgroup_id) wid: vec3<u32>, @builtin(num_workgroups) nw: vec3<u32>,
                @builtin(local_invocation_index) lid: u32) {
    let i = (wid.x + wid.y * nw.x) * 64u + lid;
    if (i >= fp.pix_width * (fp.height / fp.level)) {
        return;
    }
    let c = pixel(i);
    rgba[i] = byte(c.x) | (byte(c.y) << 8u) | (byte(c.z) << 16u) | (255u << 24u);
}

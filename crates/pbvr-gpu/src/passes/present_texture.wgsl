// The running picture times `scale` into the window's texture (rgba8unorm; egui samples
// it as gamma-encoded values, as it does the pictures the CPU backend uploads).

@group(0) @binding(0) var<storage, read> fp: FrameParams;
@group(0) @binding(1) var<storage, read> acc: array<f32>;
@group(0) @binding(2) var tex: texture_storage_2d<rgba8unorm, write>;

@compute @workgroup_size(8, 8)
fn texture_main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let h = fp.height / fp.level;
    if (gid.x >= fp.pix_width || gid.y >= h) {
        return;
    }
    let i = gid.y * fp.pix_width + gid.x;
    let c = vec3<f32>(acc[3u * i], acc[3u * i + 1u], acc[3u * i + 2u]) * fp.scale;
    textureStore(tex, vec2<u32>(gid.x, gid.y), vec4<f32>(clamp(c, vec3<f32>(0.0), vec3<f32>(1.0)), 1.0));
}

// What every pass of a resident frame shares (frame/mod.rs): the frame's uniform
// (`FrameParams`, written once per frame), a dispatch group's and a band's
// uniforms, and the counters buffer — the device's state of the frame (depth
// range, current ensemble, per-group sizes) and the statistics read back at
// its end. Counters are u32 atomics; 64-bit sums carry into a second word.

struct FrameParams {
    // World (centred on the mesh) -> (X*w, Y*w, z, w), X and Y in subpixels, z the view depth.
    m: mat4x4<f32>,
    width: u32,
    height: u32,
    level: u32,
    // 0 paper, 1 physical orthographic, 2 physical perspective.
    density: u32,
    seed: u32,
    ensemble0: u32,
    ensemble_last: u32,
    layers: u32,
    z_near: f32,
    cx: f32,
    cy: f32,
    c: f32,
    g_corner: f32,
    ortho_s2: f32,
    per_volume: f32,
    beta: f32,
    w_lo: f32,
    w_scale: f32,
    c_lo: f32,
    c_scale: f32,
    background: vec4<f32>,
    depth_enhancement: u32,
    cell_scalars: u32,
    key32: u32,
    pix_width: u32,
    norm: f32,
    scale: f32,
    n_points: u32,
    n_cells: u32,
    // Values per point or cell of the scalars buffer: the opacity value, its colour value (a
    // separate colour field), then with shading the gradient (3 per point; 12 per cell: at
    // its 4 vertices).
    scal_stride: u32,
    // Shading: where the gradient starts in a point's or cell's values (0: unshaded), and
    // the gradient floor |g|^2 below which a particle is drawn unshaded.
    grad_off: u32,
    g_min2: f32,
    // 1 when each opacity value is followed by its colour value (a separate colour field).
    colored: u32,
    // Shading (resolve): ambient, diffuse, specular, specular power.
    shade_k: vec4<f32>,
    // Towards the light (world, unit); w 1 for two-sided lighting.
    light: vec4<f32>,
    // Towards the eye from subpixel (X, Y): -(eye_d0 + (X + 1/2) eye_dx + (Y + 1/2) eye_dy),
    // normalised (lighting.rs: Eye).
    eye_d0: vec4<f32>,
    eye_dx: vec4<f32>,
    eye_dy: vec4<f32>,
}

// Whether this pipeline shades (frame/mod.rs picks the variant per frame): off, the shading
// code is constant-folded away, so unshaded frames pay nothing for it (llvmpipe runs both sides
// of a branch under masks: a uniform `fp.grad_off` test alone cost the resolve 2.5x).
override SHADED: bool = false;

// vec4s per piece in the plan buffer: its 4 homogeneous vertices, its vertex scalars, its
// vertex colour values and its vertex gradients (x, y, z components; frame/mod.rs: GEOM_BYTES).
const PIECE_VEC4S: u32 = 9u;

// lighting.rs: Eye::towards, for subpixel (x, y) of the frame.
fn eye_towards(x: u32, y: u32) -> vec3<f32> {
    let d = fp.eye_d0.xyz + (f32(x) + 0.5) * fp.eye_dx.xyz + (f32(y) + 0.5) * fp.eye_dy.xyz;
    return -d / sqrt(dot(d, d));
}

// resolve.rs: Palette::color with shading — colour `c` lit by normal code `code` on subpixel
// (x, y).
fn lit(c: vec3<f32>, code: u32, x: u32, y: u32) -> vec3<f32> {
    let n = decode_normal(code);
    if (n.w == 0.0) {
        return c;
    }
    let f = shade_factors(n.xyz, fp.light.xyz, eye_towards(x, y), fp.shade_k, fp.light.w == 1.0);
    return c * f.x + vec3<f32>(f.y);
}

// A dispatch group of base cells: its whole entries (one per base cell), then room for `cap`
// pieces; `slot` indexes its counters. Its per-cell arrays (tetrahedra, cell info, cell
// scalars) are bound from mesh cell c0 on: cell c is at c - c0; its base cells start at
// `start` of the base array.
struct GroupParams {
    len: u32,
    cap: u32,
    slot: u32,
    max_dim: u32,
    c0: u32,
    start: u32,
    pad0: u32,
    pad1: u32,
}

// A band of subpixel rows [y0, y1) (whole pixel rows row0 .. row0 + rows).
struct BandParams {
    y0: u32,
    y1: u32,
    row0: u32,
    rows: u32,
}

// Counter words.
const C_CAND: u32 = 0u;
const C_ACC: u32 = 2u;
const C_DRAWN: u32 = 4u;
const C_EXP_FLOOR: u32 = 6u;
const C_EXP_FRAC: u32 = 8u;
const C_SAMPLED: u32 = 10u;
const C_CULLED: u32 = 11u;
const C_NEAR: u32 = 12u;
const C_SPLIT: u32 = 13u;
const C_PIECES: u32 = 14u;
const C_SKIPPED: u32 = 15u;
const C_OVERFLOW: u32 = 16u;
const C_ZFAR: u32 = 17u;
const C_ENSEMBLE: u32 = 18u;
// Per group g: C_GROUPS + 4g + (G_SPLIT, G_PIECES, G_ENTRIES).
const C_GROUPS: u32 = 32u;
const G_SPLIT: u32 = 0u;
const G_PIECES: u32 = 1u;
const G_ENTRIES: u32 = 2u;

// Overflow bits.
const OVER_PIECES: u32 = 1u;
const OVER_CANDIDATES: u32 = 2u;
const OVER_CELL: u32 = 4u;

// An entry (two vec4<u32> words in the plan buffer): x = cell (whole) or PIECE | piece index,
// y = the hash's cell word, z = acceptance factor bits, w = piece heap id (0 whole); then
// floor and frac of the expected count.
const PIECE: u32 = 0x80000000u;

fn group_word(g: GroupParams, k: u32) -> u32 {
    return C_GROUPS + 4u * g.slot + k;
}

// The key32 depth range [z_near, z_far of the projected points] (key.rs: DepthRange::new).
struct Depths {
    lo: f32,
    scale: f32,
}

//! The compute passes, one WGSL file beside the Rust that dispatches it. Per view:
//! the points' projection ([`project`]), the per-cell plan ([`plan`]: culling, bounds, the
//! frustum decision) and the frustum split of the cells that need it ([`split`]). Per
//! ensemble: per-entry counts ([`count`]), their prefix sum ([`scan`]), generate + reject +
//! project + splat ([`splat`]), resolve into the running picture ([`resolve`]). Per frame:
//! the picture as 8-bit RGBA for the read-back or a window's texture ([`present`]). And the
//! kernel probe ([`probe`]) that runs `kernels.wgsl` on given inputs for the golden test.
//!
//! Every pass shader is `kernels.wgsl` (the pbvr-kernels rules in WGSL) followed by the
//! pass's own code; the passes of a resident frame also take `frame.wgsl` (the uniforms
//! and the counters' layout they share, [`FrameParams`], [`GroupParams`], [`BandParams`]).

pub mod count;
pub mod plan;
pub mod present;
pub mod probe;
pub mod project;
pub mod resolve;
pub mod scan;
pub mod splat;
pub mod split;

use crate::device_caps::ParamSpace;

/// The pbvr-kernels rules in WGSL, prefixed to every pass.
pub const KERNELS_WGSL: &str = include_str!("kernels.wgsl");
/// The frame's shared uniforms and counters layout (frame.wgsl).
pub(crate) const FRAME_WGSL: &str = include_str!("frame.wgsl");
/// Helpers over the counters buffer (counters.wgsl).
pub(crate) const COUNTERS_WGSL: &str = include_str!("counters.wgsl");
/// Frustum tests, bounds and the split decision in f32 (clip.wgsl).
pub(crate) const CLIP_WGSL: &str = include_str!("clip.wgsl");

/// Threads per workgroup of the 256-wide passes.
pub(crate) const WG: u32 = 256;

/// Counter words (frame.wgsl): 64-bit candidates, accepted, drawn (lo, hi).
pub const C_CAND: usize = 0;
/// Accepted (lo, hi).
pub const C_ACC: usize = 2;
/// Drawn (lo, hi).
pub const C_DRAWN: usize = 4;
/// Σ ⌊expected⌋ (lo, hi).
pub const C_EXP_FLOOR: usize = 6;
/// Σ fraction of expected, in 2⁻¹⁶ (lo, hi).
pub const C_EXP_FRAC: usize = 8;
/// Cells sampled (split ones included).
pub const C_SAMPLED: usize = 10;
/// Cells culled (off screen, before the near plane, or outside the frustum).
pub const C_CULLED: usize = 11;
/// Cells crossing the near plane.
pub const C_NEAR: usize = 12;
/// Cells split against the frustum.
pub const C_SPLIT: usize = 13;
/// Pieces kept.
pub const C_PIECES: usize = 14;
/// Cells skipped for a zero bound.
pub const C_SKIPPED: usize = 15;
/// Overflow bits ([`OVER_PIECES`], [`OVER_CANDIDATES`], [`OVER_CELL`]).
pub const C_OVERFLOW: usize = 16;
/// Farthest projected depth (f32 bits).
pub const C_ZFAR: usize = 17;
/// First per-group word: 4 per group (split list length, pieces, entries).
pub const C_GROUPS: usize = 32;
/// Pieces over a group's capacity (some were not drawn).
pub const OVER_PIECES: u32 = 1;
/// A group's candidates of one ensemble reached 2³¹ (its splat was skipped).
pub const OVER_CANDIDATES: u32 = 2;
/// A cell or piece needs more candidates than one hash stream holds.
pub const OVER_CELL: u32 = 4;

/// Words of the counters buffer for `groups` dispatch groups.
pub fn counter_words(groups: usize) -> usize {
    C_GROUPS + 4 * groups
}

/// The frame's uniform (frame.wgsl `FrameParams`), written once per frame.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct FrameParams {
    /// World (centred on the mesh) → homogeneous subpixel coordinates, column-major f32.
    pub m: [f32; 16],
    /// Subpixels across (W·l).
    pub width: u32,
    /// Subpixels down (H·l).
    pub height: u32,
    /// Subpixel level l.
    pub level: u32,
    /// 0 paper, 1 physical orthographic, 2 physical perspective.
    pub density: u32,
    /// Seed.
    pub seed: u32,
    /// First ensemble of the draw.
    pub ensemble0: u32,
    /// Last ensemble of the draw.
    pub ensemble_last: u32,
    /// Depth layers per subpixel (3D superimposing).
    pub layers: u32,
    /// Near plane depth.
    pub z_near: f32,
    /// Perspective: view axis x (subpixels).
    pub cx: f32,
    /// Perspective: view axis y.
    pub cy: f32,
    /// Perspective: a subpixel's side at depth 1.
    pub c: f32,
    /// Perspective: r/z at the image corners.
    pub g_corner: f32,
    /// Orthographic: a subpixel's area.
    pub ortho_s2: f32,
    /// Paper mode: p_max / V_grid.
    pub per_volume: f32,
    /// Opacity of one particle when compositing layers.
    pub beta: f32,
    /// Weight table: scalar of entry 0.
    pub w_lo: f32,
    /// Weight table: entries per unit scalar.
    pub w_scale: f32,
    /// Colour table: scalar of entry 0.
    pub c_lo: f32,
    /// Colour table: entries per unit scalar.
    pub c_scale: f32,
    /// Background, linear RGB (and 0).
    pub background: [f32; 4],
    /// 1 with depth enhancement.
    pub depth_enhancement: u32,
    /// 1 when the scalars are per cell.
    pub cell_scalars: u32,
    /// 1 for the key32 tier.
    pub key32: u32,
    /// Pixels across.
    pub pix_width: u32,
    /// Weight of a subpixel in the running picture (weight / l²).
    pub norm: f32,
    /// Scale of the running picture when presented.
    pub scale: f32,
    /// Points of the mesh.
    pub n_points: u32,
    /// Cells of the mesh.
    pub n_cells: u32,
    /// Values per point (or cell) in the scalars buffer: the opacity value, the colour value
    /// when a separate colour field follows it (`color_field`), then with shading the
    /// gradient (3 per point; 12 per cell, at its 4 vertices).
    pub scal_stride: u32,
    /// Shading: where the gradient starts among a point's or cell's values (0: unshaded).
    pub grad_off: u32,
    /// Shading: the gradient floor |g|² below which a particle is drawn unshaded.
    pub g_min2: f32,
    /// 1 when each opacity value is followed by its colour value (a separate colour field).
    pub colored: u32,
    /// Shading: ambient, diffuse, specular, specular power.
    pub shade_k: [f32; 4],
    /// Shading: towards the light (world, unit); w 1 for two-sided lighting.
    pub light: [f32; 4],
    /// Shading: the eye's ray direction at subpixel (−½, −½) (`Eye::d0`).
    pub eye_d0: [f32; 4],
    /// Its change per subpixel to the right.
    pub eye_dx: [f32; 4],
    /// Its change per subpixel down.
    pub eye_dy: [f32; 4],
}

/// A dispatch group's uniform (frame.wgsl `GroupParams`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct GroupParams {
    /// Base cells (whole entries) of the group.
    pub len: u32,
    /// Room for pieces after them.
    pub cap: u32,
    /// Index of the group's counters.
    pub slot: u32,
    /// Most workgroups per dispatch dimension.
    pub max_dim: u32,
    /// First mesh cell of the group's per-cell slices.
    pub c0: u32,
    /// First base cell of the group.
    pub start: u32,
    /// Padding.
    pub pad: [u32; 2],
}

/// A band's uniform (frame.wgsl `BandParams`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct BandParams {
    /// First subpixel row.
    pub y0: u32,
    /// One past the last subpixel row.
    pub y1: u32,
    /// First pixel row.
    pub row0: u32,
    /// Pixel rows.
    pub rows: u32,
}

/// `kernels.wgsl` followed by `parts`, as one shader module.
pub(crate) fn module(device: &wgpu::Device, label: &str, parts: &[&str]) -> wgpu::ShaderModule {
    let mut src = String::from(KERNELS_WGSL);
    for p in parts {
        src.push('\n');
        src.push_str(p);
    }
    device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(label),
        source: wgpu::ShaderSource::Wgsl(src.into()),
    })
}

/// `kernels.wgsl` followed by `parts` (which declare the frame's parameters `fp`, `gp`, `bp`
/// as read-only storage), with the parameters in the address space `params` says.
pub(crate) fn frame_module(
    device: &wgpu::Device,
    params: ParamSpace,
    label: &str,
    parts: &[&str],
) -> wgpu::ShaderModule {
    match params {
        ParamSpace::Storage => module(device, label, parts),
        ParamSpace::Uniform => {
            let swapped: Vec<String> = parts.iter().map(|p| uniform_params(p)).collect();
            let refs: Vec<&str> = swapped.iter().map(String::as_str).collect();
            module(device, label, &refs)
        }
    }
}

/// `src` with its frame, group and band parameters declared as uniforms.
fn uniform_params(src: &str) -> String {
    src.replace("var<storage, read> fp: FrameParams;", "var<uniform> fp: FrameParams;")
        .replace("var<storage, read> gp: GroupParams;", "var<uniform> gp: GroupParams;")
        .replace("var<storage, read> bp: BandParams;", "var<uniform> bp: BandParams;")
}

/// A compute pipeline with its layout derived from the shader.
pub(crate) fn pipeline(device: &wgpu::Device, module: &wgpu::ShaderModule, entry: &str) -> wgpu::ComputePipeline {
    pipeline_with(device, module, entry, &[])
}

/// [`pipeline`] with pipeline-overridable constants set (`override NAME` in WGSL).
fn pipeline_with(
    device: &wgpu::Device,
    module: &wgpu::ShaderModule,
    entry: &str,
    constants: &[(&str, f64)],
) -> wgpu::ComputePipeline {
    device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
        label: Some(entry),
        layout: None,
        module,
        entry_point: Some(entry),
        compilation_options: wgpu::PipelineCompilationOptions { constants, ..Default::default() },
        cache: None,
    })
}

/// A bind group of `pipeline`'s group 0 from (binding, buffer slice) pairs.
fn bind_buffers(
    device: &wgpu::Device,
    pipeline: &wgpu::ComputePipeline,
    entries: &[(u32, wgpu::BufferBinding<'_>)],
) -> wgpu::BindGroup {
    let e: Vec<(u32, wgpu::BindingResource)> =
        entries.iter().map(|(b, r)| (*b, wgpu::BindingResource::Buffer(r.clone()))).collect();
    bind(device, pipeline, &e)
}

/// Records `groups` workgroups of `pipeline` (as a 2D grid of at most `max_dim` across).
fn record(
    pass: &mut wgpu::ComputePass<'_>,
    pipeline: &wgpu::ComputePipeline,
    group: &wgpu::BindGroup,
    groups: u32,
    max_dim: u32,
) {
    let (x, y) = grid(groups, max_dim);
    if x == 0 {
        return;
    }
    pass.set_pipeline(pipeline);
    pass.set_bind_group(0, group, &[]);
    pass.dispatch_workgroups(x, y, 1);
}

/// Records a dispatch of `pipeline` whose grid the device wrote at `offset` of `indirect`.
fn record_indirect(
    pass: &mut wgpu::ComputePass<'_>,
    pipeline: &wgpu::ComputePipeline,
    group: &wgpu::BindGroup,
    indirect: &wgpu::Buffer,
    offset: u64,
) {
    pass.set_pipeline(pipeline);
    pass.set_bind_group(0, group, &[]);
    pass.dispatch_workgroups_indirect(indirect, offset);
}

/// A bind group of `pipeline`'s group 0 from (binding, buffer slice) pairs.
pub(crate) fn bind(
    device: &wgpu::Device,
    pipeline: &wgpu::ComputePipeline,
    entries: &[(u32, wgpu::BindingResource<'_>)],
) -> wgpu::BindGroup {
    let layout = pipeline.get_bind_group_layout(0);
    let e: Vec<wgpu::BindGroupEntry> =
        entries.iter().map(|(b, r)| wgpu::BindGroupEntry { binding: *b, resource: r.clone() }).collect();
    device.create_bind_group(&wgpu::BindGroupDescriptor { label: None, layout: &layout, entries: &e })
}

/// Workgroups as a 2D grid (x ≤ `max_dim`) covering `groups`; shaders index `x + y·nx`.
pub(crate) fn grid(groups: u32, max_dim: u32) -> (u32, u32) {
    if groups == 0 {
        return (0, 0);
    }
    let x = groups.min(max_dim);
    (x, groups.div_ceil(x))
}

/// A uniform buffer slot size (the binding offset alignment).
pub(crate) const SLOT: u64 = 256;

/// Slots the frame's uniform takes at the start of the parameter buffer (the others follow).
pub(crate) const FRAME_SLOTS: u64 = 2;

const _: () = assert!(std::mem::size_of::<FrameParams>() as u64 <= FRAME_SLOTS * SLOT);

/// One entry point of a pass: its pipeline, bind groups made against it, dispatches.
pub struct Kernel {
    pipeline: wgpu::ComputePipeline,
    /// The shading variant (`override SHADED = true`, frame.wgsl), made on first use.
    shaded: Option<Shaded>,
}

/// What a kernel's shading variant is made from, and the variant once made.
struct Shaded {
    device: wgpu::Device,
    module: wgpu::ShaderModule,
    entry: String,
    pipeline: std::cell::OnceCell<wgpu::ComputePipeline>,
}

impl Kernel {
    /// The entry point `entry` of `module`.
    pub(crate) fn new(device: &wgpu::Device, module: &wgpu::ShaderModule, entry: &str) -> Kernel {
        Kernel { pipeline: pipeline(device, module, entry), shaded: None }
    }

    /// [`Kernel::new`] for a frame module with shading code: the plain pipeline now (the
    /// shading code constant-folded away), the shading one (`SHADED` true) when a shaded frame
    /// first asks for it (bind with [`Kernel::bind_shadable`]).
    pub(crate) fn shadable(device: &wgpu::Device, module: &wgpu::ShaderModule, entry: &str) -> Kernel {
        let shaded = Shaded {
            device: device.clone(),
            module: module.clone(),
            entry: entry.to_string(),
            pipeline: std::cell::OnceCell::new(),
        };
        Kernel { pipeline: pipeline(device, module, entry), shaded: Some(shaded) }
    }

    /// The pipeline of the variant asked for (the plain one when the kernel has no shading).
    fn variant(&self, shaded: bool) -> &wgpu::ComputePipeline {
        match (&self.shaded, shaded) {
            (Some(v), true) => {
                v.pipeline.get_or_init(|| pipeline_with(&v.device, &v.module, &v.entry, &[("SHADED", 1.0)]))
            }
            _ => &self.pipeline,
        }
    }

    /// A bind group of (binding, buffer slice) pairs for both variants of a shadable kernel:
    /// the plain one's now, the shading one's (an auto-derived layout belongs to its own
    /// pipeline) when a shaded frame first dispatches with it.
    pub fn bind_shadable(&self, device: &wgpu::Device, entries: &[(u32, wgpu::BufferBinding<'_>)]) -> Bound {
        Bound {
            plain: self.bind(device, entries),
            shaded: std::cell::OnceCell::new(),
            entries: entries.iter().map(|(b, r)| (*b, r.buffer.clone(), r.offset, r.size)).collect(),
        }
    }

    /// The bind group of `b` for the variant asked for.
    fn group<'a>(&'a self, b: &'a Bound, shaded: bool) -> &'a wgpu::BindGroup {
        match (&self.shaded, shaded) {
            (Some(v), true) => b.shaded.get_or_init(|| {
                let e: Vec<(u32, wgpu::BufferBinding)> = b
                    .entries
                    .iter()
                    .map(|(i, buffer, offset, size)| (*i, wgpu::BufferBinding { buffer, offset: *offset, size: *size }))
                    .collect();
                bind_buffers(&v.device, self.variant(true), &e)
            }),
            _ => &b.plain,
        }
    }

    /// [`Kernel::dispatch`] of a shadable kernel, with its shading variant when `shaded`.
    pub fn dispatch_as(
        &self,
        pass: &mut wgpu::ComputePass<'_>,
        group: &Bound,
        groups: u32,
        max_dim: u32,
        shaded: bool,
    ) {
        record(pass, self.variant(shaded), self.group(group, shaded), groups, max_dim);
    }

    /// [`Kernel::dispatch_indirect`] of a shadable kernel, with its shading variant when `shaded`.
    pub fn dispatch_indirect_as(
        &self,
        pass: &mut wgpu::ComputePass<'_>,
        group: &Bound,
        indirect: &wgpu::Buffer,
        offset: u64,
        shaded: bool,
    ) {
        record_indirect(pass, self.variant(shaded), self.group(group, shaded), indirect, offset);
    }

    /// A bind group of (binding, buffer slice) pairs.
    pub fn bind(&self, device: &wgpu::Device, entries: &[(u32, wgpu::BufferBinding<'_>)]) -> wgpu::BindGroup {
        bind_buffers(device, &self.pipeline, entries)
    }

    /// A bind group of any resources.
    pub fn bind_resources(
        &self,
        device: &wgpu::Device,
        entries: &[(u32, wgpu::BindingResource<'_>)],
    ) -> wgpu::BindGroup {
        bind(device, &self.pipeline, entries)
    }

    /// Records `groups` workgroups (as a 2D grid of at most `max_dim` across).
    pub fn dispatch(&self, pass: &mut wgpu::ComputePass<'_>, group: &wgpu::BindGroup, groups: u32, max_dim: u32) {
        record(pass, &self.pipeline, group, groups, max_dim);
    }

    /// Records an x × y workgroup grid.
    pub fn dispatch_2d(&self, pass: &mut wgpu::ComputePass<'_>, group: &wgpu::BindGroup, x: u32, y: u32) {
        if x == 0 || y == 0 {
            return;
        }
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, group, &[]);
        pass.dispatch_workgroups(x, y, 1);
    }

    /// Records a dispatch whose grid the device wrote at `offset` of `indirect`.
    pub fn dispatch_indirect(
        &self,
        pass: &mut wgpu::ComputePass<'_>,
        group: &wgpu::BindGroup,
        indirect: &wgpu::Buffer,
        offset: u64,
    ) {
        record_indirect(pass, &self.pipeline, group, indirect, offset);
    }
}

/// A shadable kernel's bind group: the plain variant's, and the shading variant's once made
/// from the same buffers ([`Kernel::bind_shadable`]).
pub struct Bound {
    plain: wgpu::BindGroup,
    shaded: std::cell::OnceCell<wgpu::BindGroup>,
    entries: Vec<(u32, wgpu::Buffer, u64, Option<wgpu::BufferSize>)>,
}

/// The parts of a resident-frame pass shader: `frame.wgsl`, `counters.wgsl`, then `rest`.
pub(crate) fn frame_parts<'a>(rest: &[&'a str]) -> Vec<&'a str> {
    let mut v = vec![FRAME_WGSL, COUNTERS_WGSL];
    v.extend_from_slice(rest);
    v
}

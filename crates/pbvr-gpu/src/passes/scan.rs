//! Exclusive prefix sum of per-entry counts on the GPU (`scan.wgsl`,
//! reduce-then-scan): `offsets[i]` is the first candidate of entry i,
//! `offsets[n]` the group's total, and the splat's indirect dispatch
//! arguments are written from the total (the host never reads it). The count
//! n is read on the device (the group's entries counter); a total of 2³¹ or
//! more is flagged as an overflow and dispatches no splat.

use super::{bind, grid, module, pipeline};
use crate::device_caps::Gpu;
use crate::error::{GpuError, Result};
use wgpu::util::DeviceExt;

/// Counts per block of `scan_reduce` / `scan_down`.
pub const BLOCK: u32 = 1024;

/// Uniform of the scan (matches `ScanParams` in scan.wgsl).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, bytemuck::Pod, bytemuck::Zeroable)]
pub struct ScanParams {
    /// Most counts (the dispatches' size).
    pub n_max: u32,
    /// Blocks of [`BLOCK`] counts for `n_max`.
    pub n_blocks_max: u32,
    /// Candidates per splat workgroup (for the indirect arguments).
    pub per_group: u32,
    /// Most workgroups per dispatch dimension.
    pub max_dim: u32,
    /// The group's counters slot (its entry count is read there).
    pub slot: u32,
    /// Padding.
    pub pad: [u32; 3],
}

impl ScanParams {
    /// The parameters for at most `n_max` counts of group `slot`.
    pub fn new(n_max: u32, per_group: u32, max_dim: u32, slot: u32) -> ScanParams {
        ScanParams { n_max, n_blocks_max: n_max.div_ceil(BLOCK), per_group, max_dim, slot, pad: [0; 3] }
    }
}

/// The three scan pipelines.
pub struct ScanPass {
    reduce: wgpu::ComputePipeline,
    blocks: wgpu::ComputePipeline,
    down: wgpu::ComputePipeline,
}

/// Bind groups of one scan.
pub struct ScanBinding {
    reduce: wgpu::BindGroup,
    blocks: wgpu::BindGroup,
    down: wgpu::BindGroup,
}

impl ScanPass {
    /// Compiles the pass.
    pub fn new(device: &wgpu::Device) -> ScanPass {
        let m = module(device, "scan", &[include_str!("scan.wgsl")]);
        ScanPass {
            reduce: pipeline(device, &m, "scan_reduce"),
            blocks: pipeline(device, &m, "scan_blocks"),
            down: pipeline(device, &m, "scan_down"),
        }
    }

    /// Bind groups: `params` (a [`ScanParams`] slot), `counts` in, `block_sums` scratch
    /// (⌈n_max/BLOCK⌉ words), `offsets` out (n_max + 1 words), `indirect` out (3 words),
    /// `counters` (the frame's, where the count is read and an overflow flagged).
    #[allow(clippy::too_many_arguments)]
    pub fn bind(
        &self,
        device: &wgpu::Device,
        params: wgpu::BufferBinding<'_>,
        counts: wgpu::BufferBinding<'_>,
        block_sums: wgpu::BufferBinding<'_>,
        offsets: wgpu::BufferBinding<'_>,
        indirect: wgpu::BufferBinding<'_>,
        counters: wgpu::BufferBinding<'_>,
    ) -> ScanBinding {
        use wgpu::BindingResource::Buffer as B;
        let reduce = bind(
            device,
            &self.reduce,
            &[(0, B(params.clone())), (1, B(counts.clone())), (2, B(block_sums.clone())), (5, B(counters.clone()))],
        );
        let blocks = bind(
            device,
            &self.blocks,
            &[
                (0, B(params.clone())),
                (2, B(block_sums.clone())),
                (3, B(offsets.clone())),
                (4, B(indirect)),
                (5, B(counters.clone())),
            ],
        );
        let down = bind(
            device,
            &self.down,
            &[(0, B(params)), (1, B(counts)), (2, B(block_sums)), (3, B(offsets)), (5, B(counters))],
        );
        ScanBinding { reduce, blocks, down }
    }

    /// Records the scan of at most `n_max` counts.
    pub fn encode(&self, pass: &mut wgpu::ComputePass<'_>, b: &ScanBinding, n_max: u32, max_dim: u32) {
        let (x, y) = grid(n_max.div_ceil(BLOCK).max(1), max_dim);
        pass.set_pipeline(&self.reduce);
        pass.set_bind_group(0, &b.reduce, &[]);
        pass.dispatch_workgroups(x, y, 1);
        pass.set_pipeline(&self.blocks);
        pass.set_bind_group(0, &b.blocks, &[]);
        pass.dispatch_workgroups(1, 1, 1);
        pass.set_pipeline(&self.down);
        pass.set_bind_group(0, &b.down, &[]);
        pass.dispatch_workgroups(x, y, 1);
    }
}

/// The exclusive prefix sum of `counts` computed on `gpu` (n + 1 offsets, the last the
/// total), for tests and checks; the total must stay below 2³².
pub fn prefix_sum(gpu: &Gpu, counts: &[u32]) -> Result<Vec<u32>> {
    let n = u32::try_from(counts.len()).map_err(|_| GpuError::Unsupported {
        what: format!("a prefix sum of {} counts", counts.len()),
        advice: "split the counts below 2^32",
    })?;
    let bytes = (counts.len() as u64 + 1) * 4;
    if bytes > gpu.binding_limit() {
        return Err(GpuError::TooLarge {
            what: format!("a prefix sum of {n} counts"),
            needed: crate::error::bytes(bytes),
            limit: "max_storage_buffer_binding_size",
            available: crate::error::bytes(gpu.binding_limit()),
            factor: bytes as f64 / gpu.binding_limit() as f64,
            advice: "split the counts",
        });
    }
    let d = &gpu.device;
    gpu.scoped("prefix sum", || {
        let pass = ScanPass::new(d);
        let max_dim = gpu.caps.max_workgroups_per_dim;
        let params = ScanParams::new(n, 1024, max_dim, 0);
        let usage = wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST;
        let pbuf = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("scan params"),
            contents: bytemuck::bytes_of(&params),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let mut padded = counts.to_vec();
        padded.push(0);
        let cbuf = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("counts"),
            contents: bytemuck::cast_slice(&padded),
            usage,
        });
        let sums = crate::pool::plain(d, "block sums", (params.n_blocks_max.max(1) as u64) * 4, usage);
        let mut words = vec![0u32; super::counter_words(1)];
        words[super::C_GROUPS + 2] = n;
        let counters = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("counters"),
            contents: bytemuck::cast_slice(&words),
            usage,
        });
        let offs = crate::pool::plain(d, "offsets", bytes, usage);
        let ind = crate::pool::plain(d, "indirect", 16, usage | wgpu::BufferUsages::INDIRECT);
        let b = pass.bind(
            d,
            pbuf.as_entire_buffer_binding(),
            cbuf.as_entire_buffer_binding(),
            sums.as_entire_buffer_binding(),
            offs.as_entire_buffer_binding(),
            ind.as_entire_buffer_binding(),
            counters.as_entire_buffer_binding(),
        );
        let mut enc = d.create_command_encoder(&Default::default());
        {
            let mut cp = enc.begin_compute_pass(&Default::default());
            pass.encode(&mut cp, &b, n, max_dim);
        }
        gpu.queue.submit([enc.finish()]);
        crate::pool::read_u32(gpu, &offs, 0, bytes, "prefix sum")
    })
}

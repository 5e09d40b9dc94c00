//! The kernel probe (`probe.wgsl`): runs one rule of `kernels.wgsl` on a list
//! of cases and reads the results back, so tests can hold the WGSL port to the
//! golden vectors of pbvr-kernels word for word.

use super::{bind, module, pipeline};
use crate::device_caps::{Gpu, Tier};
use crate::error::Result;
use wgpu::util::DeviceExt;

/// Words in per case.
pub const IN: usize = 32;
/// Words out per case.
pub const OUT: usize = 8;

/// Which rule a probe runs, and its inputs per case (words; f32 as bits).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Op {
    /// `pcg4d`: 4 words → 4 words.
    Pcg4d = 0,
    /// `unit`: word → f32 bits.
    Unit = 1,
    /// `fold`: 3 f32 → 3 f32.
    Fold = 2,
    /// `cell_count`: floor, frac, seed, cell, ensemble → count.
    Count = 3,
    /// `locate` in the probe's offsets: j → cell.
    Locate = 4,
    /// `Table::coord` and `eval` of the probe's table: s → index, fraction bits, value bits.
    Table = 5,
    /// `pack64`: depth, scalar → low word, high word.
    Pack64 = 6,
    /// `quantise`, `nearest`, `pack32`: depth, scalar → step, index, key.
    Pack32 = 7,
    /// `zeta_blend`: colour (3), z, z_min, z_max, background (3) → colour (3).
    Zeta = 8,
    /// `candidate`: see probe.wgsl for the 32-word layout → kind, index, depth, scalar.
    Candidate = 9,
    /// `encode_normal` then `decode_normal`: gradient (3 f32), floor g_min² → code, the
    /// decoded normal's 3 f32 and 1 (0 and zeros for `UNSHADED`).
    Normal = 10,
}

/// Tables and ranges a probe uses.
#[derive(Clone, Debug, Default)]
pub struct ProbeSetup {
    /// Table scalar of entry 0.
    pub table_lo: f32,
    /// Table entries per unit.
    pub table_scale: f32,
    /// Table values (4096).
    pub table_values: Vec<f32>,
    /// Depth range start (pack32).
    pub z_lo: f32,
    /// Depth range steps per unit (pack32).
    pub z_scale: f32,
    /// Offsets for [`Op::Locate`].
    pub offsets: Vec<u32>,
}

#[repr(C)]
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
struct ProbeParams {
    op: u32,
    n: u32,
    t_lo: f32,
    t_scale: f32,
    z_lo: f32,
    z_scale: f32,
    n_offsets: u32,
    pad: u32,
}

/// Runs `op` on `cases` (each at most [`IN`] words) on `gpu`: [`OUT`] words per case.
pub fn run(gpu: &Gpu, op: Op, setup: &ProbeSetup, cases: &[Vec<u32>]) -> Result<Vec<[u32; OUT]>> {
    let d = &gpu.device;
    gpu.scoped("kernel probe", || {
        let key = match gpu.caps.tier {
            Tier::Key64 => concat!(include_str!("key64.wgsl"), "\n", include_str!("probe_key64.wgsl")),
            Tier::Key32 => include_str!("probe_key32.wgsl"),
        };
        let m = module(d, "probe", &[include_str!("candidate.wgsl"), include_str!("probe.wgsl"), key]);
        let p = pipeline(d, &m, "probe_main");
        let mut input = vec![0u32; cases.len().max(1) * IN];
        for (c, w) in cases.iter().enumerate() {
            input[c * IN..c * IN + w.len().min(IN)].copy_from_slice(&w[..w.len().min(IN)]);
        }
        let mut values = setup.table_values.clone();
        values.resize(pbvr_kernels::lut::TABLE_SIZE, 0.0);
        let mut offsets = setup.offsets.clone();
        if offsets.is_empty() {
            offsets.push(0);
        }
        let params = ProbeParams {
            op: op as u32,
            n: cases.len() as u32,
            t_lo: setup.table_lo,
            t_scale: setup.table_scale,
            z_lo: setup.z_lo,
            z_scale: setup.z_scale,
            n_offsets: setup.offsets.len() as u32,
            pad: 0,
        };
        let init = |label, contents: &[u8], usage| {
            d.create_buffer_init(&wgpu::util::BufferInitDescriptor { label: Some(label), contents, usage })
        };
        let s = wgpu::BufferUsages::STORAGE;
        let pb = init("probe params", bytemuck::bytes_of(&params), wgpu::BufferUsages::UNIFORM);
        let ib = init("probe in", bytemuck::cast_slice(&input), s);
        let ob =
            crate::pool::plain(d, "probe out", (cases.len().max(1) * OUT * 4) as u64, s | wgpu::BufferUsages::COPY_SRC);
        let tb = init("probe table", bytemuck::cast_slice(&values), s);
        let fb = init("probe offsets", bytemuck::cast_slice(&offsets), s);
        use wgpu::BindingResource::Buffer as B;
        let g = bind(
            d,
            &p,
            &[
                (0, B(pb.as_entire_buffer_binding())),
                (1, B(ib.as_entire_buffer_binding())),
                (2, B(ob.as_entire_buffer_binding())),
                (3, B(tb.as_entire_buffer_binding())),
                (4, B(fb.as_entire_buffer_binding())),
            ],
        );
        let mut enc = d.create_command_encoder(&Default::default());
        {
            let mut cp = enc.begin_compute_pass(&Default::default());
            cp.set_pipeline(&p);
            cp.set_bind_group(0, &g, &[]);
            cp.dispatch_workgroups((cases.len() as u32).div_ceil(64).max(1), 1, 1);
        }
        gpu.queue.submit([enc.finish()]);
        let words = crate::pool::read_u32(gpu, &ob, 0, (cases.len() * OUT * 4) as u64, "probe results")?;
        Ok(words.chunks_exact(OUT).map(|c| std::array::from_fn(|k| c[k])).collect())
    })
}

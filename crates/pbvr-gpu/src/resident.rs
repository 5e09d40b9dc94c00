//! What stays on the device between frames and goes up only when it changes:
//! the mesh (points relative to its centre, tetrahedra, per-cell volume and hash
//! word), the field's scalars, the view-independent plan of the frame's plan
//! cache (its cells, and physical mode's τ_max per cell), and the transfer
//! function's tables. Each is keyed by the identity of what it came from, so a
//! camera move uploads none of it; [`Resident::upload`] reports the bytes it
//! wrote.

use crate::device_caps::Gpu;
use crate::error::{bytes, GpuError, Result};
use crate::pool::Pool;
use pbvr_core::backend::{Gradients, Prepared, Scalars, ViewFree};
use pbvr_kernels::lut::TABLE_SIZE;
use wgpu::BufferUsages as U;

/// Identity of the uploaded mesh: its arrays by address and length.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct MeshKey {
    tets: (usize, usize),
    points: (usize, usize),
    ids: Option<(usize, usize)>,
}

/// Identity of the uploaded scalars.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct ScalarsKey {
    /// The scalars' identity (`Scalars::identity`).
    scalars: (usize, usize, bool),
    /// The colour field's, when it is another field.
    color: Option<(usize, usize, bool)>,
    /// Shading's gradients (`Gradients::identity`), when the frame is shaded.
    gradients: Option<(usize, usize, bool)>,
}

/// The device's copy of what a frame draws from, and the keys it was made from.
#[derive(Default)]
pub struct Resident {
    mesh: Option<MeshKey>,
    scalars: Option<ScalarsKey>,
    base: Option<u64>,
    tables: Vec<f32>,
    /// The mesh's centre (points are stored relative to it, in f32).
    pub centre: [f64; 3],
    /// Points of the mesh.
    pub n_points: u32,
    /// Cells of the mesh.
    pub n_cells: u32,
    /// Base cells of the plan cache.
    pub n_base: u32,
    /// Whether the scalars are per cell.
    pub cell_scalars: bool,
    /// Values per point or cell in the scalars buffer: the opacity value, then the colour
    /// value with a separate colour field, then with shading the gradient (3 per point; 12 per
    /// cell: at its 4 vertices).
    pub scal_stride: u32,
    /// Whether a colour value follows each opacity value.
    pub colored: bool,
    /// Where the gradient starts among a point's or cell's values (0: unshaded).
    pub grad_off: u32,
}

/// The largest storage binding a whole-mesh array may take, or the error naming it.
fn fits(gpu: &Gpu, what: String, needed: u64) -> Result<()> {
    fits_limit(what, needed, "max_storage_buffer_binding_size", gpu.binding_limit())
}

/// `needed` bytes of a whole-mesh array within the device limit `limit` of `available` bytes,
/// or the error naming both.
fn fits_limit(what: String, needed: u64, limit: &'static str, available: u64) -> Result<()> {
    if needed > available {
        return Err(GpuError::TooLarge {
            what,
            needed: bytes(needed),
            limit,
            available: bytes(available),
            factor: needed as f64 / available as f64,
            advice: "use --backend cpu for this mesh",
        });
    }
    Ok(())
}

impl Resident {
    /// Uploads what changed since the last frame; returns the bytes written.
    pub fn upload(&mut self, gpu: &Gpu, pool: &mut Pool, r: &Prepared<'_>) -> Result<u64> {
        let d = &gpu.device;
        let q = &gpu.queue;
        let mesh = r.mesh;
        let s = U::STORAGE | U::COPY_DST;
        let mut written = 0u64;
        let key = MeshKey {
            tets: mesh.tets.key(),
            points: (mesh.points.as_ptr() as usize, mesh.points.len()),
            ids: mesh.cell_ids.as_ref().map(|v| (v.as_ptr() as usize, v.len())),
        };
        if self.mesh != Some(key) {
            let (np, nc) = (mesh.points.len() as u64, mesh.tets.len() as u64);
            fits(gpu, format!("the mesh's {np} points"), np * 16)?;
            // (Bound in pieces, so the buffer's own size is the limit; checked before a grid's
            // tetrahedra are listed.)
            fits_limit(format!("the mesh's {nc} tetrahedra"), nc * 16, "max_buffer_size", gpu.caps.max_buffer)?;
            let b = &mesh.bounds;
            self.centre = std::array::from_fn(|k| 0.5 * (b.min[k] + b.max[k]));
            let c = self.centre;
            let pts: Vec<[f32; 4]> = (0..mesh.points.len() as u32)
                .map(|i| {
                    let p = mesh.point(i);
                    [(p[0] - c[0]) as f32, (p[1] - c[1]) as f32, (p[2] - c[2]) as f32, 1.0]
                })
                .collect();
            let info: Vec<[u32; 2]> = (0..mesh.tets.len())
                .map(|i| {
                    let word = mesh.cell_ids.as_ref().map_or(i as u32, |ids| ids[i]);
                    [mesh.volume(i).to_bits(), word]
                })
                .collect();
            q.write_buffer(pool.get(d, "points", np * 16, s), 0, bytemuck::cast_slice(&pts));
            q.write_buffer(pool.get(d, "tets", nc * 16, s), 0, bytemuck::cast_slice(&mesh.tets.to_vec()));
            q.write_buffer(pool.get(d, "cellinfo", nc * 8, s), 0, bytemuck::cast_slice(&info));
            written += np * 16 + nc * 24;
            self.n_points = np as u32;
            self.n_cells = nc as u32;
            self.mesh = Some(key);
        }
        let (values, cell) = match r.scalars {
            Scalars::Point(v) => (v, false),
            Scalars::Cell(v) => (v, true),
        };
        let colors = r.color_scalars.map(|c| match c {
            Scalars::Point(v) | Scalars::Cell(v) => v,
        });
        let gradients = r.shading.map(|s| s.gradients);
        let skey = ScalarsKey {
            scalars: r.scalars.identity(),
            color: r.color_scalars.map(|c| c.identity()),
            gradients: gradients.map(|g| g.identity()),
        };
        if self.scalars != Some(skey) {
            // Each opacity value followed by its colour value (a separate colour field) and its
            // gradient (shading: a point's, or a cell's at its 4 vertices).
            let grad_len = match (gradients, cell) {
                (None, _) => 0,
                (Some(_), false) => 3,
                (Some(_), true) => 12,
            };
            let stride = 1 + colors.is_some() as usize + grad_len;
            let interleaved: Vec<f32>;
            let data: &[f32] = if stride == 1 {
                values
            } else {
                let mut v = Vec::with_capacity(values.len() * stride);
                for (i, &o) in values.iter().enumerate() {
                    v.push(o);
                    if let Some(c) = colors {
                        v.push(c[i]);
                    }
                    match (gradients, cell) {
                        (Some(Gradients::Point(g)), false) => v.extend_from_slice(&g[i]),
                        (Some(g), true) => v.extend(g.at(mesh, i).iter().flatten()),
                        (Some(_), false) => {
                            return Err(GpuError::Core(pbvr_core::Error::Internal(
                                "flat normals of a point field reached the upload (the frame check refuses them)"
                                    .into(),
                            )))
                        }
                        (None, _) => {}
                    }
                }
                interleaved = v;
                &interleaved
            };
            let bytes = data.len() as u64 * 4;
            if !cell {
                fits(gpu, format!("the field's {} point values", data.len()), bytes)?;
            }
            q.write_buffer(pool.get(d, "scalars", bytes, s), 0, bytemuck::cast_slice(data));
            written += bytes;
            self.cell_scalars = cell;
            self.scal_stride = stride as u32;
            self.colored = colors.is_some();
            self.grad_off = if grad_len > 0 { 1 + colors.is_some() as u32 } else { 0 };
            self.scalars = Some(skey);
        }
        let cache = r.cache;
        if self.base != Some(cache.id()) {
            let base: Vec<[u32; 2]> = match cache.view_free() {
                ViewFree::Paper { plan, .. } => plan.cells.iter().map(|&c| [c, 0]).collect(),
                ViewFree::Physical { cells, tau, .. } => {
                    cells.iter().zip(tau).map(|(&c, &t)| [c, (t as f32).to_bits()]).collect()
                }
            };
            fits(gpu, format!("the plan's {} cells", base.len()), base.len() as u64 * 8)?;
            q.write_buffer(pool.get(d, "base", (base.len() as u64 * 8).max(8), s), 0, bytemuck::cast_slice(&base));
            written += base.len() as u64 * 8;
            self.n_base = base.len() as u32;
            self.base = Some(cache.id());
        }
        // The tables: the weight table, then the colours as vec4 (compared by value: a few µs).
        let w = r.weight.values();
        let c = r.colors.values();
        let same = self.tables.len() == TABLE_SIZE * 5
            && self.tables[..TABLE_SIZE].iter().zip(w).all(|(a, b)| a.to_bits() == b[0].to_bits())
            && (0..TABLE_SIZE)
                .all(|i| (0..3).all(|k| self.tables[TABLE_SIZE + 4 * i + k].to_bits() == c[i][k].to_bits()));
        if !same {
            self.tables.clear();
            self.tables.extend(w.iter().map(|x| x[0]));
            for x in c {
                self.tables.extend_from_slice(&[x[0], x[1], x[2], 0.0]);
            }
            q.write_buffer(pool.get(d, "tables", (TABLE_SIZE * 20) as u64, s), 0, bytemuck::cast_slice(&self.tables));
            written += (TABLE_SIZE * 20) as u64;
        }
        Ok(written)
    }

    /// Forgets what was uploaded (the next frame uploads everything).
    pub fn forget(&mut self) {
        *self = Resident::default();
    }
}

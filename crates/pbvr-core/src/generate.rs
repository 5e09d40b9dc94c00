//! Generated meshes: a block of cubes split into Kuhn tetrahedra with analytic
//! fields. Used by the built-in demo, by tests (closed forms) and by the
//! scaling benchmarks (`pbvr gen`). Deterministic: the same arguments give the
//! same mesh.

use crate::error::{Error, Result};
use crate::mesh::{Field, Location, Mesh};

/// Analytic fields the generator can write.
pub const FIELDS: &[&str] = &["marschner_lobb", "gaussians", "linear"];

/// A block `[lo, hi]` of `dims` cubes, each split into 6 tetrahedra.
#[derive(Clone, Copy, Debug)]
pub struct Block {
    /// Cubes along x, y, z.
    pub dims: [usize; 3],
    /// Lowest corner.
    pub lo: [f64; 3],
    /// Highest corner.
    pub hi: [f64; 3],
}

impl Block {
    /// A block in `[-1, 1]³` whose tetrahedron count is as close to `cells`
    /// as whole cube counts allow (within a few percent from 10 k cells up).
    pub fn with_cells(cells: usize) -> Result<Block> {
        if cells == 0 || cells > 2_000_000_000 {
            return Err(Error::Refused(format!("cannot generate {cells} cells (1 ..= 2e9)")));
        }
        let cubes = (cells as f64 / 6.0).max(1.0);
        let n = cubes.cbrt().floor().max(1.0) as usize;
        let mut dims = [n; 3];
        // Grow one axis at a time while that brings the count closer to the target.
        for k in 0..3 {
            let now = (dims[0] * dims[1] * dims[2] * 6) as f64;
            let mut d = dims;
            d[k] += 1;
            let next = (d[0] * d[1] * d[2] * 6) as f64;
            if (next - cells as f64).abs() < (now - cells as f64).abs() {
                dims = d;
            }
        }
        Ok(Block { dims, lo: [-1.0; 3], hi: [1.0; 3] })
    }

    /// Number of tetrahedra the block will have.
    pub fn tetrahedra(&self) -> usize {
        self.dims.iter().product::<usize>() * 6
    }

    /// Builds the mesh with the named analytic fields (see [`FIELDS`]).
    pub fn build(&self, fields: &[&str]) -> Result<Mesh> {
        for f in fields {
            if !FIELDS.contains(f) {
                return Err(Error::invalid(format!("unknown generated field '{f}' (have {})", FIELDS.join(", "))));
            }
        }
        let [nx, ny, nz] = self.dims;
        let (px, py, pz) = (nx + 1, ny + 1, nz + 1);
        let npts = px * py * pz;
        if npts > u32::MAX as usize {
            return Err(Error::Refused("generated mesh has more than 2^32 points".into()));
        }
        let idx = |i: usize, j: usize, k: usize| (i + px * (j + py * k)) as u32;
        let mut points = Vec::with_capacity(npts);
        for k in 0..pz {
            for j in 0..py {
                for i in 0..px {
                    let t = [i as f64 / nx as f64, j as f64 / ny as f64, k as f64 / nz as f64];
                    points.push([0, 1, 2].map(|a| (self.lo[a] + t[a] * (self.hi[a] - self.lo[a])) as f32));
                }
            }
        }
        let mut tets = Vec::with_capacity(self.tetrahedra());
        // Kuhn split: one tetrahedron per axis permutation, walking from corner
        // (0,0,0) to (1,1,1); conforming across neighbouring cubes.
        const PERMS: [([usize; 3], bool); 6] = [
            ([0, 1, 2], true),
            ([1, 2, 0], true),
            ([2, 0, 1], true),
            ([0, 2, 1], false),
            ([2, 1, 0], false),
            ([1, 0, 2], false),
        ];
        for k in 0..nz {
            for j in 0..ny {
                for i in 0..nx {
                    for (perm, even) in PERMS {
                        let mut c = [i, j, k];
                        let mut v = [idx(c[0], c[1], c[2]); 4];
                        for (s, &axis) in perm.iter().enumerate() {
                            c[axis] += 1;
                            v[s + 1] = idx(c[0], c[1], c[2]);
                        }
                        if !even {
                            v.swap(2, 3);
                        }
                        tets.push(v);
                    }
                }
            }
        }
        let fields = fields
            .iter()
            .map(|&name| {
                let vals: Vec<f64> = points.iter().map(|p| analytic(name, p.map(|c| c as f64))).collect();
                Field::from_f64(name, Location::Point, 1, &vals)
            })
            .collect();
        Mesh::new(points, tets, fields)
    }
}

/// Value of an analytic field at `p` (coordinates in the block's frame).
pub fn analytic(name: &str, p: [f64; 3]) -> f64 {
    let [x, y, z] = p;
    match name {
        "linear" => x + 2.0 * y + 3.0 * z,
        "gaussians" => {
            const G: [([f64; 3], f64, f64); 4] = [
                ([0.35, 0.3, 0.2], 0.28, 1.0),
                ([-0.4, -0.25, 0.35], 0.22, 0.8),
                ([-0.2, 0.45, -0.4], 0.3, 0.65),
                ([0.3, -0.45, -0.3], 0.18, 0.9),
            ];
            G.iter()
                .map(|&(c, s, a)| {
                    let r2 = (x - c[0]).powi(2) + (y - c[1]).powi(2) + (z - c[2]).powi(2);
                    a * (-r2 / (2.0 * s * s)).exp()
                })
                .sum()
        }
        // Marschner & Lobb 1994, on [-1, 1]³, f_M = 6, α = 0.25; range [0, 1].
        _ => {
            let (fm, alpha) = (6.0, 0.25);
            let r = (x * x + y * y).sqrt();
            let rho_r = (2.0 * std::f64::consts::PI * fm * (std::f64::consts::FRAC_PI_2 * r).cos()).cos();
            (1.0 - (std::f64::consts::FRAC_PI_2 * z).sin() + alpha * (1.0 + rho_r)) / (2.0 * (1.0 + alpha))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn block_volume_is_exact_and_all_positive() {
        let b = Block { dims: [3, 4, 5], lo: [0.0; 3], hi: [1.0, 2.0, 3.0] };
        let m = b.build(&["linear"]).unwrap();
        assert_eq!(m.tets.len(), 3 * 4 * 5 * 6);
        assert!((m.total_volume - 6.0).abs() < 1e-9, "{}", m.total_volume);
        let expect = 6.0 / m.tets.len() as f64;
        assert!(m.volumes().iter().all(|&v| ((v as f64) - expect).abs() < 1e-6));
    }

    #[test]
    fn cell_count_targets() {
        for n in [10_000, 55_000, 1_000_000, 5_000_000] {
            let b = Block::with_cells(n).unwrap();
            let r = b.tetrahedra() as f64 / n as f64;
            assert!((0.8..1.2).contains(&r), "{n}: {}", b.tetrahedra());
        }
    }
}

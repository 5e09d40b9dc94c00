//! A mesh's tetrahedra ([`Tets`]): a list (read from a file, split from its cells, or given), or
//! derived on the fly from a structured grid's extent ([`GridTets`]) — each voxel's six, in the
//! order and orientation the hexahedron split of the readers gives the same cell written as a
//! `.vtu` hexahedron, so tetrahedron `voxel × 6 + k` is the same four points either way and
//! particles, hashes and pictures agree. A grid's tetrahedra cost 1 bit each (their orientation,
//! and only when it varies) instead of 16 B of connectivity and 4 B of volume.

use rayon::prelude::*;
use std::sync::atomic::{AtomicU64, Ordering};

/// The tetrahedra of a [`crate::Mesh`], each four point indices with positive signed volume.
#[derive(Clone, Debug)]
pub enum Tets {
    /// Stored connectivity.
    List(Vec<[u32; 4]>),
    /// Derived from a structured grid's extent.
    Grid(GridTets),
}

/// Which of a grid's tetrahedra have their last two points swapped (to orient them positively).
#[derive(Clone, Debug, PartialEq)]
enum Flip {
    /// None: the grid's axes are right-handed everywhere.
    None,
    /// All of them (a left-handed grid: a mirrored direction matrix, a decreasing coordinate).
    All,
    /// One bit per tetrahedron (a curvilinear or unevenly ordered grid).
    Bits(Vec<u64>),
}

/// The tetrahedra of a structured grid of `nx × ny × nz` points (i fastest): voxel
/// `ci + cx·(cj + cy·ck)` (cells per axis one fewer than points) holds tetrahedra
/// `6·voxel .. 6·voxel + 6`, each the voxel's corners named by the split's pattern.
#[derive(Clone, Debug)]
pub struct GridTets {
    /// Cells along x and y, and voxels in all.
    cx: u64,
    cy: u64,
    voxels: u64,
    /// Points along x and y.
    nx: u64,
    ny: u64,
    /// Point-index offset of each of a voxel's 8 corners (VTK's hexahedron order) from its
    /// first.
    corner: [u64; 8],
    /// Corner numbers of each of a voxel's 6 tetrahedra.
    pattern: [[u8; 4]; 6],
    flip: Flip,
    /// A number of its own, kept by clones: what caches key a grid's tetrahedra by.
    id: u64,
}

/// The source of [`GridTets`]'s ids (tagged with the top bit, so they never equal an address).
static NEXT_ID: AtomicU64 = AtomicU64::new(1 << 63);

impl GridTets {
    /// The tetrahedra of a grid of `dims` points per axis (each ≥ 2), split into `pattern`
    /// (corner numbers of the hexahedron in VTK's order, the same for every voxel), not yet
    /// oriented.
    pub fn new(dims: [usize; 3], pattern: [[u8; 4]; 6]) -> GridTets {
        let [nx, ny, nz] = dims.map(|n| n as u64);
        let (cx, cy, cz) = (nx - 1, ny - 1, nz - 1);
        GridTets {
            cx,
            cy,
            voxels: cx * cy * cz,
            nx,
            ny,
            corner: GridTets::corners(dims, 0).map(|c| c as u64),
            pattern,
            flip: Flip::None,
            id: NEXT_ID.fetch_add(1, Ordering::Relaxed),
        }
    }

    /// Points along each axis.
    pub fn dims(&self) -> [usize; 3] {
        [self.nx, self.ny, self.voxels / (self.cx * self.cy) + 1].map(|n| n as usize)
    }

    /// Point indices of voxel `v`'s 8 corners in VTK's hexahedron order — (i, j, k),
    /// (i+1, j, k), (i+1, j+1, k), (i, j+1, k), then the same at k+1 — in a grid of `dims` points.
    pub fn corners(dims: [usize; 3], v: usize) -> [usize; 8] {
        let [nx, ny, _] = dims;
        let (cx, cy) = (nx - 1, ny - 1);
        let (i, j, k) = (v % cx, (v / cx) % cy, v / (cx * cy));
        let p = |i: usize, j: usize, k: usize| i + nx * (j + ny * k);
        [
            p(i, j, k),
            p(i + 1, j, k),
            p(i + 1, j + 1, k),
            p(i, j + 1, k),
            p(i, j, k + 1),
            p(i + 1, j, k + 1),
            p(i + 1, j + 1, k + 1),
            p(i, j + 1, k + 1),
        ]
    }

    /// Sets the orientation: tetrahedron `t` has its last two points swapped where bit `t % 64`
    /// of `words[t / 64]` is set (bits past the last tetrahedron clear).
    pub fn orient(&mut self, words: Vec<u64>) {
        let n = self.len();
        debug_assert_eq!(words.len(), n.div_ceil(64));
        let full = |w: usize| if (w + 1) * 64 <= n { u64::MAX } else { (1u64 << (n % 64)) - 1 };
        self.flip = if words.iter().all(|&w| w == 0) {
            Flip::None
        } else if words.iter().enumerate().all(|(i, &w)| w == full(i)) {
            Flip::All
        } else {
            Flip::Bits(words)
        };
    }

    /// Number of tetrahedra (6 per voxel).
    #[inline]
    pub fn len(&self) -> usize {
        (6 * self.voxels) as usize
    }

    /// Whether the grid has no voxel.
    pub fn is_empty(&self) -> bool {
        self.voxels == 0
    }

    /// Tetrahedron `t`'s points, oriented as [`GridTets::orient`] set.
    #[inline]
    pub fn get(&self, t: usize) -> [u32; 4] {
        let t = t as u64;
        let (v, k) = (t / 6, (t % 6) as usize);
        let (ci, r) = (v % self.cx, v / self.cx);
        let (cj, ck) = (r % self.cy, r / self.cy);
        let base = ci + self.nx * (cj + self.ny * ck);
        let p = self.pattern[k];
        let mut out = p.map(|c| (base + self.corner[c as usize]) as u32);
        let flipped = match &self.flip {
            Flip::None => false,
            Flip::All => true,
            Flip::Bits(b) => b[(t / 64) as usize] >> (t % 64) & 1 == 1,
        };
        if flipped {
            out.swap(2, 3);
        }
        out
    }

    /// Bytes held (the orientation bits).
    pub fn memory_bytes(&self) -> usize {
        match &self.flip {
            Flip::Bits(b) => b.len() * 8,
            _ => 0,
        }
    }
}

impl Tets {
    /// Number of tetrahedra.
    #[inline]
    pub fn len(&self) -> usize {
        match self {
            Tets::List(v) => v.len(),
            Tets::Grid(g) => g.len(),
        }
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Tetrahedron `t`'s four point indices (panics past [`Tets::len`], as indexing does).
    #[inline]
    pub fn get(&self, t: usize) -> [u32; 4] {
        match self {
            Tets::List(v) => v[t],
            Tets::Grid(g) => {
                assert!(t < g.len(), "tetrahedron {t} of {}", g.len());
                g.get(t)
            }
        }
    }

    /// The tetrahedra in order.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = [u32; 4]> + '_ {
        (0..self.len()).map(move |t| self.get(t))
    }

    /// The tetrahedra in order, in parallel.
    pub fn par_iter(&self) -> impl IndexedParallelIterator<Item = [u32; 4]> + '_ {
        (0..self.len()).into_par_iter().map(move |t| self.get(t))
    }

    /// Whether the tetrahedra are held (16 bytes each) rather than derived from a grid's extent:
    /// what decides whether an array per tetrahedron or per point costs about what the mesh
    /// does (a list) or many times it (a grid, whose tetrahedra take no memory).
    pub fn is_listed(&self) -> bool {
        matches!(self, Tets::List(_))
    }

    /// The stored list, when there is one.
    pub fn as_slice(&self) -> Option<&[[u32; 4]]> {
        match self {
            Tets::List(v) => Some(v),
            Tets::Grid(_) => None,
        }
    }

    /// Every tetrahedron in a list (a grid's derived: 16 B each).
    pub fn to_vec(&self) -> Vec<[u32; 4]> {
        match self {
            Tets::List(v) => v.clone(),
            Tets::Grid(_) => self.par_iter().collect(),
        }
    }

    /// What caches key these tetrahedra by: the list's address and length, or the grid's own
    /// number and length (unchanged by moves; a different mesh never shares it while both live).
    pub fn key(&self) -> (usize, usize) {
        match self {
            Tets::List(v) => (v.as_ptr() as usize, v.len()),
            Tets::Grid(g) => (g.id as usize, g.len()),
        }
    }

    /// Bytes held.
    pub fn memory_bytes(&self) -> usize {
        match self {
            Tets::List(v) => v.len() * 16,
            Tets::Grid(g) => g.memory_bytes(),
        }
    }
}

impl From<Tets> for Vec<[u32; 4]> {
    fn from(t: Tets) -> Vec<[u32; 4]> {
        match t {
            Tets::List(v) => v,
            Tets::Grid(_) => t.to_vec(),
        }
    }
}

impl<'a> IntoIterator for &'a Tets {
    type Item = [u32; 4];
    type IntoIter = Box<dyn ExactSizeIterator<Item = [u32; 4]> + 'a>;
    fn into_iter(self) -> Self::IntoIter {
        Box::new(self.iter())
    }
}

impl PartialEq for Tets {
    /// The same tetrahedra in the same order, however they are held.
    fn eq(&self, other: &Tets) -> bool {
        match (self, other) {
            (Tets::List(a), Tets::List(b)) => a == b,
            _ => self.len() == other.len() && self.par_iter().zip(other.par_iter()).all(|(a, b)| a == b),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_grid_names_each_voxels_corners() {
        // 3 × 3 × 2 points: voxel 1 is (1, 0, 0); its corner 6 is point (2, 1, 1) = 2 + 3 + 9.
        let g = GridTets::new(
            [3, 3, 2],
            [[0, 4, 5, 6], [0, 4, 6, 7], [0, 1, 2, 6], [0, 1, 6, 5], [0, 3, 7, 6], [0, 3, 6, 2]],
        );
        assert_eq!(g.len(), 4 * 6);
        assert_eq!(g.dims(), [3, 3, 2]);
        assert_eq!(g.get(6), [1, 10, 11, 14]);
        assert_eq!(g.get(6 * 3 + 2), [4, 5, 8, 17]);
        let mut f = g.clone();
        f.orient(vec![1 << 7]);
        assert_eq!(f.get(7), [1, 10, 13, 14]);
        assert_eq!(f.get(6), g.get(6));
        assert!(matches!(f.flip, Flip::Bits(_)));
        f.orient(vec![(1 << 24) - 1]);
        assert_eq!(f.flip, Flip::All);
        assert_eq!(f.get(0), [0, 9, 13, 10]);
        assert_eq!(GridTets::corners([3, 3, 2], 3), [4, 5, 8, 7, 13, 14, 17, 16]);
        assert_eq!(Tets::Grid(g.clone()), Tets::List(Tets::Grid(g).to_vec()));
    }
}

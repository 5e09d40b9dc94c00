//! Structured grids — VTK's image data, rectilinear and curvilinear (structured) grids —
//! as the readers see them: an extent of points, their positions (origin, spacing and
//! direction; three coordinate arrays; or every point given), and the cells between them.
//! Each cell is handed to the mesh assembly as the hexahedron VTK's `cast_to_unstructured_grid`
//! writes (corners (i, j, k), (i+1, j, k), (i+1, j+1, k), (i, j+1, k), then the same at k+1;
//! cells ordered i fastest, then j, then k), so its six tetrahedra, their ids and the pictures
//! are those of the same grid written as a `.vtu` of hexahedra. Cells hidden or duplicated by
//! `vtkGhostType` (and cells touching a hidden point) become empty cells: they draw nothing.
//!
//! The grid stays a grid: its voxels are not listed, and the mesh derives each one's six
//! tetrahedra when asked ([`crate::mesh::GridTets`]), so a 190 M-tetrahedron scan holds its
//! points and scalars and 1 bit a tetrahedron at most. A grid with hidden cells, global cell ids
//! or zero-volume tetrahedra is listed as hexahedra instead (at most [`MAX_GRID_CELLS`]), which
//! the split drops where needed.

use super::raw::{RawField, RawMesh};
use crate::error::{Error, Result};
use crate::mesh::{GridTets, CELL_ID_FIELD};

/// Most cells of a grid listed as hexahedra (one with hidden cells, global ids or zero-volume
/// tetrahedra; each becomes 6 tetrahedra): about 1.6 GiB of assembled mesh at the cap.
pub const MAX_GRID_CELLS: usize = 1 << 24;

/// Most voxels of a grid (kept as one): its 6 tetrahedra each need an id below 2³².
pub const MAX_GRID_VOXELS: usize = u32::MAX as usize / 6;

/// `vtkDataSetAttributes::DUPLICATECELL` and `HIDDENCELL`: cells that are not drawn.
const GHOST_CELL_SKIP: u8 = 1 | 32;
/// `vtkDataSetAttributes::HIDDENPOINT`: a cell touching such a point is not drawn.
const GHOST_POINT_HIDDEN: u8 = 2;

/// The name of VTK's ghost array (not a field to draw).
pub const GHOST_ARRAY: &str = "vtkGhostType";

/// Where a grid's points are.
#[derive(Clone, Debug, PartialEq)]
pub enum Positions {
    /// Image data: `origin + direction · (i·spacing_x, j·spacing_y, k·spacing_z)` for absolute
    /// point indices (i, j, k) of the extent; `direction` row-major (VTK 9's `Direction`).
    Image {
        /// World position of index (0, 0, 0).
        origin: [f64; 3],
        /// Spacing along each index axis.
        spacing: [f64; 3],
        /// Orientation matrix, row-major.
        direction: [f64; 9],
    },
    /// Rectilinear grid: one coordinate array per axis (lengths the extent's point counts).
    Rectilinear([Vec<f64>; 3]),
    /// Curvilinear grid: every point, i fastest.
    Points(Vec<[f64; 3]>),
}

/// A structured grid piece.
#[derive(Clone, Debug)]
pub struct Grid {
    /// Point index extent: x0, x1, y0, y1, z0, z1 (inclusive).
    pub extent: [i64; 6],
    /// Where the points are.
    pub positions: Positions,
}

impl Grid {
    /// Points along each axis.
    pub fn dims(&self) -> [usize; 3] {
        dims_of(&self.extent)
    }

    /// Points of the piece.
    pub fn n_points(&self) -> usize {
        self.dims().iter().product()
    }

    /// Cells of the piece (each axis with points − 1 cells; 0 when an axis has one point).
    pub fn n_cells(&self) -> usize {
        cells_of(self.dims())
    }

    /// Checks the extent (a volume, at most [`MAX_GRID_VOXELS`] cells); the error names `file`.
    pub fn check_extent(&self, file: &str) -> Result<()> {
        let e = self.extent;
        if (0..3).any(|a| e[2 * a + 1] < e[2 * a]) {
            return Err(Error::parse(file, "Extent", format!("empty extent {e:?} (each axis needs max ≥ min)")));
        }
        let d = self.dims();
        if d.iter().any(|&n| n < 2) {
            return Err(Error::parse(
                file,
                "Extent",
                format!(
                    "a {}x{}x{} grid has no volume cells (one axis has a single point): pbvr draws 3-D cells",
                    d[0], d[1], d[2]
                ),
            ));
        }
        let cells = self.n_cells();
        if cells > MAX_GRID_VOXELS || self.n_points() > u32::MAX as usize {
            return Err(Error::Refused(format!(
                "{file}: a {}x{}x{} grid has {cells} cells; pbvr takes at most {MAX_GRID_VOXELS} (6 tetrahedra \
                 each, ids below 2^32) and 2^32 points: crop or subsample it (ParaView's Extract Subset, \
                 vtkExtractVOI)",
                d[0], d[1], d[2]
            )));
        }
        Ok(())
    }

    /// Checks the extent and the positions against each other; the error names `file`.
    pub fn check(&self, file: &str) -> Result<()> {
        self.check_extent(file)?;
        let d = self.dims();
        match &self.positions {
            Positions::Image { origin, spacing, direction } => {
                if !origin.iter().chain(spacing).chain(direction).all(|v| v.is_finite()) {
                    return Err(Error::parse(file, "ImageData", "Origin, Spacing or Direction is not finite"));
                }
            }
            Positions::Rectilinear(c) => {
                for (a, (v, &n)) in c.iter().zip(&d).enumerate() {
                    if v.len() != n {
                        let axis = ["x", "y", "z"][a];
                        return Err(Error::parse(
                            file,
                            "Coordinates",
                            format!("{axis} coordinates: {} values for {n} points of the extent", v.len()),
                        ));
                    }
                }
            }
            Positions::Points(p) => {
                if p.len() != self.n_points() {
                    return Err(Error::parse(
                        file,
                        "Points",
                        format!("{} points for the extent's {}", p.len(), self.n_points()),
                    ));
                }
            }
        }
        Ok(())
    }

    /// Point `n` of the piece (i fastest, then j, then k; below [`Grid::n_points`]).
    pub fn point_at(&self, n: usize) -> [f64; 3] {
        let [nx, ny, _] = self.dims();
        let (i, j, k) = (n % nx, (n / nx) % ny, n / (nx * ny));
        let e = self.extent;
        match &self.positions {
            Positions::Points(p) => p[n],
            Positions::Rectilinear([x, y, z]) => [x[i], y[j], z[k]],
            Positions::Image { origin, spacing, direction: m } => {
                let ijk = [(e[0] + i as i64) as f64, (e[2] + j as i64) as f64, (e[4] + k as i64) as f64];
                let s = [ijk[0] * spacing[0], ijk[1] * spacing[1], ijk[2] * spacing[2]];
                std::array::from_fn(|r| origin[r] + m[3 * r] * s[0] + m[3 * r + 1] * s[1] + m[3 * r + 2] * s[2])
            }
        }
    }

    /// The piece as the mesh assembly takes it: the grid itself ([`RawMesh::grid`]) and the
    /// fields (the ghost array itself left out); or, when `vtkGhostType` hides or duplicates a
    /// cell (or hides one of its points) or the cells carry global ids, its points and one
    /// hexahedron per cell (an empty cell for a hidden one).
    pub fn into_raw(self, file: &str, point_fields: Vec<RawField>, cell_fields: Vec<RawField>) -> Result<RawMesh> {
        self.check(file)?;
        let dims @ [nx, ny, nz] = self.dims();
        let ghost = |fields: &[RawField], n: usize| -> Option<Vec<u8>> {
            let f = fields.iter().find(|f| f.name == GHOST_ARRAY && f.components == 1 && f.values.len() == n)?;
            Some(f.values.iter().map(|&v| v as u8).collect())
        };
        let cell_ghost = ghost(&cell_fields, self.n_cells());
        let point_ghost = ghost(&point_fields, self.n_points());
        let n = self.n_cells();
        let skip = |c: usize, v: &[usize; 8]| {
            cell_ghost.as_ref().is_some_and(|g| g[c] & GHOST_CELL_SKIP != 0)
                || point_ghost.as_ref().is_some_and(|g| v.iter().any(|&q| g[q] & GHOST_POINT_HIDDEN != 0))
        };
        let any_hidden =
            (cell_ghost.is_some() || point_ghost.is_some()) && (0..n).any(|c| skip(c, &GridTets::corners(dims, c)));
        let keep = |f: Vec<RawField>| f.into_iter().filter(|f| f.name != GHOST_ARRAY).collect();
        let ids = cell_fields.iter().any(|f| f.name == CELL_ID_FIELD);
        if !any_hidden && !ids {
            let (points, positions) = match self.positions {
                Positions::Points(p) => (p, Positions::Points(Vec::new())),
                other => (Vec::new(), other),
            };
            return Ok(RawMesh {
                points,
                point_fields: keep(point_fields),
                cell_fields: keep(cell_fields),
                notes: vec![format!(
                    "structured grid {nx}x{ny}x{nz}: {n} cells kept as a grid (6 tetrahedra each, derived when needed)"
                )],
                file: file.into(),
                grid: Some(Grid { extent: self.extent, positions }),
                ..RawMesh::default()
            });
        }
        if n > MAX_GRID_CELLS {
            return Err(Error::Refused(format!(
                "{file}: a {nx}x{ny}x{nz} grid with hidden cells or global cell ids is listed as hexahedra, at most \
                 {MAX_GRID_CELLS} cells; it has {n}: crop or subsample it (ParaView's Extract Subset, vtkExtractVOI)"
            )));
        }
        let mut connectivity = Vec::with_capacity(8 * n);
        let mut offsets = Vec::with_capacity(n);
        let mut types = Vec::with_capacity(n);
        let mut hidden = 0usize;
        for c in 0..n {
            let v = GridTets::corners(dims, c);
            if skip(c, &v) {
                hidden += 1;
                types.push(0);
            } else {
                connectivity.extend(v.iter().map(|&q| q as i64));
                types.push(12);
            }
            offsets.push(connectivity.len());
        }
        let mut notes = vec![format!("structured grid {nx}x{ny}x{nz}: {n} cells as hexahedra")];
        if hidden > 0 {
            notes.push(format!("{hidden} cells hidden by {GHOST_ARRAY} (not drawn)"));
        }
        Ok(RawMesh {
            points: (0..self.n_points()).map(|i| self.point_at(i)).collect(),
            connectivity,
            offsets,
            types,
            point_fields: keep(point_fields),
            cell_fields: keep(cell_fields),
            notes,
            file: file.into(),
            grid: None,
        })
    }
}

/// Points along each axis of an extent (x0, x1, y0, y1, z0, z1, inclusive).
pub fn dims_of(extent: &[i64; 6]) -> [usize; 3] {
    [0, 1, 2].map(|a| (extent[2 * a + 1] - extent[2 * a] + 1).max(0) as usize)
}

/// Cells between `dims` points along each axis.
pub fn cells_of(dims: [usize; 3]) -> usize {
    dims.iter().map(|&n| n.saturating_sub(1)).product()
}

/// A piece of a parallel grid as read: the grid and its point and cell fields.
pub type GridPiece = (Grid, Vec<RawField>, Vec<RawField>);

/// The pieces of a parallel grid (`.pvti`, `.pvtr`, `.pvts`) put together into one grid over the
/// union of their extents, each point and cell at its index there (as VTK's parallel readers
/// assemble them: points the pieces share are one point, pieces that overlap write the same
/// values, and every cell has the id it has in the whole grid). Cells no piece covers are
/// hidden. The fields are those of the first piece; the others must have them too.
pub fn assemble(file: &str, pieces: Vec<GridPiece>) -> Result<GridPiece> {
    let mut pieces = pieces;
    if pieces.len() == 1 {
        if let Some(one) = pieces.pop() {
            return Ok(one);
        }
    }
    let Some(first) = pieces.first() else { return Err(Error::parse(file, "Piece", "no pieces")) };
    let mut w = first.0.extent;
    for (g, _, _) in &pieces {
        for a in 0..3 {
            w[2 * a] = w[2 * a].min(g.extent[2 * a]);
            w[2 * a + 1] = w[2 * a + 1].max(g.extent[2 * a + 1]);
        }
    }
    let whole = Grid { extent: w, positions: first.0.positions.clone() };
    let [nx, ny, nz] = whole.dims();
    whole.check_extent(file)?;
    let (np, nc) = (whole.n_points(), whole.n_cells());
    let [cx, cy, _] = [nx - 1, ny - 1, nz - 1];
    let mut points = vec![[0.0f64; 3]; if matches!(whole.positions, Positions::Points(_)) { np } else { 0 }];
    let mut coords: [Vec<f64>; 3] = [vec![0.0; nx], vec![0.0; ny], vec![0.0; nz]];
    let new_fields = |f: &[RawField], n: usize| -> Vec<RawField> {
        f.iter()
            .map(|f| RawField { name: f.name.clone(), components: f.components, values: vec![0.0; n * f.components] })
            .collect()
    };
    let (mut pf, mut cf) = (new_fields(&first.1, np), new_fields(&first.2, nc));
    let mut covered = vec![false; nc];
    for (g, gp, gc) in &pieces {
        g.check(file)?;
        let [px, py, pz] = g.dims();
        let o = [g.extent[0] - w[0], g.extent[2] - w[2], g.extent[4] - w[4]].map(|v| v as usize);
        let wp = |i: usize, j: usize, k: usize| (o[0] + i) + nx * ((o[1] + j) + ny * (o[2] + k));
        let wc = |i: usize, j: usize, k: usize| (o[0] + i) + cx * ((o[1] + j) + cy * (o[2] + k));
        // This piece's array for each of the whole grid's, found once.
        let sources = |dst: &[RawField], src: &[RawField]| -> Result<Vec<usize>> {
            dst.iter()
                .map(|d| {
                    src.iter().position(|s| s.name == d.name && s.components == d.components).ok_or_else(|| {
                        Error::parse(file, "Piece", format!("a piece lacks the array '{}' of the first", d.name))
                    })
                })
                .collect()
        };
        let (ps, cs) = (sources(&pf, gp)?, sources(&cf, gc)?);
        let copy = |dst: &mut [RawField], src: &[RawField], which: &[usize], from: usize, to: usize| {
            for (d, &w) in dst.iter_mut().zip(which) {
                let (s, n) = (&src[w], d.components);
                d.values[to * n..(to + 1) * n].copy_from_slice(&s.values[from * n..(from + 1) * n]);
            }
        };
        match &g.positions {
            Positions::Rectilinear(c) => {
                for (a, (dst, src)) in coords.iter_mut().zip(c).enumerate() {
                    dst[o[a]..o[a] + src.len()].copy_from_slice(src);
                }
            }
            Positions::Points(p) => {
                for k in 0..pz {
                    for j in 0..py {
                        for i in 0..px {
                            points[wp(i, j, k)] = p[i + px * (j + py * k)];
                        }
                    }
                }
            }
            Positions::Image { .. } => {}
        }
        for k in 0..pz {
            for j in 0..py {
                for i in 0..px {
                    copy(&mut pf, gp, &ps, i + px * (j + py * k), wp(i, j, k));
                }
            }
        }
        for k in 0..pz - 1 {
            for j in 0..py - 1 {
                for i in 0..px - 1 {
                    let c = wc(i, j, k);
                    copy(&mut cf, gc, &cs, i + (px - 1) * (j + (py - 1) * k), c);
                    covered[c] = true;
                }
            }
        }
    }
    let positions = match whole.positions {
        Positions::Image { .. } => whole.positions,
        Positions::Rectilinear(_) => Positions::Rectilinear(coords),
        Positions::Points(_) => Positions::Points(points),
    };
    // Cells no piece covers are hidden (the ghost array, as VTK would mark them).
    if covered.iter().any(|c| !c) {
        let ghost = covered.iter().map(|&c| if c { 0.0 } else { 32.0 }).collect();
        cf.retain(|f| f.name != GHOST_ARRAY);
        cf.push(RawField { name: GHOST_ARRAY.into(), components: 1, values: ghost });
    }
    Ok((Grid { extent: w, positions }, pf, cf))
}

/// Exactly `N` numbers of an attribute: `Extent`/`WholeExtent` (six `i64`), `Origin`, `Spacing`
/// or `Direction` (`f64`).
pub fn parse_numbers<T: std::str::FromStr, const N: usize>(text: &str) -> Option<[T; N]> {
    let v: Vec<T> = text.split_ascii_whitespace().map(|t| t.parse().ok()).collect::<Option<_>>()?;
    v.try_into().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_image_becomes_hexahedra_in_vtk_order() {
        let g = Grid {
            extent: [1, 3, 0, 1, 0, 1],
            positions: Positions::Image {
                origin: [10.0, 0.0, 0.0],
                spacing: [0.5, 2.0, 1.0],
                direction: [0.0, -1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0],
            },
        };
        assert_eq!((g.dims(), g.n_points(), g.n_cells()), ([3, 2, 2], 12, 2));
        let ghost = RawField { name: GHOST_ARRAY.into(), components: 1, values: vec![0.0, 32.0] };
        let r = g.into_raw("t.vti", vec![], vec![ghost]).unwrap();
        // Index (1, 0, 0) → origin + D·(0.5, 0, 0) = (10, 0.5, 0); (1, 1, 0) → (10 − 2, 0.5, 0).
        assert_eq!(r.points[0], [10.0, 0.5, 0.0]);
        assert_eq!(r.points[3], [8.0, 0.5, 0.0]);
        assert_eq!(&r.connectivity[..8], &[0, 1, 4, 3, 6, 7, 10, 9]);
        assert_eq!((r.types.clone(), r.offsets.clone()), (vec![12, 0], vec![8, 8]));
        assert!(r.cell_fields.is_empty(), "the ghost array is not a field");
        let flat = Grid { extent: [0, 3, 0, 3, 0, 0], positions: Positions::Points(vec![[0.0; 3]; 16]) };
        assert!(flat.into_raw("f.vts", vec![], vec![]).unwrap_err().to_string().contains("no volume cells"));
        let bad = Grid {
            extent: [0, 1, 0, 1, 0, 1],
            positions: Positions::Rectilinear([vec![0.0, 1.0], vec![0.0], vec![0.0, 1.0]]),
        };
        assert!(bad.into_raw("b.vtr", vec![], vec![]).unwrap_err().to_string().contains("y coordinates"));
        assert_eq!(parse_numbers::<i64, 6>("0 4 0 3 -1 2"), Some([0, 4, 0, 3, -1, 2]));
        assert_eq!(parse_numbers::<f64, 3>("1 2.5 -3e1"), Some([1.0, 2.5, -30.0]));
        assert_eq!(parse_numbers::<f64, 3>("1 2"), None);
    }

    /// The grid as hexahedra listed in a `.vtu` (VTK's order), through the general split.
    fn as_hexahedra(g: &Grid, field: &RawField, cells: &RawField) -> crate::io::Loaded {
        let dims = g.dims();
        let n = g.n_cells();
        let raw = RawMesh {
            points: (0..g.n_points()).map(|i| g.point_at(i)).collect(),
            connectivity: (0..n).flat_map(|c| GridTets::corners(dims, c)).map(|q| q as i64).collect(),
            offsets: (1..=n).map(|c| 8 * c).collect(),
            types: vec![12; n],
            point_fields: vec![field.clone()],
            cell_fields: vec![cells.clone()],
            file: "hex.vtu".into(),
            ..RawMesh::default()
        };
        crate::io::raw::assemble(raw).unwrap()
    }

    #[test]
    fn a_grid_kept_as_one_is_the_grid_listed_as_hexahedra() {
        let (nx, ny, nz) = (5usize, 4usize, 3usize);
        let bend = |i: usize, j: usize, k: usize| {
            let (a, r) = (0.3 * i as f64, 2.0 + j as f64 * 0.5);
            [r * a.cos(), r * a.sin(), k as f64 * 0.7 + 0.05 * (i * j) as f64]
        };
        let grids = [
            // A mirrored direction matrix (every tetrahedron turned) and an offset extent.
            Positions::Image {
                origin: [1.0, -2.0, 0.5],
                spacing: [0.5, 0.25, 1.5],
                direction: [0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0],
            },
            // Uneven spacing, one axis decreasing.
            Positions::Rectilinear([vec![0.0, 0.1, 0.5, 0.6, 2.0], vec![3.0, 2.0, 1.5, 0.0], vec![0.0, 0.2, 1.0]]),
            // A bent block (curvilinear).
            Positions::Points((0..nx * ny * nz).map(|n| bend(n % nx, (n / nx) % ny, n / (nx * ny))).collect()),
        ];
        for (gi, positions) in grids.into_iter().enumerate() {
            let extent = if gi == 0 { [2, 6, -1, 2, 0, 2] } else { [0, 4, 0, 3, 0, 2] };
            let g = Grid { extent, positions };
            let np = g.n_points();
            let field = RawField {
                name: "s".into(),
                components: 1,
                values: (0..np).map(|i| ((i * 7919) % 97) as f64 * 0.5).collect(),
            };
            let cells =
                RawField { name: "c".into(), components: 2, values: (0..2 * g.n_cells()).map(|v| v as f64).collect() };
            let hex = as_hexahedra(&g, &field, &cells);
            let raw = g.into_raw("g.vti", vec![field], vec![cells]).unwrap();
            assert!(raw.grid.is_some() && raw.connectivity.is_empty(), "grid {gi} is kept as a grid");
            let kept = crate::io::raw::assemble(raw).unwrap();
            assert!(matches!(kept.mesh.tets, crate::mesh::Tets::Grid(_)), "grid {gi}");
            let (a, b) = (&kept.mesh, &hex.mesh);
            assert_eq!(a.points, b.points, "grid {gi}: points");
            assert_eq!(a.tets.to_vec(), b.tets.to_vec(), "grid {gi}: tetrahedra");
            assert_eq!(a.volumes(), b.volumes(), "grid {gi}: volumes");
            assert_eq!(a.total_volume.to_bits(), b.total_volume.to_bits(), "grid {gi}: total volume");
            assert_eq!(a.bounds, b.bounds, "grid {gi}: bounds");
            assert_eq!(a.cell_ids, b.cell_ids, "grid {gi}: ids");
            for (fa, fb) in a.fields.iter().zip(&b.fields) {
                assert_eq!((&fa.name, fa.location, &fa.values), (&fb.name, fb.location, &fb.values), "grid {gi}");
                assert_eq!((fa.min, fa.max), (fb.min, fb.max), "grid {gi}");
            }
            assert_eq!(a.fields.len(), b.fields.len());
            assert_eq!(kept.report.cells_in, hex.report.cells_in, "grid {gi}: cells in");
        }
    }

    #[test]
    fn a_grid_with_a_flat_cell_is_split_as_hexahedra() {
        // Two x-planes at the same place: the first column of voxels has no volume.
        let g = Grid {
            extent: [0, 2, 0, 1, 0, 1],
            positions: Positions::Rectilinear([vec![0.0, 0.0, 1.0], vec![0.0, 1.0], vec![0.0, 1.0]]),
        };
        let l = crate::io::raw::assemble(g.into_raw("flat.vtr", vec![], vec![]).unwrap()).unwrap();
        assert!(matches!(l.mesh.tets, crate::mesh::Tets::List(_)));
        assert_eq!((l.mesh.tets.len(), l.report.degenerate_dropped), (6, 6));
        assert!((l.mesh.total_volume - 1.0).abs() < 1e-12);
    }
}

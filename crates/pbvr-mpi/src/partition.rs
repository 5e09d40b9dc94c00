//! Spatial partitions of a mesh: recursive coordinate bisection of the cell centroids into K
//! parts of nearly equal cell counts (each split along the longest axis of the part's
//! centroid box, at the cell count proportional to the parts on each side), and the pieces
//! themselves: sub-meshes that keep their cells' global ids and the whole mesh's bounds.
//! Deterministic: ties in a coordinate are broken by cell index.

use pbvr_core::{Aabb, Field, Location, Mesh, Result};

/// The centroid of tetrahedron `c`.
fn centroid(mesh: &Mesh, c: usize) -> [f64; 3] {
    let t = mesh.tets.get(c);
    let mut s = [0.0; 3];
    for &i in &t {
        let p = mesh.point(i);
        for k in 0..3 {
            s[k] += 0.25 * p[k];
        }
    }
    s
}

/// The part (0..k) of every cell of `mesh`: recursive coordinate bisection of the centroids.
/// `k` = 0 is taken as 1.
pub fn bisect(mesh: &Mesh, k: usize) -> Vec<u32> {
    let k = k.max(1);
    let cents: Vec<[f64; 3]> = (0..mesh.tets.len()).map(|c| centroid(mesh, c)).collect();
    let mut order: Vec<u32> = (0..mesh.tets.len() as u32).collect();
    let mut part = vec![0u32; mesh.tets.len()];
    split(&cents, &mut order, 0, k, &mut part);
    part
}

fn split(cents: &[[f64; 3]], cells: &mut [u32], first: usize, k: usize, part: &mut [u32]) {
    if k == 1 || cells.len() <= 1 {
        for &c in cells.iter() {
            part[c as usize] = first as u32;
        }
        return;
    }
    let mut b = Aabb::EMPTY;
    for &c in cells.iter() {
        b.include(cents[c as usize]);
    }
    let axis = (0..3).fold(0, |a, x| if b.max[x] - b.min[x] > b.max[a] - b.min[a] { x } else { a });
    let kl = k / 2;
    let at = cells.len() * kl / k;
    let key = |c: &u32| (cents[*c as usize][axis], *c);
    cells.select_nth_unstable_by(at.min(cells.len() - 1), |a, b| {
        key(a).partial_cmp(&key(b)).unwrap_or(std::cmp::Ordering::Equal)
    });
    let (lo, hi) = cells.split_at_mut(at);
    split(cents, lo, first, kl, part);
    split(cents, hi, first + kl, k - kl, part);
}

/// The piece of `mesh` made of `cells` (indices, ascending): its points (in ascending original
/// order), cells, point and cell fields, the cells' global ids ([`Mesh::cell_id`]), and the
/// whole mesh's bounds (so every piece fits the camera's clipping range to the same box).
pub fn piece(mesh: &Mesh, cells: &[u32]) -> Result<Mesh> {
    let mut map = vec![u32::MAX; mesh.points.len()];
    for &c in cells {
        for &i in &mesh.tets.get(c as usize) {
            map[i as usize] = 0;
        }
    }
    let mut used = Vec::new();
    for (i, m) in map.iter_mut().enumerate() {
        if *m == 0 {
            *m = used.len() as u32;
            used.push(i as u32);
        }
    }
    let points: Vec<[f32; 3]> = used.iter().map(|&i| mesh.points[i as usize]).collect();
    let tets: Vec<[u32; 4]> = cells.iter().map(|&c| mesh.tets.get(c as usize).map(|i| map[i as usize])).collect();
    let fields = mesh
        .fields
        .iter()
        .map(|f| {
            let n = f.components.max(1);
            let rows: Vec<f64> = match f.location {
                Location::Point => used
                    .iter()
                    .flat_map(|&i| &f.values[i as usize * n..(i as usize + 1) * n])
                    .map(|&v| v as f64)
                    .collect(),
                Location::Cell => cells
                    .iter()
                    .flat_map(|&c| &f.values[c as usize * n..(c as usize + 1) * n])
                    .map(|&v| v as f64)
                    .collect(),
            };
            Field::from_f64(&f.name, f.location, f.components, &rows)
        })
        .collect();
    let mut out = Mesh::new(points, tets, fields)?;
    out.bounds = mesh.bounds;
    out.cell_ids = Some(cells.iter().map(|&c| mesh.cell_id(c as usize)).collect());
    Ok(out)
}

/// The `k` pieces of `mesh` by [`bisect`] (piece i holds part i's cells in ascending order).
pub fn pieces(mesh: &Mesh, k: usize) -> Result<Vec<Mesh>> {
    let part = bisect(mesh, k);
    let mut lists = vec![Vec::new(); k.max(1)];
    for (c, &p) in part.iter().enumerate() {
        lists[p as usize].push(c as u32);
    }
    lists.iter().map(|cells| piece(mesh, cells)).collect()
}

/// Piece `r` of `k` of `mesh` (what rank `r` of `k` keeps of a file every rank reads).
pub fn slice(mesh: &Mesh, r: usize, k: usize) -> Result<Mesh> {
    let part = bisect(mesh, k);
    let cells: Vec<u32> = (0..mesh.tets.len() as u32).filter(|&c| part[c as usize] as usize == r).collect();
    piece(mesh, &cells)
}

/// Writes `pieces` as `OUT.pvtu` and its pieces `OUT_0.vtu`, `OUT_1.vtu`, ... beside it (binary
/// VTU, with the global cell id array [`pbvr_core::CELL_ID_FIELD`]). Returns the piece paths.
pub fn write_pvtu(out: &std::path::Path, pieces: &[Mesh]) -> Result<Vec<std::path::PathBuf>> {
    let io = |e| pbvr_core::Error::Io { path: out.to_path_buf(), source: e };
    let stem = out.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "mesh".into());
    let dir = out.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(std::path::Path::new("."));
    let esc = |s: &str| s.replace('&', "&amp;").replace('"', "&quot;").replace('<', "&lt;");
    let mut xml = String::from(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"PUnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n  <PUnstructuredGrid GhostLevel=\"0\">\n",
    );
    let first = pieces.first();
    for (loc, tag) in [(Location::Point, "PPointData"), (Location::Cell, "PCellData")] {
        xml.push_str(&format!("    <{tag}>\n"));
        for f in first.iter().flat_map(|m| m.fields.iter()).filter(|f| f.location == loc) {
            xml.push_str(&format!(
                "      <PDataArray type=\"Float32\" Name=\"{}\" NumberOfComponents=\"{}\"/>\n",
                esc(&f.name),
                f.components
            ));
        }
        if loc == Location::Cell {
            xml.push_str(&format!("      <PDataArray type=\"UInt32\" Name=\"{}\"/>\n", pbvr_core::CELL_ID_FIELD));
        }
        xml.push_str(&format!("    </{tag}>\n"));
    }
    xml.push_str("    <PPoints>\n      <PDataArray type=\"Float32\" NumberOfComponents=\"3\"/>\n    </PPoints>\n");
    let mut paths = Vec::new();
    for (i, p) in pieces.iter().enumerate() {
        let name = format!("{stem}_{i}.vtu");
        let path = dir.join(&name);
        pbvr_core::io::write_vtu(&path, p)?;
        xml.push_str(&format!("    <Piece Source=\"{}\"/>\n", esc(&name)));
        paths.push(path);
    }
    xml.push_str("  </PUnstructuredGrid>\n</VTKFile>\n");
    std::fs::write(out, xml).map_err(io)?;
    Ok(paths)
}

/// The union of `bounds` (the global box of the pieces).
pub fn union(bounds: &[Aabb]) -> Aabb {
    let mut b = Aabb::EMPTY;
    for x in bounds {
        b.include(x.min);
        b.include(x.max);
    }
    b
}

#[cfg(test)]
mod tests {
    use super::*;
    use pbvr_core::generate::Block;

    #[test]
    fn bisection_is_balanced_and_pieces_keep_ids_fields_and_bounds() {
        let mesh = Block { dims: [6, 5, 4], lo: [-1.0; 3], hi: [1.0, 2.0, 0.5] }.build(&["linear"]).unwrap();
        let n = mesh.tets.len();
        for k in [1usize, 2, 3, 4, 7] {
            let part = bisect(&mesh, k);
            let mut counts = vec![0usize; k];
            for &p in &part {
                counts[p as usize] += 1;
            }
            let (lo, hi) = (counts.iter().min().unwrap(), counts.iter().max().unwrap());
            assert!(hi - lo <= k, "k = {k}: {counts:?}");
            let ps = pieces(&mesh, k).unwrap();
            let mut seen = vec![false; n];
            for p in &ps {
                assert_eq!(p.bounds, mesh.bounds);
                let ids = p.cell_ids.as_ref().unwrap();
                for (t, &id) in ids.iter().enumerate() {
                    assert!(!seen[id as usize], "cell {id} in two pieces");
                    seen[id as usize] = true;
                    // The same corners, in the same order, and the same field values.
                    let a = p.tets.get(t).map(|i| p.points[i as usize]);
                    let b = mesh.tets.get(id as usize).map(|i| mesh.points[i as usize]);
                    assert_eq!(a, b);
                    assert_eq!(p.volume(t), mesh.volume(id as usize));
                    let (fa, fb) = (&p.fields[0].values, &mesh.fields[0].values);
                    assert_eq!(
                        p.tets.get(t).map(|i| fa[i as usize]),
                        mesh.tets.get(id as usize).map(|i| fb[i as usize])
                    );
                }
            }
            assert!(seen.iter().all(|&s| s), "every cell in a piece");
        }
    }
}

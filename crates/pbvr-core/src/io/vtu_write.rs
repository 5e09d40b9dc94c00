//! Binary VTU writer: appended raw data, zlib-compressed blocks, UInt64
//! headers, Float32 points and fields, Int32 connectivity (Int64 beyond 2^31
//! values) and Int64 offsets — the layout of `fighter.vtu`; a mesh's global cell ids go in
//! as the UInt32 cell array [`crate::CELL_ID_FIELD`]. Used by `pbvr gen` and `pbvr partition`.

use crate::error::{Error, Result};
use crate::mesh::{Location, Mesh};
use rayon::prelude::*;
use std::io::Write;
use std::path::Path;

const BLOCK: usize = 1 << 15;

/// One compressed array: UInt64 header (blocks, block size, last size, sizes) + blocks.
fn pack(data: &[u8]) -> Vec<u8> {
    let blocks: Vec<Vec<u8>> = data
        .par_chunks(BLOCK)
        .map(|c| {
            let mut e = flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::fast());
            // Writing to a Vec cannot fail.
            let _ = e.write_all(c);
            e.finish().unwrap_or_default()
        })
        .collect();
    let last = if data.is_empty() { 0 } else { data.len() - (blocks.len() - 1) * BLOCK };
    let mut out = Vec::new();
    for v in [blocks.len(), BLOCK, if last == BLOCK { 0 } else { last }] {
        out.extend_from_slice(&(v as u64).to_le_bytes());
    }
    for b in &blocks {
        out.extend_from_slice(&(b.len() as u64).to_le_bytes());
    }
    for b in &blocks {
        out.extend_from_slice(b);
    }
    out
}

fn bytes_f32(v: impl Iterator<Item = f32>) -> Vec<u8> {
    v.flat_map(|x| x.to_le_bytes()).collect()
}

/// Writes `mesh` (tetrahedra, point and cell fields) as a binary VTU file.
pub fn write_vtu(path: &Path, mesh: &Mesh) -> Result<()> {
    let io = |e| Error::Io { path: path.to_path_buf(), source: e };
    let mut arrays: Vec<(String, Vec<u8>)> = Vec::new();
    let mut xml = String::new();
    xml.push_str("<?xml version=\"1.0\"?>\n<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\" compressor=\"vtkZLibDataCompressor\">\n  <UnstructuredGrid>\n");
    xml.push_str(&format!(
        "    <Piece NumberOfPoints=\"{}\" NumberOfCells=\"{}\">\n",
        mesh.points.len(),
        mesh.tets.len()
    ));
    let mut offset = 0usize;
    let mut add = |xml: &mut String, head: String, data: Vec<u8>| {
        let packed = pack(&data);
        xml.push_str(&format!("{head} format=\"appended\" offset=\"{offset}\"/>\n"));
        offset += packed.len();
        arrays.push((String::new(), packed));
    };
    for (loc, tag) in [(Location::Point, "PointData"), (Location::Cell, "CellData")] {
        xml.push_str(&format!("      <{tag}>\n"));
        for f in mesh.fields.iter().filter(|f| f.location == loc) {
            let name = f.name.replace('&', "&amp;").replace('"', "&quot;").replace('<', "&lt;");
            add(
                &mut xml,
                format!("        <DataArray type=\"Float32\" Name=\"{name}\" NumberOfComponents=\"{}\"", f.components),
                bytes_f32(f.values.iter().copied()),
            );
        }
        if let (Location::Cell, Some(ids)) = (loc, &mesh.cell_ids) {
            add(
                &mut xml,
                format!(
                    "        <DataArray type=\"UInt32\" Name=\"{}\" NumberOfComponents=\"1\"",
                    crate::mesh::CELL_ID_FIELD
                ),
                ids.iter().flat_map(|i| i.to_le_bytes()).collect(),
            );
        }
        xml.push_str(&format!("      </{tag}>\n"));
    }
    xml.push_str("      <Points>\n");
    add(
        &mut xml,
        "        <DataArray type=\"Float32\" Name=\"Points\" NumberOfComponents=\"3\"".into(),
        bytes_f32(mesh.points.iter().flatten().copied()),
    );
    xml.push_str("      </Points>\n      <Cells>\n");
    let n = mesh.tets.len();
    let (cty, conn): (&str, Vec<u8>) = if n * 4 < i32::MAX as usize {
        ("Int32", mesh.tets.iter().flatten().flat_map(|i| (i as i32).to_le_bytes()).collect())
    } else {
        ("Int64", mesh.tets.iter().flatten().flat_map(|i| (i as i64).to_le_bytes()).collect())
    };
    add(&mut xml, format!("        <DataArray type=\"{cty}\" Name=\"connectivity\""), conn);
    add(
        &mut xml,
        "        <DataArray type=\"Int64\" Name=\"offsets\"".into(),
        (1..=n).flat_map(|i| ((i * 4) as i64).to_le_bytes()).collect(),
    );
    add(&mut xml, "        <DataArray type=\"UInt8\" Name=\"types\"".into(), vec![10u8; n]);
    xml.push_str("      </Cells>\n    </Piece>\n  </UnstructuredGrid>\n  <AppendedData encoding=\"raw\">\n   _");
    let f = std::fs::File::create(path).map_err(io)?;
    let mut w = std::io::BufWriter::new(f);
    w.write_all(xml.as_bytes()).map_err(io)?;
    for (_, a) in &arrays {
        w.write_all(a).map_err(io)?;
    }
    w.write_all(b"\n  </AppendedData>\n</VTKFile>\n").map_err(io)?;
    w.flush().map_err(io)?;
    Ok(())
}

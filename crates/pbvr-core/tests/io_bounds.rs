//! How much memory a reader may take (docs/reliability.md, "Allocation bounds"): the most
//! bytes live at once while a file of L bytes loads, over every fixture and thousands of
//! mutations of them, stays below each reader's stated multiple of L (compressed VTU arrays:
//! of L plus the bytes their block headers declare, which are checked against L first); and
//! hostile files of the kinds a reader must expect — fields made of sparse blocks, arrays
//! sharing their bytes, an xz dictionary of gigabytes, a piece named `/dev/zero`, a file of
//! many arrays — are refused (or read) quickly within the same bounds.

mod common;
use common::alloc::{peak_during, serial, Counting};
use common::{mutate, Rng};

use pbvr_core::io::load_bytes;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[global_allocator]
static A: Counting = Counting;

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/datasets");

/// Peak live bytes of a reader on an input of `len` bytes whose compressed arrays declare
/// `declared` bytes (0 for a file without compression): the bound docs/reliability.md states.
fn bound(len: usize, declared: usize) -> usize {
    BYTES_PER_INPUT_BYTE * len + BYTES_PER_DECLARED_BYTE * declared + SLACK
}

/// The multiple of the input's size any reader stays under (measured worst: the table in
/// docs/reliability.md).
const BYTES_PER_INPUT_BYTE: usize = 48;
/// The multiple of a compressed array's declared (decoded) size.
const BYTES_PER_DECLARED_BYTE: usize = 12;
/// Fixed costs (the report, names, thread pools' first use).
const SLACK: usize = 1 << 20;

/// The most bytes the compressed blocks of a VTK XML file may declare: each codec's largest
/// ratio times the file's size (what the reader checks before allocating).
fn declarable(bytes: &[u8]) -> usize {
    let has = |s: &[u8]| memchr::memmem::find(bytes, s).is_some();
    let ratio = if has(b"vtkLZMADataCompressor") {
        1 << 16
    } else if has(b"vtkZLibDataCompressor") {
        1032
    } else if has(b"vtkLZ4DataCompressor") {
        256
    } else {
        0
    };
    ratio * bytes.len()
}

fn files() -> Vec<PathBuf> {
    let mut v = Vec::new();
    for dir in [PathBuf::from(DATA).join("fixtures"), Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/pyvista")]
    {
        assert!(dir.is_dir(), "test data missing: {}", dir.display());
        for e in std::fs::read_dir(&dir).unwrap() {
            let p = e.unwrap().path();
            if p.extension().is_some_and(|x| x == "vtu" || x == "vtk" || x == "msh" || x == "pvtu") {
                v.push(p);
            }
        }
    }
    v.sort();
    v
}

/// The largest ratio of peak bytes to input bytes seen, per reader, for the table.
#[test]
fn every_reader_stays_within_its_bound_on_fixtures_and_mutations() {
    let _alone = serial();
    let mut rng = Rng(0x5EED_0B0B);
    let mut worst: std::collections::BTreeMap<String, (f64, String)> = Default::default();
    let mut cases = 0;
    for f in files() {
        let orig = std::fs::read(&f).unwrap();
        let ext = f.extension().unwrap().to_str().unwrap().to_string();
        for k in 0..120 {
            let mut b = orig.clone();
            // Mutation 0 of the file is the file itself.
            if k > 0 {
                mutate(&mut b, k, b"9999999", &mut rng);
            }
            let (_, peak) = peak_during(|| load_bytes(&f, &b, &|_| {}));
            let declared = declarable(&b);
            assert!(
                peak <= bound(b.len(), declared),
                "{} mutation {k}: {peak} B live at once for {} B (bound {})",
                f.display(),
                b.len(),
                bound(b.len(), declared)
            );
            if declared == 0 {
                let r = peak as f64 / b.len().max(1) as f64;
                let w = worst.entry(ext.clone()).or_insert((0.0, String::new()));
                if r > w.0 && b.len() > 4096 {
                    *w = (r, format!("{} #{k}", f.file_name().unwrap().to_string_lossy()));
                }
            }
            cases += 1;
        }
    }
    eprintln!("{cases} loads; worst peak per input byte, uncompressed, by extension: {worst:?}");
    assert!(cases > 5000, "{cases}");
}

/// A Gmsh file of `nodes` nodes and `blocks` `$NodeData` blocks of one entry each, every one
/// under its own name: each would make a whole field.
fn sparse_node_data(nodes: usize, blocks: usize) -> Vec<u8> {
    let mut s = String::from("$MeshFormat\n2.2 0 8\n$EndMeshFormat\n$Nodes\n");
    s += &format!("{nodes}\n");
    for i in 0..nodes {
        s += &format!("{} {} {} {}\n", i + 1, i % 7, (i / 7) % 7, i / 49);
    }
    s += "$EndNodes\n$Elements\n1\n1 4 2 0 1 1 2 3 8\n$EndElements\n";
    for b in 0..blocks {
        s += &format!("$NodeData\n1\n\"f{b}\"\n1\n0.0\n3\n0\n9\n1\n1 1 2 3 4 5 6 7 8 9\n$EndNodeData\n");
    }
    s.into_bytes()
}

#[test]
fn sparse_gmsh_data_blocks_are_bounded_by_the_file_size() {
    let _alone = serial();
    // A few sparse blocks are read (NaN where they say nothing)...
    let ok = sparse_node_data(20_000, 2);
    let (r, peak) = peak_during(|| load_bytes(Path::new("few.msh"), &ok, &|_| {}));
    let l = r.unwrap();
    assert_eq!(l.mesh.fields.iter().filter(|f| f.name.starts_with('f')).count(), 2);
    assert!(peak <= bound(ok.len(), 0), "{peak} for {}", ok.len());
    // ...many are refused before their fields are made (each would take 20,000 x 9 values).
    let bomb = sparse_node_data(20_000, 2_000);
    let (r, peak) = peak_during(|| load_bytes(Path::new("bomb.msh"), &bomb, &|_| {}));
    let e = r.unwrap_err().to_string();
    assert!(e.contains("NodeData") && e.contains("values in all") && e.contains("per byte"), "{e}");
    assert!(peak <= bound(bomb.len(), 0), "{peak} B for {} B", bomb.len());
}

/// A VTU whose `copies` point fields all name the same appended raw payload (offset 0): one
/// payload decoded `copies` times.
fn shared_offsets(points: usize, copies: usize) -> Vec<u8> {
    let mut s = format!(
        "<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\
         <UnstructuredGrid><Piece NumberOfPoints=\"{points}\" NumberOfCells=\"0\"><PointData>"
    );
    for i in 0..copies {
        s += &format!(
            "<DataArray type=\"Float64\" Name=\"f{i}\" NumberOfComponents=\"3\" format=\"appended\" offset=\"0\"/>"
        );
    }
    s += "</PointData><Points><DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"appended\" offset=\"0\"/></Points>";
    s += "<Cells><DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\"></DataArray>\
          <DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\"></DataArray>\
          <DataArray type=\"UInt8\" Name=\"types\" format=\"ascii\"></DataArray></Cells>";
    s += "</Piece></UnstructuredGrid><AppendedData encoding=\"raw\">_";
    let mut b = s.into_bytes();
    let n = points * 3 * 8;
    b.extend_from_slice(&(n as u64).to_le_bytes());
    b.extend(std::iter::repeat_n(0u8, n));
    b.extend_from_slice(b"</AppendedData></VTKFile>");
    b
}

#[test]
fn appended_arrays_cannot_share_their_bytes() {
    let _alone = serial();
    let bomb = shared_offsets(30_000, 400);
    let (r, peak) = peak_during(|| load_bytes(Path::new("shared.vtu"), &bomb, &|_| {}));
    let e = r.unwrap_err().to_string();
    assert!(e.contains("appended arrays overlap"), "{e}");
    assert!(peak <= bound(bomb.len(), 0), "{peak} B for {} B", bomb.len());
}

/// `data` as one xz stream whose block header claims an LZMA2 dictionary of 4 GiB (the
/// props byte 40), its CRC32 made right again.
fn xz_with_huge_dictionary(data: &[u8]) -> Vec<u8> {
    let mut s = liblzma::stream::Stream::new_easy_encoder(1, liblzma::stream::Check::Crc64).unwrap();
    let mut out = Vec::with_capacity(data.len() + 1024);
    s.process_vec(data, &mut out, liblzma::stream::Action::Finish).unwrap();
    // Stream header: 12 bytes; then the block header of (first byte + 1) * 4 bytes.
    let h = 12;
    let size = (out[h] as usize + 1) * 4;
    let flags = out[h + 1];
    let mut p = h + 2;
    let varint = |p: &mut usize, b: &[u8]| {
        while b[*p] & 0x80 != 0 {
            *p += 1;
        }
        *p += 1;
    };
    if flags & 0x40 != 0 {
        varint(&mut p, &out);
    }
    if flags & 0x80 != 0 {
        varint(&mut p, &out);
    }
    assert_eq!((out[p], out[p + 1]), (0x21, 1), "an LZMA2 filter with one props byte");
    out[p + 2] = 40;
    let mut crc = flate2::Crc::new();
    crc.update(&out[h..h + size - 4]);
    out[h + size - 4..h + size].copy_from_slice(&crc.sum().to_le_bytes());
    out
}

#[test]
fn an_xz_dictionary_past_the_memory_limit_is_refused_before_it_is_allocated() {
    let _alone = serial();
    // One Float32 point field of 4 points in one compressed block.
    let vals: Vec<u8> = [0f32, 1.0, 2.0, 3.0].iter().flat_map(|v| v.to_le_bytes()).collect();
    let block = xz_with_huge_dictionary(&vals);
    let mut payload = Vec::new();
    for v in [1u32, vals.len() as u32, vals.len() as u32, block.len() as u32] {
        payload.extend_from_slice(&v.to_le_bytes());
    }
    payload.extend_from_slice(&block);
    use base64::Engine;
    let b64 = base64::engine::general_purpose::STANDARD.encode(&payload);
    let text = format!(
        r#"<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian" compressor="vtkLZMADataCompressor">
<UnstructuredGrid><Piece NumberOfPoints="4" NumberOfCells="1">
<PointData><DataArray type="Float32" Name="f" format="binary">{b64}</DataArray></PointData>
<Points><DataArray type="Float32" NumberOfComponents="3" format="ascii">0 0 0 1 0 0 0 1 0 0 0 1</DataArray></Points>
<Cells><DataArray type="Int32" Name="connectivity" format="ascii">0 1 2 3</DataArray>
<DataArray type="Int32" Name="offsets" format="ascii">4</DataArray>
<DataArray type="UInt8" Name="types" format="ascii">10</DataArray></Cells></Piece></UnstructuredGrid></VTKFile>"#
    );
    let (r, peak) = peak_during(|| load_bytes(Path::new("dict.vtu"), text.as_bytes(), &|_| {}));
    let e = r.unwrap_err().to_string();
    assert!(e.contains("lzma") && e.to_lowercase().contains("memory"), "{e}");
    assert!(peak < 64 << 20, "{peak} B live while refusing");
}

#[test]
fn pieces_and_datasets_must_be_regular_files() {
    let _alone = serial();
    let dir = std::env::temp_dir().join(format!("pbvr-bounds-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let pvtu = r#"<VTKFile type="PUnstructuredGrid" version="1.0"><PUnstructuredGrid>
        <Piece Source="/dev/zero"/></PUnstructuredGrid></VTKFile>"#;
    let pvd = r#"<VTKFile type="Collection" version="1.0"><Collection>
        <DataSet timestep="0" file="/dev/zero"/></Collection></VTKFile>"#;
    for (name, text) in [("zero.pvtu", pvtu), ("zero.pvd", pvd)] {
        let t = Instant::now();
        let (r, peak) = peak_during(|| load_bytes(&dir.join(name), text.as_bytes(), &|_| {}));
        let e = r.unwrap_err().to_string();
        assert!(e.contains("/dev/zero") && e.contains("not a regular file"), "{name}: {e}");
        assert!(t.elapsed().as_secs_f64() < 1.0 && peak < 1 << 20, "{name}: {peak} B");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_file_of_many_arrays_is_read_in_linear_time() {
    let _alone = serial();
    // 100,000 empty cell arrays in one piece (line numbers were counted from the start for
    // each array: quadratic, minutes for this file).
    let mut s = String::from(
        "<VTKFile type=\"UnstructuredGrid\" version=\"1.0\">\n<UnstructuredGrid><Piece NumberOfPoints=\"4\" NumberOfCells=\"0\">\n<CellData>\n",
    );
    for i in 0..100_000 {
        s += &format!("<DataArray type=\"Float32\" Name=\"c{i}\" format=\"ascii\"></DataArray>\n");
    }
    s += "</CellData><Points><DataArray type=\"Float32\" NumberOfComponents=\"3\" format=\"ascii\">0 0 0 1 0 0 0 1 0 0 0 1</DataArray></Points>\n\
          <Cells><DataArray type=\"Int32\" Name=\"connectivity\" format=\"ascii\"></DataArray>\
          <DataArray type=\"Int32\" Name=\"offsets\" format=\"ascii\"></DataArray>\
          <DataArray type=\"UInt8\" Name=\"types\" format=\"ascii\"></DataArray></Cells></Piece></UnstructuredGrid></VTKFile>\n";
    let t = Instant::now();
    let (r, peak) = peak_during(|| load_bytes(Path::new("many.vtu"), s.as_bytes(), &|_| {}));
    let dt = t.elapsed().as_secs_f64();
    r.unwrap();
    assert!(dt < 5.0, "{dt:.2} s");
    assert!(peak <= bound(s.len(), 0), "{peak} B for {} B", s.len());
}

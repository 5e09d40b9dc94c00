//! The bodies of the fuzz targets, one function per file in `fuzz/fuzz_targets/`, kept apart
//! from libFuzzer so that the ordinary test `crates/pbvr-core/tests/fuzz_regressions.rs` runs
//! the very same code on every file under `fuzz/regressions/TARGET/` (it includes this file as
//! a module). Each body hands its input to one front door of pbvr and checks what comes back:
//! an error must say what is wrong (a message, never `Error::Internal`), a success must be a
//! consistent mesh or scene. A panic, a hang (libFuzzer's `-timeout`) or a blow-up of memory
//! (`-rss_limit_mb`, `-malloc_limit_mb`) is a finding.

use arbitrary::Unstructured;
use pbvr_core::io::load_bytes;
use pbvr_core::scene::{defaults, presets, SceneSpec};
use pbvr_core::{Error, Loaded, Location, Mesh, MeshArrays, Scene};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// A target's body: one input, handed to one front door of pbvr.
pub type Body = fn(&[u8]);

/// Every target: its name (the file name in `fuzz/fuzz_targets/`) and its body.
pub const TARGETS: &[(&str, Body)] =
    &[("vtu", vtu), ("legacy", legacy), ("gmsh", gmsh), ("scene", scene), ("presets", presets), ("arrays", arrays)];

/// One tetrahedron with a point field, in VTK XML ascii: the pieces a fuzzed `.pvtu` and the
/// datasets a fuzzed `.pvd` can name (`piece_0.vtu`, `piece_1.vtu`).
const PIECE: &str = r#"<?xml version="1.0"?>
<VTKFile type="UnstructuredGrid" version="1.0" byte_order="LittleEndian">
<UnstructuredGrid><Piece NumberOfPoints="4" NumberOfCells="1">
<PointData Scalars="f"><DataArray type="Float32" Name="f" format="ascii">0 1 2 3</DataArray></PointData>
<Points><DataArray type="Float32" NumberOfComponents="3" format="ascii">0 0 0 1 0 0 0 1 0 0 0 1</DataArray></Points>
<Cells>
<DataArray type="Int32" Name="connectivity" format="ascii">0 1 2 3</DataArray>
<DataArray type="Int32" Name="offsets" format="ascii">4</DataArray>
<DataArray type="UInt8" Name="types" format="ascii">10</DataArray>
</Cells></Piece></UnstructuredGrid></VTKFile>
"#;

/// The colour-map file a fuzzed scene can name (`"maps.json"`, `"maps.json:Plain"`, ...).
const MAPS: &str = r#"[{"Name": "Plain", "RGBPoints": [0, 0, 0, 0, 10, 1, 1, 1]},
{"Name": "hsv", "ColorSpace": "HSV", "RGBPoints": [0, 0, 0, 1, 1, 1, 0, 0]}]"#;

/// A folder of this process's own holding the pieces and `maps.json`, where the fuzzed file is
/// said to live.
fn folder() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let d = std::env::temp_dir().join(format!("pbvr-fuzz-{}", std::process::id()));
        std::fs::create_dir_all(&d).expect("fuzz: cannot make the pieces' folder");
        for name in ["piece_0.vtu", "piece_1.vtu"] {
            std::fs::write(d.join(name), PIECE).expect("fuzz: cannot write a piece");
        }
        std::fs::write(d.join("maps.json"), MAPS).expect("fuzz: cannot write maps.json");
        d
    })
}

/// An error must be one of the input's (never `Internal`) and say something.
fn check_error(e: &Error) {
    assert!(!matches!(e, Error::Internal(_)), "internal error on bad input: {e}");
    assert!(!e.to_string().trim().is_empty(), "an error without a message: {e:?}");
}

/// A loaded mesh must be what the renderer assumes: indices in range, positive finite volumes
/// that add up to the total, fields of the right length.
fn check_mesh(m: &Mesh) {
    let np = m.points.len();
    assert!(m.points.iter().flatten().all(|c| c.is_finite()), "non-finite point");
    let volumes = m.volumes();
    assert_eq!(volumes.len(), m.tets.len(), "one volume per tetrahedron");
    for (t, v) in m.tets.iter().zip(&volumes) {
        assert!(t.iter().all(|&i| (i as usize) < np), "index past the points: {t:?} of {np}");
        assert!(v.is_finite() && *v >= 0.0, "volume {v} of {t:?}");
    }
    assert!(m.total_volume.is_finite() && m.total_volume >= 0.0, "total volume {}", m.total_volume);
    if let Some(ids) = &m.cell_ids {
        assert_eq!(ids.len(), m.tets.len(), "one global id per tetrahedron");
    }
    for f in &m.fields {
        let n = match f.location {
            Location::Point => np,
            Location::Cell => m.tets.len(),
        };
        assert!(f.components > 0, "field '{}' of no components", f.name);
        assert_eq!(f.values.len(), n * f.components, "field '{}' length", f.name);
        // (A cell field's count is over the file's cells, some of which may have been dropped.)
        if f.location == Location::Point {
            assert!(f.nonfinite <= f.values.len(), "field '{}' counts more non-finite values than it has", f.name);
        }
    }
}

fn check_load(r: pbvr_core::Result<Loaded>) {
    match r {
        Ok(l) => check_mesh(&l.mesh),
        Err(e) => check_error(&e),
    }
}

/// Loads `data` as the file `name` in [`folder`] (content sniffed first, then the extension).
fn load_as(name: &str, data: &[u8]) {
    check_load(load_bytes(&folder().join(name), data, &|_| {}));
}

/// VTK XML: `.vtu` (every encoding and compressor), and `.pvtu` and `.pvd` by their content
/// (pieces `piece_0.vtu`, `piece_1.vtu` exist beside the file).
pub fn vtu(data: &[u8]) {
    load_as("input.vtu", data);
}

/// Legacy VTK `.vtk`, ASCII and BINARY.
pub fn legacy(data: &[u8]) {
    load_as("input.vtk", data);
}

/// Gmsh `.msh` 2.2 and 4.1, ASCII and binary.
pub fn gmsh(data: &[u8]) {
    load_as("input.msh", data);
}

/// The small mesh scenes are completed against: the box [0,2]x[0,1]x[0,1] as six tetrahedra with a
/// scalar `f`, a vector `v` and a cell field `c`.
fn small_mesh() -> &'static Mesh {
    static MESH: OnceLock<Mesh> = OnceLock::new();
    MESH.get_or_init(|| {
        let pts: Vec<[f64; 3]> =
            (0..8).map(|i| [2.0 * (i & 1) as f64, ((i >> 1) & 1) as f64, (i >> 2) as f64]).collect();
        let f: Vec<f64> = pts.iter().map(|p| p[0] + 2.0 * p[1] + 3.0 * p[2]).collect();
        let v: Vec<f64> = pts.iter().flat_map(|p| [p[0], -p[1], 0.5]).collect();
        let tets = vec![[0, 1, 3, 7], [0, 1, 5, 7], [0, 2, 3, 7], [0, 2, 6, 7], [0, 4, 5, 7], [0, 4, 6, 7]];
        let a = MeshArrays::tetrahedra(pts, tets)
            .with_point_field("f", 1, f)
            .with_point_field("v", 3, v)
            .with_cell_field("c", 1, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0]);
        pbvr_core::from_arrays(a).expect("fuzz: the small mesh").mesh
    })
}

/// A scene file: parsed (`SceneSpec::parse`), completed against a small mesh
/// (`SceneSpec::complete`, every default), checked against the limits, and the complete scene
/// written as `--save-scene` writes it must parse again. Colour-map files are looked up in
/// [`folder`].
pub fn scene(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let spec = match SceneSpec::parse(text, folder()) {
        Ok(s) => s,
        Err(e) => return check_error(&e),
    };
    // Derived fields are added to (a copy of) the mesh first, as every front end does.
    let mut owned = small_mesh().clone();
    if let Err(e) = pbvr_core::derive::apply(&mut owned, &spec.derived_fields) {
        return check_error(&e);
    }
    let mesh = &owned;
    let (s, _taken) = match spec.complete(mesh, mesh.tets.len(), None) {
        Ok(s) => s,
        Err(e) => return check_error(&e),
    };
    if let Err(e) = pbvr_core::limits::check_scene(&s) {
        return check_error(&e);
    }
    let saved = defaults::to_json_text(&s, "m.vtu");
    match Scene::parse(&saved, folder()) {
        Err(e) => panic!("a completed scene does not parse again: {e}\n{saved}"),
        // The shading block round trips whole when it is on (off, it is not written).
        Ok(back) if s.shading.enabled => assert_eq!(back.shading, s.shading, "{saved}"),
        Ok(_) => {}
    }
}

/// A ParaView colour-map preset file: parsed (`presets::parse_paraview`); every preset must
/// make a valid transfer function over a range, and its colours lie in 0..1.
pub fn presets(data: &[u8]) {
    let Ok(text) = std::str::from_utf8(data) else { return };
    let list = match presets::parse_paraview(text, "input.json") {
        Ok(l) => l,
        Err(e) => return check_error(&e),
    };
    for p in &list {
        assert!(!p.points.is_empty(), "preset '{}' without points", p.name);
        let tf = pbvr_core::TransferFunction::new([-1.0, 3.0], p.scaled_to([-1.0, 3.0]), vec![(0.0, 1.0)], 1.0);
        let tf = match tf {
            Ok(t) => t,
            Err(e) => panic!("preset '{}' ({}) makes no transfer function: {e}", p.name, p.color_space),
        };
        for x in [-2.0, -1.0, 0.0, 0.5, 1.7, 3.0, 4.0] {
            let c = tf.color(x);
            assert!(c.iter().all(|v| (0.0..=1.0).contains(v)), "preset '{}' colour {c:?} at {x}", p.name);
        }
    }
}

/// `from_arrays` with arbitrary arrays: points (some non-finite or huge), cells of every VTK
/// code with offsets that may be out of order or past the connectivity, indices that may be
/// out of range, point and cell fields of any length and component count.
pub fn arrays(data: &[u8]) {
    let Ok(a) = mesh_arrays(&mut Unstructured::new(data)) else { return };
    check_load(pbvr_core::from_arrays(a));
}

/// The arrays [`arrays`] hands `from_arrays`, drawn from `u`: mostly near-valid values, so
/// that the checks after the first are reached too.
fn mesh_arrays(u: &mut Unstructured) -> arbitrary::Result<MeshArrays> {
    let coord = |u: &mut Unstructured| -> arbitrary::Result<f64> {
        Ok(match u.int_in_range(0u8..=15)? {
            0 => f64::from_bits(u.arbitrary()?),
            1 => *u.choose(&[f64::NAN, f64::INFINITY, -1e39, 3.4e38, 1e-300, 0.0])?,
            _ => u.int_in_range(-4i8..=4)? as f64 * 0.5,
        })
    };
    let np = u.int_in_range(0usize..=48)?;
    let mut points = Vec::with_capacity(np);
    for _ in 0..np {
        points.push([coord(u)?, coord(u)?, coord(u)?]);
    }
    const CODES: &[u8] = &[10, 10, 10, 12, 11, 13, 14, 24, 25, 29, 33, 26, 31, 32, 27, 37, 5, 9, 1, 42];
    let ncells = u.int_in_range(0usize..=24)?;
    let (mut types, mut offsets, mut connectivity) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..ncells {
        let t = if u.ratio(1u8, 16)? { u.arbitrary()? } else { *u.choose(CODES)? };
        types.push(t);
        let n = if u.ratio(1u8, 8)? { u.int_in_range(0usize..=30)? } else { node_count(t) };
        for _ in 0..n {
            let i = if u.ratio(1u8, 32)? { u.arbitrary()? } else { u.int_in_range(-1i64..=np as i64)? };
            connectivity.push(if u.ratio(1u8, 64)? { i } else { i.clamp(0, np.saturating_sub(1) as i64) });
        }
        let end = connectivity.len();
        offsets.push(if u.ratio(1u8, 64)? { u.int_in_range(0usize..=end + 4)? } else { end });
    }
    if u.ratio(1u8, 32)? {
        offsets.pop();
    }
    let mut a = MeshArrays { points, connectivity, offsets, types, ..MeshArrays::default() };
    for cell in [false, true] {
        for _ in 0..u.int_in_range(0usize..=3)? {
            let name = if u.ratio(1u8, 4)? {
                pbvr_core::CELL_ID_FIELD.to_string()
            } else {
                format!("f{}", u.int_in_range(0u8..=3)?)
            };
            let comps = if u.ratio(1u8, 16)? { u.int_in_range(0usize..=12)? } else { *u.choose(&[1usize, 3, 6, 9])? };
            let tuples = if cell { a.types.len() } else { a.points.len() };
            let len = if u.ratio(1u8, 16)? { u.int_in_range(0usize..=64)? } else { tuples * comps };
            let mut values = Vec::with_capacity(len);
            for _ in 0..len {
                values.push(if name == pbvr_core::CELL_ID_FIELD {
                    u.int_in_range(-1i64..=40)? as f64
                } else {
                    coord(u)?
                });
            }
            a = if cell { a.with_cell_field(&name, comps, values) } else { a.with_point_field(&name, comps, values) };
        }
    }
    Ok(a)
}

/// Nodes a cell of VTK code `t` needs (what `from_arrays` expects; 3 for the rest).
fn node_count(t: u8) -> usize {
    match t {
        10 => 4,
        11 | 12 => 8,
        13 => 6,
        14 => 5,
        24 => 10,
        25 => 20,
        29 | 33 => 27,
        26 | 31 => 15,
        32 => 18,
        27 => 13,
        37 => 14,
        _ => 3,
    }
}

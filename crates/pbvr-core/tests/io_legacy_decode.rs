//! The legacy reader decodes binary arrays straight into the mesh's types (indices checked and
//! tetrahedra measured while decoded, points checked and bounded, field ranges taken in the
//! same pass). Here generated meshes, written by this file in every legacy layout (5.1
//! `OFFSETS`/`CONNECTIVITY` with 64- and 32-bit indices, the old `CELLS n size` lists, float
//! and double points, BINARY and ASCII, points before or after the cells), must load to
//! exactly the mesh `from_arrays` builds from the same arrays — the general path, which
//! checks and measures after reading — and to the closed-form volume of the block; and every
//! fault must be refused with a message naming it.

mod common;
use common::Rng;

use pbvr_core::io::load_bytes;
use pbvr_core::{from_arrays, FieldArray, Loaded, MeshArrays};
use std::path::Path;

/// The six tetrahedra of a cube (corner bits: x, y, z), one per path from corner 0 to 7.
const KUHN: [[usize; 4]; 6] = [[0, 1, 3, 7], [0, 1, 5, 7], [0, 2, 3, 7], [0, 2, 6, 7], [0, 4, 5, 7], [0, 4, 6, 7]];

/// Six times the signed volume (test's own arithmetic).
fn det(p: [[f64; 3]; 4]) -> f64 {
    let d = |i: usize| [p[i][0] - p[0][0], p[i][1] - p[0][1], p[i][2] - p[0][2]];
    let (u, v, w) = (d(1), d(2), d(3));
    u[0] * (v[1] * w[2] - v[2] * w[1]) - u[1] * (v[0] * w[2] - v[2] * w[0]) + u[2] * (v[0] * w[1] - v[1] * w[0])
}

/// A block of `n`³ unit cubes, six positive tetrahedra each, interior points jittered (the
/// block's volume stays `n`³), every cell `c ≡ 3 (mod 7)` inverted, one degenerate
/// tetrahedron (a repeated point) appended; a point scalar, a point 3-vector with one NaN, a
/// cell scalar.
fn block(n: usize, seed: u64) -> MeshArrays {
    let mut rng = Rng(seed);
    let m = n + 1;
    let id = |i: usize, j: usize, k: usize| (i + m * (j + m * k)) as i64;
    let mut points = Vec::with_capacity(m * m * m);
    for k in 0..m {
        for j in 0..m {
            for i in 0..m {
                let mut p = [i as f64, j as f64, k as f64];
                if [i, j, k].iter().all(|&x| x > 0 && x < n) {
                    for c in &mut p {
                        *c += 0.2 * (rng.unit() - 0.5);
                    }
                }
                points.push(p);
            }
        }
    }
    let mut tets = Vec::new();
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let c = |b: usize| id(i + (b & 1), j + ((b >> 1) & 1), k + ((b >> 2) & 1));
                for t in KUHN {
                    let mut t = t.map(c);
                    if det(t.map(|v| points[v as usize])) < 0.0 {
                        t.swap(2, 3);
                    }
                    tets.push(t);
                }
            }
        }
    }
    for c in (3..tets.len()).step_by(7) {
        tets[c].swap(2, 3);
    }
    tets.push([0, 0, 1, 2]);
    let ncells = tets.len();
    let np = points.len();
    let f: Vec<f64> = points.iter().map(|p| p[0] + 2.0 * p[1] - p[2]).collect();
    let mut vel: Vec<f64> = points.iter().flat_map(|p| [p[1], -p[0], 0.5 * p[2]]).collect();
    vel[3 * (np / 2) + 1] = f64::NAN;
    let cf: Vec<f64> = (0..ncells).map(|c| (c % 17) as f64 - 3.0).collect();
    let a = MeshArrays::tetrahedra(points, tets);
    a.with_point_field("f", 1, f).with_point_field("velocity", 3, vel).with_cell_field("c", 1, cf)
}

/// How to write a legacy file.
#[derive(Clone, Copy, Debug)]
struct Layout {
    /// 5.1 `OFFSETS`/`CONNECTIVITY` (else the old `CELLS n size` lists).
    v51: bool,
    /// 64-bit indices (5.1 only).
    int64: bool,
    /// Double points (else float).
    double: bool,
    /// BINARY (else ASCII).
    binary: bool,
    /// POINTS after the cells.
    points_last: bool,
    /// Also other POINTS (doubled) before the cells, which the later ones replace.
    stale_points: bool,
}

/// Writes `a` (offsets and types as given) as a legacy file.
fn write(a: &MeshArrays, l: Layout) -> Vec<u8> {
    let mut o: Vec<u8> = Vec::new();
    let version = if l.v51 { "5.1" } else { "4.2" };
    o.extend(format!("# vtk DataFile Version {version}\ngenerated\n").as_bytes());
    o.extend(if l.binary { &b"BINARY\n"[..] } else { &b"ASCII\n"[..] });
    o.extend(b"DATASET UNSTRUCTURED_GRID\n");
    let nums = |o: &mut Vec<u8>, v: &[f64], size: usize, int: bool| {
        if l.binary {
            for &x in v {
                match (size, int) {
                    (8, false) => o.extend(x.to_be_bytes()),
                    (4, false) => o.extend((x as f32).to_be_bytes()),
                    (8, true) => o.extend((x as i64).to_be_bytes()),
                    _ => o.extend((x as i32).to_be_bytes()),
                }
            }
        } else {
            // (A float array's values rounded to f32 first, as the binary file stores them.)
            let s: Vec<String> = v
                .iter()
                .map(|&x| match (size, int) {
                    (_, true) => format!("{}", x as i64),
                    (4, false) => format!("{:?}", x as f32 as f64),
                    _ => format!("{x:?}"),
                })
                .collect();
            o.extend(s.join(" ").as_bytes());
        }
        o.push(b'\n');
    };
    let points = |o: &mut Vec<u8>, scale: f64| {
        let ty = if l.double { "double" } else { "float" };
        o.extend(format!("POINTS {} {ty}\n", a.points.len()).as_bytes());
        let v: Vec<f64> = a.points.iter().flatten().map(|&x| scale * x).collect();
        nums(o, &v, if l.double { 8 } else { 4 }, false);
    };
    if l.stale_points {
        points(&mut o, 2.0);
    }
    if !l.points_last {
        points(&mut o, 1.0);
    }
    let ncells = a.types.len();
    let conn: Vec<f64> = a.connectivity.iter().map(|&x| x as f64).collect();
    if l.v51 {
        let (ty, size) = if l.int64 { ("vtktypeint64", 8) } else { ("vtktypeint32", 4) };
        o.extend(format!("CELLS {} {}\nOFFSETS {ty}\n", ncells + 1, conn.len()).as_bytes());
        let offs: Vec<f64> = std::iter::once(0.0).chain(a.offsets.iter().map(|&x| x as f64)).collect();
        nums(&mut o, &offs, size, true);
        o.extend(format!("CONNECTIVITY {ty}\n").as_bytes());
        nums(&mut o, &conn, size, true);
    } else {
        let mut lists = Vec::new();
        let mut start = 0;
        for &end in &a.offsets {
            lists.push((end - start) as f64);
            lists.extend(&conn[start..end]);
            start = end;
        }
        o.extend(format!("CELLS {ncells} {}\n", lists.len()).as_bytes());
        nums(&mut o, &lists, 4, true);
    }
    o.extend(format!("CELL_TYPES {ncells}\n").as_bytes());
    nums(&mut o, &a.types.iter().map(|&t| t as f64).collect::<Vec<_>>(), 4, true);
    if l.points_last {
        points(&mut o, 1.0);
    }
    let data = |o: &mut Vec<u8>, fs: &[FieldArray]| {
        for (i, f) in fs.iter().enumerate() {
            if i == 0 {
                o.extend(format!("SCALARS {} double {}\nLOOKUP_TABLE default\n", f.name, f.components).as_bytes());
            } else {
                o.extend(
                    format!(
                        "FIELD FieldData 1\n{} {} {} double\n",
                        f.name,
                        f.components,
                        f.values.len() / f.components
                    )
                    .as_bytes(),
                );
            }
            nums(o, &f.values, 8, false);
        }
    };
    o.extend(format!("POINT_DATA {}\n", a.points.len()).as_bytes());
    data(&mut o, &a.point_fields);
    o.extend(format!("CELL_DATA {ncells}\n").as_bytes());
    data(&mut o, &a.cell_fields);
    o
}

/// `a` as the file stores it (float points rounded to f32).
fn as_stored(a: &MeshArrays, l: Layout) -> MeshArrays {
    let mut a = a.clone();
    if !l.double {
        for p in &mut a.points {
            *p = p.map(|c| c as f32 as f64);
        }
    }
    a
}

fn load(bytes: &[u8]) -> pbvr_core::Result<Loaded> {
    load_bytes(Path::new("generated.vtk"), bytes, &|_| {})
}

/// Every fact of two loads, for an exact comparison.
fn same(got: &Loaded, want: &Loaded, what: &str) {
    let (g, w) = (&got.mesh, &want.mesh);
    assert_eq!(g.points, w.points, "{what}: points");
    assert_eq!(g.tets, w.tets, "{what}: tetrahedra");
    assert_eq!(g.volumes(), w.volumes(), "{what}: volumes");
    assert_eq!(g.total_volume.to_bits(), w.total_volume.to_bits(), "{what}: total volume");
    assert_eq!(g.bounds.vtk_bounds(), w.bounds.vtk_bounds(), "{what}: bounds");
    assert_eq!(g.fields.len(), w.fields.len(), "{what}: fields");
    for (a, b) in g.fields.iter().zip(&w.fields) {
        assert_eq!((&a.name, a.location, a.components), (&b.name, b.location, b.components), "{what}: field");
        assert_eq!(a.values.len(), b.values.len(), "{what}: field {}", a.name);
        assert!(a.values.iter().zip(&b.values).all(|(x, y)| x.to_bits() == y.to_bits()), "{what}: field {}", a.name);
        assert_eq!(
            (a.min.to_bits(), a.max.to_bits(), a.nonfinite),
            (b.min.to_bits(), b.max.to_bits(), b.nonfinite),
            "{what}: field {} range",
            a.name
        );
    }
    let (r, s) = (&got.report, &want.report);
    assert_eq!(r.cells_in, s.cells_in, "{what}: cells");
    assert_eq!(
        (r.inverted_fixed, r.degenerate_dropped, r.skipped_cells),
        (s.inverted_fixed, s.degenerate_dropped, s.skipped_cells),
        "{what}: fixes"
    );
    assert_eq!(r.notes, s.notes, "{what}: notes");
}

fn layouts() -> Vec<Layout> {
    let mut v = Vec::new();
    for (v51, int64) in [(true, true), (true, false), (false, false)] {
        for double in [true, false] {
            for binary in [true, false] {
                for points_last in [false, true] {
                    if points_last && binary {
                        // Points after the cells, and the cells measured with stale ones first.
                        v.push(Layout { v51, int64, double, binary, points_last, stale_points: true });
                    }
                    v.push(Layout { v51, int64, double, binary, points_last, stale_points: false });
                }
            }
        }
    }
    v
}

#[test]
fn every_layout_loads_to_the_arrays_mesh() {
    // 23³ × 6 = 73,002 tetrahedra: more than two of the parallel chunks.
    let a = block(23, 7);
    for l in layouts() {
        let want = from_arrays(as_stored(&a, l)).unwrap();
        let got = load(&write(&a, l)).unwrap_or_else(|e| panic!("{l:?}: {e}"));
        same(&got, &want, &format!("{l:?}"));
        // Independent of both: the block's volume, the inverted and the degenerate ones.
        assert!((got.mesh.total_volume - 23f64.powi(3)).abs() < 1e-6, "{l:?}: volume {}", got.mesh.total_volume);
        assert_eq!(got.report.inverted_fixed, (3..73_002).step_by(7).count(), "{l:?}");
        assert_eq!(got.report.degenerate_dropped, 1, "{l:?}");
        assert_eq!(got.mesh.field("velocity").unwrap().nonfinite, 1, "{l:?}");
    }
}

#[test]
fn mixed_cells_and_odd_offsets_load_to_the_arrays_mesh() {
    // A hexahedron and a triangle among the tetrahedra: no equal-cell shortcut applies.
    let mut a = block(3, 11);
    let h: Vec<i64> = vec![0, 1, 5, 4, 16, 17, 21, 20];
    a.connectivity.extend(&h);
    a.offsets.push(a.connectivity.len());
    a.types.push(12);
    a.connectivity.extend([0, 1, 2]);
    a.offsets.push(a.connectivity.len());
    a.types.push(5);
    for f in &mut a.cell_fields {
        f.values.extend([40.0, 41.0]);
    }
    // And one of four-node quads (2D, skipped): the tetrahedra guess must not stick.
    let mut q = block(2, 3);
    q.types = vec![9; q.types.len()];
    for (what, a) in [("mixed", &a), ("quads", &q)] {
        for l in layouts() {
            let want = from_arrays(as_stored(a, l)).unwrap();
            let got = load(&write(a, l)).unwrap_or_else(|e| panic!("{what} {l:?}: {e}"));
            same(&got, &want, &format!("{what} {l:?}"));
        }
    }
}

/// Replaces the first occurrence of `from` after `after` in `b`.
fn patch(b: &[u8], after: &[u8], from: &[u8], to: &[u8]) -> Vec<u8> {
    let s = b.windows(after.len()).position(|w| w == after).expect("section") + after.len();
    let i = s + b[s..].windows(from.len()).position(|w| w == from).expect("pattern");
    [&b[..i], to, &b[i + from.len()..]].concat()
}

#[test]
fn bad_indices_points_and_types_are_refused_by_name() {
    let a = block(2, 5);
    let np = a.points.len() as i64;
    let err = |b: &[u8]| load(b).err().map(|e| e.to_string()).unwrap_or_else(|| "loaded".into());
    for l in layouts().into_iter().filter(|l| l.binary && !l.points_last) {
        // Cell 4's second index (the fused decode keeps only the largest index: the message
        // comes from reading the list again) — negative, one past the points, past 2^32.
        for bad in [-1i64, np, 1 << 40] {
            if bad == 1 << 40 && !l.int64 {
                continue;
            }
            let mut b = a.clone();
            b.connectivity[4 * 4 + 1] = bad;
            let e = err(&write(&b, l));
            assert!(
                e.contains("out of range") && e.contains("cell 4 ") && e.contains(&format!("point {bad},")),
                "{l:?}: {e}"
            );
        }
        // A NaN coordinate, a float overflow (double points only), a bad cell type.
        let mut b = a.clone();
        b.points[9][2] = f64::NAN;
        let e = err(&write(&b, l));
        assert!(e.contains("NaN") && e.contains("point 9"), "{l:?}: {e}");
        if l.double {
            b.points[9][2] = 1e300;
            let e = err(&write(&b, l));
            assert!(e.contains("overflows f32") && e.contains("point 9"), "{l:?}: {e}");
        }
        let mut f = write(&a, l);
        let s = f.windows(11).position(|w| w == b"CELL_TYPES ").unwrap();
        let at = s + f[s..].iter().position(|&c| c == b'\n').unwrap() + 1 + 7 * 4;
        f[at..at + 4].copy_from_slice(&300i32.to_be_bytes());
        let e = err(&f);
        assert!(e.contains("cell 7") && e.contains("bad type 300"), "{l:?}: {e}");
    }
    // 5.1 offsets out of order; old-layout count past the list.
    let l = Layout { v51: true, int64: true, double: true, binary: true, points_last: false, stale_points: false };
    let f = write(&a, l);
    let e = err(&patch(&f, b"OFFSETS vtktypeint64\n", &8i64.to_be_bytes(), &100i64.to_be_bytes()));
    assert!(e.contains("OFFSETS") && e.contains("out of order"), "{e}");
    let l = Layout { v51: false, ..l };
    let f = write(&a, l);
    let e = err(&patch(&f, b"CELLS ", &4i32.to_be_bytes(), &9_000i32.to_be_bytes()));
    assert!(e.contains("bad node count 9000"), "{e}");
    // Truncated inside the connectivity.
    let f = write(&a, Layout { v51: true, ..l });
    let cut = f.windows(13).position(|w| w == b"CONNECTIVITY ").unwrap() + 200;
    let e = err(&f[..cut]);
    assert!(e.contains("truncated"), "{e}");
}

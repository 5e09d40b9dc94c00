//! Files given as bytes (the web page's dropped and fetched files) open as the same volumes
//! and scenes as from disk: a mesh, a `.pvd` series with its members found by name among
//! the files, further meshes as volumes; a broken file or a missing member is an error that
//! names it. And the picture asked for without waiting (`request_picture`/`poll_picture`,
//! what the page's `picture()` runs) is the one read back at once, and wakes a host that set a waker once.

use pbvr_core::backend::CpuBackend;
use pbvr_viewer::session::Session;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

const FIXTURES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/datasets/fixtures");

fn file(name: &str) -> (PathBuf, Vec<u8>) {
    let p = Path::new(FIXTURES).join(name);
    let b = std::fs::read(&p)
        .unwrap_or_else(|e| panic!("test data missing: {} ({e}; the tests read ../shared)", p.display()));
    (PathBuf::from(name), b)
}

#[test]
fn a_mesh_from_bytes_is_the_mesh_from_disk_with_its_bare_scene() {
    let (v, scene, rest) = pbvr_viewer::open_files(vec![file("cube_series_001.vtu")]).unwrap();
    let disk = pbvr_core::load(&Path::new(FIXTURES).join("cube_series_001.vtu")).unwrap().mesh;
    assert_eq!(v.mesh.tets, disk.tets);
    assert_eq!(v.mesh.points, disk.points);
    assert!(rest.is_empty());
    assert_eq!(scene.mesh.as_deref(), Some(Path::new("cube_series_001.vtu")));
    // ParaView's defaults on a bare mesh: the first field, its range.
    let f = disk.field(&scene.field).unwrap();
    assert_eq!(scene.transfer_function.range, [f.min, f.max]);
}

#[test]
fn a_series_finds_its_members_among_the_files_in_any_order() {
    let files = vec![
        file("cube_series.pvd"),
        file("cube_series_002.vtu"),
        file("cube_series_000.vtu"),
        file("cube_series_001.vtu"),
    ];
    let series = pbvr_core::load(&Path::new(FIXTURES).join("cube_series.pvd")).unwrap().report.series.unwrap();
    let (v, _scene, rest) = pbvr_viewer::open_files(files).unwrap();
    assert_eq!(v.time, series[0].0);
    assert_eq!(rest.len(), series.len() - 1);
    for ((t, p, bytes), (ts, ps)) in rest.iter().zip(&series[1..]) {
        assert_eq!(t, ts);
        assert_eq!(p.file_name(), ps.file_name());
        assert_eq!(bytes, &std::fs::read(ps).unwrap());
    }
    // A member left out is named.
    let e = pbvr_viewer::open_files(vec![file("cube_series.pvd"), file("cube_series_000.vtu")]).err().unwrap();
    let msg = format!("{e:#}");
    assert!(msg.contains("cube_series_001.vtu") && msg.contains("not among the files"), "{msg}");
}

#[test]
fn more_meshes_are_volumes_and_broken_files_are_named() {
    let (_, _, rest) = pbvr_viewer::open_files(vec![file("cube_series_000.vtu"), file("cube_series_002.vtu")]).unwrap();
    assert_eq!(rest.len(), 1);
    assert_eq!(rest[0].1, PathBuf::from("cube_series_002.vtu"));
    for broken in ["broken_bad_magic.vtu", "broken_truncated_ascii.vtu", "broken_bad_zlib.vtu"] {
        let e = pbvr_viewer::open_files(vec![file(broken)]).err().unwrap_or_else(|| panic!("{broken} opened"));
        assert!(format!("{e:#}").contains(broken), "{broken}: {e:#}");
    }
    assert!(pbvr_viewer::open_files(Vec::new()).is_err());
}

#[test]
fn a_picture_asked_for_without_waiting_is_the_one_read_at_once() {
    // The CPU backend: the poll has it at once, and it is the shown picture.
    let (v, scene, _) = pbvr_viewer::open_files(vec![file("cube_series_001.vtu")]).unwrap();
    let scene = {
        let mut s = scene;
        s.camera = pbvr_viewer::with_image_size(&s.camera, 120, 90).unwrap();
        s
    };
    let mut s = Session::new(vec![v.clone()], scene.clone(), Box::new(CpuBackend::default()), 100.0).unwrap();
    s.step(true).unwrap();
    s.step(false).unwrap();
    s.request_picture().unwrap();
    let polled = s.poll_picture().unwrap().expect("the CPU's picture is on the host").clone();
    assert_eq!(polled.pixels, s.picture().pixels);
    let rest = s.rest_scene();
    assert_eq!((polled.width, polled.height), (rest.camera.width, rest.camera.height));
    // No waker on the CPU: nothing is read back there.
    assert!(!s.set_waker(Some(Arc::new(|| {}))));
    // The GPU backend, resident: the poll comes back within a few tries, equal to the
    // blocking read of the same frame drawn by a second session; the waker is told once,
    // by the picture (the frames' counters, read back before it, do not wake).
    let wakes = Arc::new(AtomicUsize::new(0));
    let gpu_session = |waker: Option<pbvr_gpu::Waker>| {
        let gpu = pbvr_gpu::GpuBackend::new(pbvr_gpu::GpuOptions::default())
            .unwrap_or_else(|e| panic!("GPU tests need a working adapter (CI: lavapipe, WGPU_BACKEND=vulkan): {e}"));
        let mut g = Session::new(vec![v.clone()], scene.clone(), Box::new(gpu), 100.0).unwrap();
        assert!(g.set_waker(waker));
        assert!(g.set_resident(true));
        g.step(true).unwrap();
        g.step(false).unwrap();
        g
    };
    let w = Arc::clone(&wakes);
    let mut g = gpu_session(Some(Arc::new(move || {
        w.fetch_add(1, Ordering::SeqCst);
    })));
    g.request_picture().unwrap();
    let mut got = None;
    for _ in 0..10_000 {
        if let Some(p) = g.poll_picture().unwrap() {
            got = Some(p.clone());
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    let got = got.expect("the picture came back");
    assert_eq!(wakes.load(Ordering::SeqCst), 1, "one wake for one picture");
    let mut other = gpu_session(None);
    let read = other.read_picture().unwrap().clone();
    assert_eq!(got.pixels, read.pixels);
    assert!(got.pixels.iter().any(|p| p.iter().any(|c| *c > 0.02)), "the picture is empty");
    // Polling with nothing asked for is an error, not a hang, once the copy is stale.
    g.step(true).unwrap();
    assert!(g.poll_picture().is_err());
}

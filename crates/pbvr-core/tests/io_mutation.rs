//! Seeded mutation test: thousands of truncations and byte flips of every
//! fixture; `load_bytes` must return (Ok or Err) without panicking, quickly,
//! and never ask the allocator for more than a bounded block.

mod common;
use common::{mutate, Rng};

use pbvr_core::io::load_bytes;
use std::alloc::{GlobalAlloc, Layout, System};
use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Records the largest single allocation request.
struct Watch;
static LARGEST: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Watch {
    unsafe fn alloc(&self, l: Layout) -> *mut u8 {
        LARGEST.fetch_max(l.size(), Ordering::Relaxed);
        unsafe { System.alloc(l) }
    }
    unsafe fn dealloc(&self, p: *mut u8, l: Layout) {
        unsafe { System.dealloc(p, l) }
    }
    unsafe fn realloc(&self, p: *mut u8, l: Layout, n: usize) -> *mut u8 {
        LARGEST.fetch_max(n, Ordering::Relaxed);
        unsafe { System.realloc(p, l, n) }
    }
}

#[global_allocator]
static A: Watch = Watch;

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/datasets");

#[test]
fn truncations_and_flips_never_panic_hang_or_overallocate() {
    let dir = PathBuf::from(DATA).join("fixtures");
    assert!(dir.is_dir(), "test data missing: {}", dir.display());
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).collect();
    files.sort();
    for extra in ["Cells_Hexahedron.vtu", "Cells_Wedge.vtu", "Hexahedron.vtu", "QuadraticTetra.vtu", "Cells_Tetra.vtk"]
    {
        files.push(PathBuf::from(DATA).join("classic/vtk-data").join(extra));
    }
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let (mut cases, mut ok, mut err) = (0usize, 0usize, 0usize);
    let mut worst = 0.0f64;
    let per_file = 400;
    for f in &files {
        let orig = std::fs::read(f).unwrap();
        for k in 0..per_file {
            let mut b = orig.clone();
            mutate(&mut b, k, b"99999999999", &mut rng);
            let t = std::time::Instant::now();
            let r = std::panic::catch_unwind(|| load_bytes(f, &b, &|_| {}));
            let dt = t.elapsed().as_secs_f64();
            worst = worst.max(dt);
            match r {
                Ok(Ok(_)) => ok += 1,
                Ok(Err(e)) => {
                    assert!(!e.to_string().is_empty());
                    err += 1
                }
                Err(_) => panic!("{}: mutation {k} panicked", f.display()),
            }
            assert!(dt < 2.0, "{}: mutation {k} took {dt:.2} s", f.display());
            cases += 1;
        }
    }
    let largest = LARGEST.load(Ordering::Relaxed);
    eprintln!("{cases} mutations: {ok} loaded, {err} refused; slowest {worst:.4} s; largest allocation {largest} B");
    assert!(cases >= 20000, "only {cases} cases");
    assert!(largest < 256 << 20, "an allocation of {largest} bytes");
}

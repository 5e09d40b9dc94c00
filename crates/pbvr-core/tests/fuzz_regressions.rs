//! The fuzz campaign's findings, kept (docs/reliability.md): every file under
//! `fuzz/regressions/TARGET/` runs through that target's own body (`fuzz/src/lib.rs`,
//! included here as a module, so this is the code libFuzzer ran) and must return — no panic,
//! no internal error — within a few seconds, allocating at most a bounded multiple of its
//! size. The folder of every target in `fuzz/fuzz_targets/` must exist (empty or not).

#[path = "../../../fuzz/src/lib.rs"]
#[allow(dead_code)]
mod fuzz;

mod common;
use common::alloc::{peak_during, serial, Counting};

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

#[global_allocator]
static A: Counting = Counting;

fn fuzz_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz")
}

fn names_in(dir: &Path, ext: Option<&str>) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| ext.is_none_or(|x| p.extension().is_some_and(|e| e == x)))
        .filter_map(|p| Some(p.file_stem()?.to_str()?.to_string()))
        .filter(|n| !n.starts_with('.'))
        .collect();
    v.sort();
    v
}

#[test]
fn every_target_has_a_body_and_a_regression_folder() {
    let _alone = serial();
    let targets = names_in(&fuzz_dir().join("fuzz_targets"), Some("rs"));
    let mut bodies: Vec<String> = fuzz::TARGETS.iter().map(|(n, _)| n.to_string()).collect();
    bodies.sort();
    assert_eq!(targets, bodies, "fuzz/fuzz_targets/ and fuzz::TARGETS differ");
    assert!(targets.len() >= 6, "{targets:?}");
    for t in &targets {
        let d = fuzz_dir().join("regressions").join(t);
        assert!(d.is_dir(), "missing regression folder {}", d.display());
    }
}

#[test]
fn regression_inputs_return_quickly_within_bounded_memory() {
    let _alone = serial();
    // Warm each body once (its folder, its small mesh, the bundled presets) so that what is
    // measured below is the input's own cost.
    for (_, body) in fuzz::TARGETS {
        body(b"");
    }
    let mut ran = 0;
    for (t, body) in fuzz::TARGETS {
        let dir = fuzz_dir().join("regressions").join(t);
        for name in names_in(&dir, None) {
            let path = std::fs::read_dir(&dir)
                .unwrap()
                .map(|e| e.unwrap().path())
                .find(|p| p.file_stem().and_then(|s| s.to_str()) == Some(name.as_str()))
                .unwrap();
            if path.extension().is_some_and(|e| e == "md") {
                continue;
            }
            let data = std::fs::read(&path).unwrap();
            let t0 = Instant::now();
            let (r, peak) = peak_during(|| std::panic::catch_unwind(|| body(&data)));
            let dt = t0.elapsed();
            if let Err(p) = r {
                let msg =
                    p.downcast_ref::<String>().cloned().or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()));
                panic!("{t}: {} panics again: {}", path.display(), msg.unwrap_or_default());
            }
            assert!(dt < Duration::from_secs(10), "{t}: {} took {dt:?}", path.display());
            // The readers' bound (docs/reliability.md), with room for the harness's own work.
            let bound = 64 * data.len() + (32 << 20);
            assert!(peak <= bound, "{t}: {} ({} B) peaked at {peak} B, above {bound}", path.display(), data.len());
            ran += 1;
        }
    }
    eprintln!("{ran} regression inputs ran");
}

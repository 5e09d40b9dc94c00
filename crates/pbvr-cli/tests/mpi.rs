//! `pbvr render --mpi` under `mpirun` (built with the feature `mpi`): 1, 2, 3 and 4 ranks write
//! the PNG the single-process `pbvr render` writes, byte for byte, on rfa (a spatial slice per
//! rank) and on a generated mesh split by `pbvr partition` (pieces per rank, both deals), in
//! paper and physical mode, with every compositing schedule; a rank that cannot read its
//! piece ends the job with a clear message and exit code 1, within a time limit. With
//! `--backend gpu` each rank splats its part on the GPU (lavapipe here) and the keys are
//! composited as the CPU's: the picture agrees with the single-process CPU render.
#![cfg(feature = "mpi")]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::{Duration, Instant};

fn shared() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared")
}

fn pbvr() -> &'static str {
    env!("CARGO_BIN_EXE_pbvr")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("pbvr-mpi-cli-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn check(o: Output, what: &str) -> Output {
    assert!(
        o.status.success(),
        "{what} failed: {}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// `pbvr ARGS` in one process.
fn single(args: &[&str]) -> Output {
    check(Command::new(pbvr()).args(args).output().unwrap(), &format!("pbvr {args:?}"))
}

/// `mpirun -n N pbvr ARGS`, killed after `limit`.
fn mpirun(n: usize, args: &[&str], limit: Duration) -> Output {
    let mut cmd = Command::new("timeout");
    cmd.arg(format!("{}", limit.as_secs()))
        .arg("mpirun")
        .args(["--allow-run-as-root", "--oversubscribe", "-n", &n.to_string(), pbvr()])
        .args(args)
        .env("OMPI_MCA_rmaps_base_oversubscribe", "1");
    cmd.output().expect("mpirun (Open MPI) must be installed: scripts/test.sh installs it")
}

fn same_png(a: &Path, b: &Path, what: &str) {
    let (x, y) = (std::fs::read(a).unwrap(), std::fs::read(b).unwrap());
    assert!(x == y, "{what}: {} and {} differ", a.display(), b.display());
}

const SMALL: [&str; 8] = ["--size", "200x140", "--subpixel-level", "2", "--ensembles", "2", "--particles", "800000"];

#[test]
fn rfa_slices_give_the_single_process_png_for_1_to_4_ranks() {
    let d = tmp("rfa");
    let scene = shared().join("scenes/rfa.json");
    let scene = scene.to_str().unwrap();
    for mode in ["paper", "physical"] {
        let want = d.join(format!("single-{mode}.png"));
        let mut args = vec!["render", scene, "-o", want.to_str().unwrap(), "--mode", mode];
        args.extend(SMALL);
        single(&args);
        for (n, schedule) in [(1, "tiles"), (2, "reduce"), (3, "binary-swap"), (4, "tiles"), (4, "binary-swap")] {
            let got = d.join(format!("mpi-{mode}-{n}-{schedule}.png"));
            let mut args = vec!["render", scene, "-o", got.to_str().unwrap(), "--mode", mode, "--mpi"];
            args.extend(SMALL);
            args.extend(["--composite", schedule]);
            check(mpirun(n, &args, Duration::from_secs(300)), &format!("{n} ranks {mode} {schedule}"));
            same_png(&want, &got, &format!("rfa {mode}, {n} ranks, {schedule}"));
        }
    }
    // Layers: the K-nearest merge.
    let want = d.join("single-layers.png");
    let mut args = vec!["render", scene, "-o", want.to_str().unwrap(), "--layers", "3"];
    args.extend(SMALL);
    single(&args);
    let got = d.join("mpi-layers.png");
    let mut args = vec!["render", scene, "-o", got.to_str().unwrap(), "--layers", "3", "--mpi"];
    args.extend(SMALL);
    check(mpirun(3, &args, Duration::from_secs(300)), "layers");
    same_png(&want, &got, "rfa, 3 layers, 3 ranks");
    std::fs::remove_dir_all(&d).ok();
}

/// `--mpi --backend gpu`: 2 ranks, each splatting its slice of rfa on its device, both modes;
/// the composited picture is the single-process CPU picture up to the device's f32 rounding
/// (≥ 99.5 % of pixels within 2/255), and the JSON names the GPU.
#[test]
fn ranks_splat_on_the_gpu_and_composite_like_the_cpu() {
    let d = tmp("gpu");
    let scene = shared().join("scenes/rfa.json");
    let scene = scene.to_str().unwrap();
    for mode in ["paper", "physical"] {
        let want = d.join(format!("single-{mode}.png"));
        let mut args = vec!["render", scene, "-o", want.to_str().unwrap(), "--mode", mode];
        args.extend(SMALL);
        single(&args);
        let got = d.join(format!("mpi-gpu-{mode}.png"));
        let mut args = vec!["render", scene, "-o", got.to_str().unwrap(), "--mode", mode, "--mpi", "--backend", "gpu"];
        args.extend(SMALL);
        args.push("--json");
        let o = check(mpirun(2, &args, Duration::from_secs(300)), &format!("2 ranks on the GPU, {mode}"));
        let line = String::from_utf8_lossy(&o.stdout).lines().find(|l| l.starts_with('{')).map(str::to_string);
        let v: serde_json::Value = serde_json::from_str(&line.expect("rank 0 prints the JSON")).unwrap();
        assert_eq!(v["backend"], "gpu", "{mode}: {v}");
        assert_eq!(v["mpi"]["ranks"], 2);
        let m = pbvr_core::compare::compare_files(&want, &got).unwrap();
        assert!(
            m.within_2 >= 0.995,
            "{mode}: the GPU ranks' picture is {:.3} % within 2/255 of the CPU's",
            100.0 * m.within_2
        );
    }
    // Layers are composited on the CPU only: refused with that advice.
    let got = d.join("mpi-gpu-layers.png");
    let mut args = vec!["render", scene, "-o", got.to_str().unwrap(), "--layers", "2", "--mpi", "--backend", "gpu"];
    args.extend(SMALL);
    let o = mpirun(2, &args, Duration::from_secs(300));
    assert!(!o.status.success(), "layers on GPU ranks should be refused");
    assert!(String::from_utf8_lossy(&o.stderr).contains("--backend cpu"), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn partitioned_pieces_per_rank_and_a_failing_rank() {
    let d = tmp("gen");
    let vtu = d.join("block.vtu");
    single(&["gen", "--cells", "40000", "--field", "gaussians", "-o", vtu.to_str().unwrap()]);
    let pvtu = d.join("block.pvtu");
    single(&["partition", vtu.to_str().unwrap(), "-n", "6", "-o", pvtu.to_str().unwrap()]);
    let scene = |mesh: &str| {
        format!(
            r#"{{"mesh": "{mesh}", "field": "gaussians",
  "camera": {{ "position": [2.3, -2.8, 1.7], "focal_point": [0.0, 0.0, 0.0], "view_up": [0.0, 0.0, 1.0], "view_angle": 30.0 }},
  "image": {{ "width": 160, "height": 120, "background": [0.02, 0.02, 0.04] }},
  "transfer_function": {{ "range": [0.0, 1.0], "colormap": "Inferno (matplotlib)",
    "opacity_points": [0.0, 0.0, 0.1, 0.0, 0.25, 0.12, 0.5, 0.5, 1.0, 0.95], "unit_distance": 0.05 }},
  "pbvr": {{ "subpixel_level": 3, "ensembles": 2, "seed": 7 }} }}"#
        )
    };
    let (s_vtu, s_pvtu) = (d.join("vtu.json"), d.join("pvtu.json"));
    std::fs::write(&s_vtu, scene("block.vtu")).unwrap();
    std::fs::write(&s_pvtu, scene("block.pvtu")).unwrap();
    for mode in ["physical", "paper"] {
        let extra: &[&str] = if mode == "paper" { &["--particles", "600000"] } else { &[] };
        let want = d.join(format!("single-{mode}.png"));
        let mut args = vec!["render", s_vtu.to_str().unwrap(), "-o", want.to_str().unwrap(), "--mode", mode];
        args.extend(extra);
        single(&args);
        // The .pvtu in one process.
        let one = d.join(format!("pvtu-{mode}.png"));
        let mut args = vec!["render", s_pvtu.to_str().unwrap(), "-o", one.to_str().unwrap(), "--mode", mode];
        args.extend(extra);
        single(&args);
        same_png(&want, &one, &format!("{mode}: the .pvtu in one process"));
        for (n, deal) in [(1, "size"), (2, "count"), (4, "size"), (4, "count")] {
            let got = d.join(format!("mpi-{mode}-{n}-{deal}.png"));
            let mut args = vec!["render", s_pvtu.to_str().unwrap(), "-o", got.to_str().unwrap(), "--mode", mode];
            args.extend(extra);
            args.extend(["--mpi", "--deal", deal]);
            check(mpirun(n, &args, Duration::from_secs(300)), &format!("{n} ranks, {deal}"));
            same_png(&want, &got, &format!("generated, {mode}, {n} ranks, deal by {deal}"));
        }
    }
    // A broken piece: every rank stops with exit code 1 and the failing rank says why.
    std::fs::write(d.join("block_4.vtu"), b"not a VTK file").unwrap();
    let out = d.join("broken.png");
    let t = Instant::now();
    let o = mpirun(
        4,
        &["render", s_pvtu.to_str().unwrap(), "-o", out.to_str().unwrap(), "--mpi", "--deal", "count"],
        Duration::from_secs(120),
    );
    let err = String::from_utf8_lossy(&o.stderr);
    assert_ne!(o.status.code(), Some(124), "the job hung until the timeout: {err}");
    assert!(!o.status.success(), "a broken piece must fail the job");
    assert!(err.contains("rank 3 of 4: loading the mesh") && err.contains("block_4.vtu"), "{err}");
    assert!(err.contains("failed on rank(s) [3] of 4"), "{err}");
    assert!(!out.exists(), "no picture after a failure");
    assert!(t.elapsed() < Duration::from_secs(100));
    std::fs::remove_dir_all(&d).ok();
}

/// `--mpi --shade`: each rank makes the gradients of its slice, with the whole mesh's range and
/// bounds for the floor; only the smooth normals of the vertices on the slices' shared faces
/// differ from one process (they average the rank's own cells: seams along the cuts, measured
/// 96.7 % of pixels within 2/255 and 51.7 dB at 3 ranks), and flat normals (each cell's own)
/// give the single-process PNG.
#[test]
fn shaded_ranks_draw_the_single_process_picture() {
    let d = tmp("shade");
    let scene = shared().join("scenes/rfa.json");
    let scene = scene.to_str().unwrap();
    let want = d.join("single.png");
    let mut args = vec!["render", scene, "-o", want.to_str().unwrap(), "--shade"];
    args.extend(SMALL);
    single(&args);
    let got = d.join("mpi.png");
    let mut args = vec!["render", scene, "-o", got.to_str().unwrap(), "--shade", "--mpi"];
    args.extend(SMALL);
    check(mpirun(3, &args, Duration::from_secs(300)), "3 shaded ranks");
    let m = pbvr_core::compare::compare_files(&want, &got).unwrap();
    assert!(
        m.within_2 >= 0.95 && m.psnr >= 45.0,
        "shaded ranks: {:.3} % within 2/255 of one process, {:.1} dB",
        100.0 * m.within_2,
        m.psnr
    );
    // Flat normals are each cell's own: the same PNG.
    let flat = d.join("flat.json");
    let mut s: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(scene).unwrap()).unwrap();
    s["mesh"] = serde_json::json!(shared().join("datasets/rfa.vtu"));
    s["shading"] = serde_json::json!({"normals": "flat"});
    std::fs::write(&flat, s.to_string()).unwrap();
    let flat = flat.to_str().unwrap();
    let (w, g) = (d.join("single-flat.png"), d.join("mpi-flat.png"));
    let mut args = vec!["render", flat, "-o", w.to_str().unwrap()];
    args.extend(SMALL);
    single(&args);
    let mut args = vec!["render", flat, "-o", g.to_str().unwrap(), "--mpi"];
    args.extend(SMALL);
    check(mpirun(3, &args, Duration::from_secs(300)), "3 ranks, flat normals");
    same_png(&w, &g, "rfa flat normals, 3 ranks");
    std::fs::remove_dir_all(&d).ok();
}

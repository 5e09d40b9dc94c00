//! `pbvr bench --json` prints exactly one JSON object with the keys issue 4
//! fixes (frame_ms, stages_ms, rates, roofline, peak RSS, settings), the hot
//! path allocates nothing after the first frame, and `--layers K` measures the
//! layered path.

use std::process::Command;

const SCENES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/scenes");

fn pbvr(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_pbvr")).args(args).output().expect("run pbvr")
}

#[test]
fn bench_json_has_every_key() {
    let scene = format!("{SCENES}/rfa_small.json");
    assert!(std::path::Path::new(&scene).is_file(), "test data missing: {scene}");
    let o = pbvr(&["bench", &scene, "--frames", "3", "--warmup", "1", "--json", "--size", "200x120"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = String::from_utf8(o.stdout).unwrap();
    assert_eq!(s.trim().lines().count(), 1, "exactly one JSON object");
    let v: serde_json::Value = serde_json::from_str(s.trim()).unwrap();
    for k in ["median", "min", "max"] {
        assert!(v["frame_ms"][k].as_f64().unwrap() > 0.0, "frame_ms.{k}");
        for st in ["prepare", "count_prefix", "generate_splat", "resolve", "readback"] {
            assert!(v["stages_ms"][st][k].is_number(), "stages_ms.{st}.{k}");
        }
    }
    assert_eq!(v["stages_ms"]["readback"]["median"], 0.0);
    // The device counters: zeros on the CPU but the host time, which is the whole draw.
    for k in ["submits", "host_waits", "upload_bytes", "readback_bytes"] {
        for s in ["median", "min", "max"] {
            assert_eq!(v[k][s], 0.0, "{k}.{s} on the CPU");
        }
    }
    assert!(v["host_ms"]["median"].as_f64().unwrap() > 0.0, "host_ms on the CPU");
    for k in ["candidates_per_s", "drawn_per_s", "peak_rss_bytes"] {
        assert!(v[k].as_f64().unwrap() > 0.0, "{k}");
    }
    for k in ["splat_only_per_s", "generate_only_per_s", "fraction", "memory_ms"] {
        assert!(v["roofline"][k].as_f64().unwrap() > 0.0, "roofline.{k}");
    }
    // The roofline's parts add up to its memory work, and that over the frame is the fraction.
    let parts = &v["roofline"]["parts_ms"];
    let sum: f64 =
        ["clear", "splat", "resolve"].iter().map(|k| parts[*k].as_f64().expect("roofline.parts_ms part")).sum();
    let memory = v["roofline"]["memory_ms"].as_f64().unwrap();
    assert!((sum - memory).abs() <= 1e-9 * memory.max(1.0), "parts {sum} ms, memory work {memory} ms");
    let fraction = v["roofline"]["fraction"].as_f64().unwrap();
    let frame = v["frame_ms"]["median"].as_f64().unwrap();
    assert!((fraction - memory / frame).abs() <= 1e-9 * fraction, "fraction {fraction} = {memory} / {frame}");
    // The frame's drawn particles are what the roofline splats (the particle count, not a time).
    let drawn = v["particles_per_frame"]["drawn"].as_f64().unwrap();
    let splatted = v["roofline"]["splat_only_particles"].as_f64().unwrap();
    let ensembles = v["settings"]["ensembles"].as_f64().unwrap();
    assert!((splatted - drawn).abs() <= ensembles + 0.5, "roofline splats {splatted}, the frame drew {drawn}");
    // The one-particle-per-subpixel floor: W·l × H·l × ensembles particles, at the rates the
    // roofline measured alone, with its clear and resolve.
    let o = &v["roofline"]["one_per_subpixel"];
    let set0 = &v["settings"];
    let l = set0["subpixel_level"].as_f64().unwrap();
    let (iw, ih) = (set0["image"][0].as_f64().unwrap(), set0["image"][1].as_f64().unwrap());
    let want = iw * l * ih * l * ensembles;
    assert_eq!(o["particles"].as_f64().unwrap(), want, "one_per_subpixel.particles");
    let r = &v["roofline"];
    let ms = parts["clear"].as_f64().unwrap()
        + parts["resolve"].as_f64().unwrap()
        + 1e3 * want / r["generate_only_per_s"].as_f64().unwrap()
        + 1e3 * want / r["splat_only_per_s"].as_f64().unwrap();
    let got = o["ms"].as_f64().unwrap();
    assert!((got - ms).abs() <= 1e-9 * ms, "one_per_subpixel.ms {got}, recomputed {ms}");
    assert!((o["frame_over_floor"].as_f64().unwrap() - frame / got).abs() <= 1e-9 * frame / got);
    assert_eq!(v["splat_kernels"]["identical"], true);
    assert_eq!(v["splat_kernels"]["pipeline"], "atomic", "the pipeline's default kernel");
    assert_eq!(v["splat_kernels"]["pipeline_per_s"], v["splat_kernels"]["atomic_per_s"]);
    let set = &v["settings"];
    for k in ["cells", "particles", "subpixel_level", "image", "threads", "backend", "adapter"] {
        assert!(set.get(k).is_some(), "settings.{k}");
    }
    assert_eq!(set["cells"], 54596);
    assert_eq!(set["image"], serde_json::json!([200, 120]));
    let a = &v["allocations_per_frame_after_first"];
    assert_eq!(a["generate_splat"], 0, "generate+splat allocates after the first frame");
    assert_eq!(a["resolve"], 0, "resolve allocates after the first frame");
}

/// `--layers 4` times the layered path: the settings say so, and the frame draws k(4) times the
/// candidates of one layer (3D superimposing's density factor, 1/(1 − 512^(−1/4))).
#[test]
fn bench_layers_times_the_layered_path() {
    let scene = format!("{SCENES}/rfa_small.json");
    let run = |layers: &str| -> serde_json::Value {
        let o = pbvr(&[
            "bench",
            &scene,
            "--frames",
            "2",
            "--warmup",
            "0",
            "--json",
            "--size",
            "160x100",
            "--no-roofline",
            "--layers",
            layers,
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_str(String::from_utf8(o.stdout).unwrap().trim()).unwrap()
    };
    let (one, four) = (run("1"), run("4"));
    assert_eq!(one["settings"]["layers"], 1);
    assert_eq!(four["settings"]["layers"], 4);
    let k = 1.0 / (1.0 - (1.0f64 / 512.0).powf(0.25));
    let ratio = four["particles_per_frame"]["candidates"].as_f64().unwrap()
        / one["particles_per_frame"]["candidates"].as_f64().unwrap();
    assert!((ratio / k - 1.0).abs() < 0.02, "candidates ratio {ratio}, want {k}");
}

/// The committed inside-view benchmark scenes (benches/inside, scripts/bench_inside.sh) stay
/// valid: each renders at a small size and one ensemble to a picture that is not black, and the
/// two cameras inside the mesh report candidates clipped away at the frustum. The block
/// scene's mesh is generated (small) beside a copy of the scene.
#[test]
fn inside_benchmark_scenes_render() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../benches/inside");
    let tmp = std::env::temp_dir().join(format!("pbvr-inside-scenes-{}", std::process::id()));
    std::fs::create_dir_all(&tmp).unwrap();
    let block = tmp.join("block_333k.vtu");
    let g = pbvr(&["gen", "--cells", "20000", "-o", block.to_str().unwrap()]);
    assert!(g.status.success(), "{}", String::from_utf8_lossy(&g.stderr));
    std::fs::copy(dir.join("block_centre.json"), tmp.join("block_centre.json")).unwrap();
    let scenes = [
        dir.join("rfa_inside.json"),
        dir.join("fighter_inside.json"),
        dir.join("fighter_opaque.json"),
        dir.join("fighter_shared_opacity.json"),
        tmp.join("block_centre.json"),
    ];
    for s in &scenes {
        assert!(s.is_file(), "scene missing: {}", s.display());
        let out = tmp.join("x.png");
        let o = pbvr(
            &["render", s.to_str().unwrap(), "--size", "64x48", "--ensembles", "1", "--json", "-o"]
                .iter()
                .copied()
                .chain([out.to_str().unwrap()])
                .collect::<Vec<_>>(),
        );
        assert!(o.status.success(), "{}: {}", s.display(), String::from_utf8_lossy(&o.stderr));
        let text = String::from_utf8(o.stdout).unwrap();
        let v: serde_json::Value = serde_json::from_str(&text[text.find('{').unwrap()..]).unwrap();
        assert_eq!(v["mode"], "physical", "{}", s.display());
        assert!(v["candidates"].as_f64().unwrap() > 0.0, "{}: nothing drawn", s.display());
        let img = image::open(&out).unwrap().to_rgb8();
        assert!(img.pixels().any(|p| p.0.iter().any(|c| *c > 10)), "{}: black picture", s.display());
        // Cameras inside the tissue and the block: cells around the eye are clipped to the frustum.
        let inside = s.ends_with("rfa_inside.json") || s.ends_with("block_centre.json");
        if inside {
            assert!(v["candidates_clipped"].as_f64().unwrap() > 0.0, "{}: nothing clipped: {v}", s.display());
        }
    }
    std::fs::remove_dir_all(&tmp).ok();
}

/// `pbvr bench --backend gpu` (lavapipe here): per frame one submission and one wait, uploads of
/// a few parameters once the mesh is resident, and a read-back of the 8-bit picture plus the
/// counters, in both modes at 4 ensembles (`--ensembles` honoured: the settings say 4 and the
/// frame draws 4 ensembles in that one submission).
#[test]
fn gpu_bench_counts_one_submission_and_one_wait_per_frame() {
    let scene = format!("{SCENES}/rfa_small.json");
    let (w, h) = (300u64, 200u64);
    for (mode, extra) in [("paper", &["--particles", "400000"][..]), ("physical", &[][..])] {
        let mut args = vec![
            "bench",
            &scene,
            "--backend",
            "gpu",
            "--mode",
            mode,
            "--ensembles",
            "4",
            "--frames",
            "3",
            "--warmup",
            "1",
            "--size",
            "300x200",
            "--no-roofline",
            "--json",
        ];
        args.extend_from_slice(extra);
        let o = pbvr(&args);
        assert!(o.status.success(), "{mode}: {}", String::from_utf8_lossy(&o.stderr));
        let v: serde_json::Value = serde_json::from_str(String::from_utf8(o.stdout).unwrap().trim()).unwrap();
        assert_eq!(v["settings"]["backend"], "gpu");
        assert_eq!(v["settings"]["ensembles"], 4, "{mode}: --ensembles");
        let max = |k: &str| v[k]["max"].as_f64().unwrap_or_else(|| panic!("{mode}: {k}.max missing: {v}"));
        assert!(
            max("submits") <= 2.0 && v["submits"]["min"].as_f64().unwrap() >= 1.0,
            "{mode}: submits {}",
            v["submits"]
        );
        assert!(max("host_waits") <= 1.0, "{mode}: host_waits {}", v["host_waits"]);
        assert!(max("upload_bytes") <= 64.0 * 1024.0, "{mode}: upload_bytes {}", v["upload_bytes"]);
        let readback = max("readback_bytes");
        assert!(
            readback >= (w * h * 4) as f64 && readback <= (w * h * 4 + 4096) as f64,
            "{mode}: readback_bytes {readback}"
        );
        assert!(v["stages_ms"]["readback"]["median"].as_f64().unwrap() > 0.0, "{mode}: the wait is timed");
        assert!(v["particles_per_frame"]["drawn"].as_f64().unwrap() > 0.0, "{mode}: nothing drawn");
    }
}

/// A bare mesh is benched with ParaView's defaults, as `pbvr render` takes it: the same
/// drawn particles as the render of the same bare mesh at the same size.
#[test]
fn bench_takes_a_bare_mesh() {
    let mesh = format!("{SCENES}/../datasets/rfa.vtu");
    let o = pbvr(&[
        "bench",
        &mesh,
        "--frames",
        "1",
        "--warmup",
        "0",
        "--degrees",
        "0",
        "--json",
        "--size",
        "120x90",
        "--no-roofline",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let out = std::env::temp_dir().join(format!("pbvr-bench-bare-{}.png", std::process::id()));
    let r = pbvr(&["render", &mesh, "-o", out.to_str().unwrap(), "--size", "120x90", "--json"]);
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let rv: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert!(v["frame_ms"]["median"].as_f64().unwrap() > 0.0);
    let n = |x: &serde_json::Value| x.as_f64().unwrap();
    assert_eq!(n(&v["particles_per_frame"]["candidates"]), n(&rv["candidates"]));
    assert_eq!(n(&v["particles_per_frame"]["drawn"]), n(&rv["drawn"]));
}

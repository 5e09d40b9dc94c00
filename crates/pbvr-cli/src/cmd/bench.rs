//! `pbvr bench SCENE.json`: renders N frames (after W warm-up frames), turning
//! the camera a few degrees about its view-up axis between frames, and reports
//! per-stage median/min/max times, particle rates, peak memory, allocations per
//! stage (counted by the binary's allocator), the roofline (the frame's memory work alone) and the splat
//! kernels on random particles; one JSON object with `--json`.

use anyhow::{bail, Result};
use pbvr_core::backend::{Backend, SplatKind};
use pbvr_core::bench;
use pbvr_core::scene::SceneSpec;
use pbvr_core::{Control, Frame, Picture, RenderStats, Scene};
use serde_json::{json, Value};
use std::path::PathBuf;
use std::time::Instant;

/// Arguments of `pbvr bench`.
#[derive(clap::Args)]
pub struct Args {
    /// Scene file (docs/scene.md), or a mesh file to bench with ParaView's defaults as
    /// `pbvr render` takes it (a partial scene's missing blocks take them too).
    scene: PathBuf,
    /// Timed frames.
    #[arg(long, default_value_t = 10)]
    frames: usize,
    /// Untimed frames first (buffers are allocated by the first).
    #[arg(long, default_value_t = 2)]
    warmup: usize,
    /// Degrees the camera turns about its view-up axis between frames.
    #[arg(long, default_value_t = 3.0)]
    degrees: f64,
    /// Splat of the pipeline: atomic (straight atomic min; faster on the pipeline's cell-coherent
    /// particles, measured interleaved) or binned (sorted by tile first, then plain stores under a
    /// tile lock; faster on random particles); both give the same buffer.
    #[arg(long, default_value = "atomic", value_parser = ["atomic", "binned"])]
    splat: String,
    /// Skip the roofline and the splat kernels (faster; their JSON fields are null).
    #[arg(long)]
    no_roofline: bool,
    #[command(flatten)]
    overrides: crate::cmd::overrides::Overrides,
    /// Print one JSON object on stdout instead of the summary.
    #[arg(long)]
    json: bool,
}

/// Peak resident set (VmHWM) in bytes, if the kernel tells.
pub fn peak_rss_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

fn stat(v: &[f64]) -> Value {
    let [median, min, max] = bench::summary(v);
    json!({"median": median, "min": min, "max": max})
}

/// Runs `pbvr bench`.
pub fn run(a: Args) -> Result<()> {
    if a.frames == 0 || a.frames > 100_000 || a.warmup > 100_000 {
        bail!("--frames must be in 1..=100000 and --warmup at most 100000");
    }
    if !a.degrees.is_finite() {
        bail!("--degrees must be finite");
    }
    let mut spec = match crate::cmd::render::is_scene_file(&a.scene)? {
        true => SceneSpec::load(&a.scene)?,
        false => SceneSpec::bare(&a.scene),
    };
    a.overrides.apply_spec(&mut spec)?;
    let size = a.overrides.size()?;
    let kind = if a.splat == "atomic" { SplatKind::Atomic } else { SplatKind::Binned };
    let t = Instant::now();
    let mesh_path = spec.mesh.clone().ok_or_else(|| anyhow::anyhow!("scene: key 'mesh': missing"))?;
    let mut loaded = crate::cmd::info::load_with_bar(&mesh_path)?;
    pbvr_core::derive::apply(&mut loaded.mesh, &spec.derived_fields)?;
    let load_ms = t.elapsed().as_secs_f64() * 1e3;
    let cells_in_file: usize = loaded.report.cells_in.values().sum();
    let (scene, _taken) = spec.complete(&loaded.mesh, cells_in_file, size)?;
    let mesh = &loaded.mesh;
    let threads = a.overrides.threads;
    let pool = match threads {
        Some(t) if t == 0 || t > 4096 => bail!("--threads must be in 1..=4096, got {t}"),
        Some(t) => rayon::ThreadPoolBuilder::new().num_threads(t).build()?,
        None => rayon::ThreadPoolBuilder::new().build()?,
    };
    pool.install(|| measure(&a, &scene, mesh, kind, load_ms))
}

fn measure(a: &Args, scene: &Scene, mesh: &pbvr_core::Mesh, kind: SplatKind, load_ms: f64) -> Result<()> {
    let backend = crate::cmd::backend::choose(a.overrides.backend.as_deref().unwrap_or("cpu"), kind)?;
    let caps = backend.capabilities();
    let mut frame = Frame::new(backend);
    // Every frame of the run shares the view-independent plan (paper mode: the whole plan).
    frame.reuse_paper_plan = true;
    let mut records: Vec<RenderStats> = Vec::with_capacity(a.frames);
    let counter = || crate::alloc_count::allocations();
    let control = Control { allocations: Some(&counter), ..Default::default() };
    let mut picture = Picture::filled(scene.camera.width, scene.camera.height, [0.0; 3]);
    let mut frame_scene = scene.clone();
    let mut plan_cache_ms = 0.0;
    for f in 0..a.warmup + a.frames {
        frame_scene.camera = bench::rotate(&scene.camera, a.degrees * f as f64)?;
        let rec = frame.render_into(mesh, &frame_scene, control, &mut picture)?;
        if f == 0 {
            plan_cache_ms = frame.plan_cache_ms();
        }
        if f >= a.warmup {
            records.push(rec);
        }
    }
    let peak_frames = peak_rss_bytes();
    let col = |g: fn(&RenderStats) -> f64| records.iter().map(g).collect::<Vec<f64>>();
    let frame_ms = col(|r| r.frame_ms);
    let [frame_med, ..] = bench::summary(&frame_ms);
    let n = records.len() as f64;
    let candidates = records.iter().map(|r| r.candidates as f64).sum::<f64>() / n;
    let accepted = records.iter().map(|r| r.accepted as f64).sum::<f64>() / n;
    let drawn = records.iter().map(|r| r.drawn as f64).sum::<f64>() / n;
    let gen = col(|r| r.stages_ms.generate_splat);
    let [gen_med, ..] = bench::summary(&gen);
    let per_s = |x: f64, ms: f64| x / (ms * 1e-3).max(1e-12);
    let candidates_per_s = per_s(candidates, frame_med);
    // Allocations after the first timed frame (the first frame made the buffers).
    let allocs = |g: fn(&RenderStats) -> u64| records.iter().skip(1).map(g).max().unwrap_or(0);
    let allocations = json!({
        "prepare": allocs(|r| r.allocations.prepare),
        "count_prefix": allocs(|r| r.allocations.count),
        "generate_splat": allocs(|r| r.allocations.generate_splat),
        "resolve": allocs(|r| r.allocations.resolve),
    });

    // Roofline and kernels: the first timed frame's camera, outside the frame timing. The
    // roofline is the frame's unavoidable memory work (clear, splat of its drawn particles,
    // resolve), each part timed alone, over the frame: at most 1 but for noise. One layer
    // only (3D superimposing's buffer is another).
    let (roof, kernels) = if a.no_roofline || caps.name != "cpu" || scene.pbvr.layers > 1 {
        (Value::Null, Value::Null)
    } else {
        frame_scene.camera = bench::rotate(&scene.camera, a.degrees * a.warmup as f64)?;
        let ensembles = scene.pbvr.ensembles;
        let (roof, (w, h)) = frame.inspect(mesh, &frame_scene, |r| -> Result<_> {
            Ok((bench::roofline(r, kind, drawn.round() as u64, ensembles)?, (r.view.width, r.view.height)))
        })??;
        drop(frame);
        let k = bench::splat_kernels(w, h, 12_000_000, kind)?;
        let parts = roof.parts_ms;
        // The floor of any frame that leaves no subpixel empty (an opaque view): one particle
        // per subpixel per ensemble, generated and splatted at this run's rates measured alone,
        // with the buffer cleared and resolved as the frame does.
        let floor_particles = w as f64 * h as f64 * ensembles.max(1) as f64;
        let floor_ms = parts.clear
            + parts.resolve
            + 1e3 * floor_particles / roof.generate_only_per_s.max(1e-9)
            + 1e3 * floor_particles / roof.splat_only_per_s.max(1e-9);
        (
            json!({
                "fraction": parts.total() / frame_med.max(1e-9),
                "parts_ms": parts,
                "memory_ms": parts.total(),
                "fraction_generate_splat": parts.splat / gen_med.max(1e-9),
                "splat_only_per_s": roof.splat_only_per_s,
                "generate_only_per_s": roof.generate_only_per_s,
                "splat_only_particles": roof.splat_only_particles,
                "precomputed_particles": roof.precomputed,
                "checksum": roof.checksum,
                "one_per_subpixel": {
                    "particles": floor_particles,
                    "ms": floor_ms,
                    "frame_over_floor": frame_med / floor_ms.max(1e-9),
                },
            }),
            serde_json::to_value(k)?,
        )
    };
    let peak_total = peak_rss_bytes();
    let cam = &scene.camera;
    let p = &scene.pbvr;
    let settings = json!({
        "scene": a.scene.display().to_string(),
        "mode": p.effective_mode(),
        "cells": mesh.tets.len(),
        "cells_sampled": records.first().map(|r| r.cells_sampled),
        "layers": p.layers,
        "particles": if p.effective_mode() == pbvr_core::scene::Mode::Paper { p.particles } else { None },
        "candidates_per_frame": candidates,
        "subpixel_level": p.subpixel_level,
        "image": [cam.width, cam.height],
        "ensembles": p.ensembles,
        "seed": p.seed,
        "threads": rayon::current_num_threads(),
        "backend": caps.name,
        "adapter": if caps.name == "cpu" { "none (CPU backend)".to_string() } else { caps.device.clone() },
        "key_packing": caps.key_packing,
        "splat": kind,
        "frames": a.frames,
        "warmup": a.warmup,
        "degrees_per_frame": a.degrees,
        "load_ms": load_ms,
        "plan_cache_ms": plan_cache_ms,
    });
    let v = json!({
        "frame_ms": stat(&frame_ms),
        "stages_ms": {
            "prepare": stat(&col(|r| r.stages_ms.prepare)),
            "count_prefix": stat(&col(|r| r.stages_ms.count_prefix)),
            "generate_splat": stat(&gen),
            "resolve": stat(&col(|r| r.stages_ms.resolve)),
            "readback": stat(&col(|r| r.device.wait_ms)),
        },
        "submits": stat(&col(|r| r.device.submits as f64)),
        "host_waits": stat(&col(|r| r.device.host_waits as f64)),
        "upload_bytes": stat(&col(|r| r.device.upload_bytes as f64)),
        "readback_bytes": stat(&col(|r| r.device.readback_bytes as f64)),
        "host_ms": stat(&col(|r| r.device.host_ms)),
        "candidates_per_s": candidates_per_s,
        "accepted_per_s": per_s(accepted, frame_med),
        "drawn_per_s": per_s(drawn, frame_med),
        "particles_per_frame": {"candidates": candidates, "accepted": accepted, "drawn": drawn},
        "roofline": roof,
        "splat_kernels": kernels,
        "allocations_per_frame_after_first": allocations,
        "peak_rss_bytes": peak_frames,
        "peak_rss_bytes_with_roofline": peak_total,
        "settings": settings,
    });
    if a.json {
        println!("{v}");
        return Ok(());
    }
    print_summary(&v);
    Ok(())
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

fn print_summary(v: &Value) {
    let s = &v["settings"];
    println!(
        "{}: {} cells, {} mode, particles {}, l = {}, {}x{}, {} ensemble(s), {} layer(s), {} threads, backend {} ({}), splat {}",
        s["scene"].as_str().unwrap_or(""),
        s["cells"],
        s["mode"].as_str().unwrap_or(""),
        s["particles"],
        s["subpixel_level"],
        s["image"][0],
        s["image"][1],
        s["ensembles"],
        s["layers"],
        s["threads"],
        s["backend"].as_str().unwrap_or(""),
        s["adapter"].as_str().unwrap_or(""),
        s["splat"].as_str().unwrap_or(""),
    );
    println!("{} frames after {} warm-up, camera turned {}°/frame", s["frames"], s["warmup"], s["degrees_per_frame"]);
    println!("stage            median      min      max  (ms)");
    for k in ["prepare", "count_prefix", "generate_splat", "resolve", "readback"] {
        let st = &v["stages_ms"][k];
        println!("  {k:<14} {:>8.2} {:>8.2} {:>8.2}", f(&st["median"]), f(&st["min"]), f(&st["max"]));
    }
    let fr = &v["frame_ms"];
    println!("  {:<14} {:>8.2} {:>8.2} {:>8.2}", "frame", f(&fr["median"]), f(&fr["min"]), f(&fr["max"]));
    let d = |k: &str| f(&v[k]["median"]);
    println!(
        "  device, per frame (medians): {} submits, {} host waits, {:.1} KiB up, {:.1} KiB read back, host {:.2} ms",
        d("submits"),
        d("host_waits"),
        d("upload_bytes") / 1024.0,
        d("readback_bytes") / 1024.0,
        d("host_ms")
    );
    let pf = &v["particles_per_frame"];
    println!(
        "particles/frame: {:.0} candidates, {:.0} accepted, {:.0} drawn; {:.1} M candidates/s, {:.2} M drawn/s",
        f(&pf["candidates"]),
        f(&pf["accepted"]),
        f(&pf["drawn"]),
        f(&v["candidates_per_s"]) / 1e6,
        f(&v["drawn_per_s"]) / 1e6
    );
    let r = &v["roofline"];
    if !r.is_null() {
        let p = &r["parts_ms"];
        println!(
            "roofline: memory work alone {:.2} ms (clear {:.2}, splat {:.2}, resolve {:.2}) = {:.3} of the frame; the splat {:.3} of generate+splat",
            f(&r["memory_ms"]),
            f(&p["clear"]),
            f(&p["splat"]),
            f(&p["resolve"]),
            f(&r["fraction"]),
            f(&r["fraction_generate_splat"])
        );
        println!(
            "  splat alone {:.1} M/s ({:.0} drawn particles), generate alone {:.1} M candidates/s",
            f(&r["splat_only_per_s"]) / 1e6,
            f(&r["splat_only_particles"]),
            f(&r["generate_only_per_s"]) / 1e6
        );
        let o = &r["one_per_subpixel"];
        println!(
            "  one particle per subpixel per ensemble ({:.0}), generated and splatted alone: {:.2} ms; the frame is {:.2}x that",
            f(&o["particles"]),
            f(&o["ms"]),
            f(&o["frame_over_floor"])
        );
        let k = &v["splat_kernels"];
        println!(
            "splat kernels, {:.0} random particles into {}x{} subpixels: naive 1 thread {:.1} M/s, atomic {:.1} M/s, binned {:.1} M/s ({:.2}x naive, identical: {}); the pipeline's ({}) {:.2}x naive",
            f(&k["particles"]),
            k["buffer"][0],
            k["buffer"][1],
            f(&k["naive_1thread_per_s"]) / 1e6,
            f(&k["atomic_per_s"]) / 1e6,
            f(&k["binned_per_s"]) / 1e6,
            f(&k["binned_vs_naive"]),
            k["identical"],
            k["pipeline"].as_str().unwrap_or(""),
            f(&k["pipeline_vs_naive"])
        );
    }
    let al = &v["allocations_per_frame_after_first"];
    println!(
        "allocations per frame after the first: prepare {}, count/prefix {}, generate+splat {}, resolve {}",
        al["prepare"], al["count_prefix"], al["generate_splat"], al["resolve"]
    );
    println!(
        "peak RSS: {:.1} MB (frames), {:.1} MB (with roofline)",
        f(&v["peak_rss_bytes"]) / 1e6,
        f(&v["peak_rss_bytes_with_roofline"]) / 1e6
    );
}

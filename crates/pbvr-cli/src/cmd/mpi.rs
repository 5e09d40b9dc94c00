//! `pbvr render SCENE -o OUT.png --mpi` (feature `mpi`): the command-line side of distributed
//! rendering. Each rank loads its part of the mesh, the ranks agree on the global bounds, the
//! fields' ranges and cell count (so the scene's defaults are the whole mesh's) and paper
//! mode's V_grid, a `Frame` over `pbvr_mpi::driver::MpiBackend` draws, and rank 0 writes
//! the picture and prints the summary (particle counts summed over the ranks).

use super::overrides::Overrides;
use anyhow::{bail, Result};
use pbvr_core::backend::{CpuBackend, SplatKind};
use pbvr_core::backend::{DrawStats, Prepared};
use pbvr_core::scene::SceneSpec;
use pbvr_core::{Frame, Mode, Picture};
use pbvr_gpu::{GpuBackend, GpuOptions};
use pbvr_mpi::deal::By;
use pbvr_mpi::driver::{load_part, KeySplat, MpiBackend, Ranks};
use pbvr_mpi::Schedule;
use serde_json::json;
use std::path::Path;
use std::time::Instant;

/// Runs a distributed render (every rank runs this).
#[allow(clippy::too_many_arguments)]
pub fn run(
    output: &Path,
    overrides: &Overrides,
    method: &str,
    composite: &str,
    deal: &str,
    json: bool,
    spec: SceneSpec,
    image_size: Option<(u32, u32)>,
) -> Result<()> {
    let Some(ranks) = Ranks::init() else { bail!("MPI was already initialized") };
    let t0 = Instant::now();
    if method != "particles" {
        bail!("--mpi renders particles only (the ray caster is single-process)");
    }
    let on_gpu = match overrides.backend.as_deref() {
        None | Some("cpu") => false,
        Some("gpu") => true,
        Some(other) => bail!("--mpi draws with --backend cpu or gpu (one device per rank), got '{other}'"),
    };
    let schedule = Schedule::parse(composite).unwrap_or(Schedule::Tiles);
    let by = if deal == "count" { By::Count } else { By::Size };
    if let Some(t) = overrides.threads {
        rayon::ThreadPoolBuilder::new().num_threads(t).build_global().ok();
    }
    let (rank, size) = (ranks.rank(), ranks.size());

    // Each rank's part; all stop together if one cannot read its part.
    let Some(path) = spec.mesh.clone() else { bail!("scene: key 'mesh': missing") };
    let loaded = load_part(&path, rank, size, by);
    let (mut mesh, part) = ranks.agree("loading the mesh", loaded).map_err(anyhow::Error::msg)?;
    let load_ms = t0.elapsed().as_secs_f64() * 1e3;
    // Derived fields per rank, on its part (their ranges are then agreed with the others').
    let derived = pbvr_core::derive::apply(&mut mesh, &spec.derived_fields).map_err(|e| e.to_string());
    ranks.agree("deriving fields", derived).map_err(anyhow::Error::msg)?;
    mesh.bounds = ranks.bounds(mesh.bounds);
    // Defaults the scene leaves to the mesh come from the whole mesh: its fields' ranges and
    // its cell count (the bounds are global already).
    for f in &mut mesh.fields {
        let (lo, hi) = (
            if f.min.is_nan() { f64::INFINITY } else { f.min },
            if f.max.is_nan() { f64::NEG_INFINITY } else { f.max },
        );
        let (lo, hi) = (-ranks.max(-lo), ranks.max(hi));
        (f.min, f.max) = if lo > hi { (f64::NAN, f64::NAN) } else { (lo, hi) };
    }
    let cells_total = ranks.sum_u64(mesh.tets.len() as u64) as usize;
    let completed = spec.complete(&mesh, cells_total, image_size).map_err(|e| e.to_string());
    let (scene, taken) = ranks.agree("completing the scene", completed).map_err(anyhow::Error::msg)?;
    if ranks.is_root() && !taken.is_empty() && !json {
        println!("defaults: {}", taken.join("; "));
    }

    // Paper mode's V_grid is the visible volume of the whole mesh: the sum over the ranks.
    let v = pbvr_core::scene_visible_volume(&mesh, &scene).map_err(|e| e.to_string());
    let v = ranks.agree("preparing the scene", v).map_err(anyhow::Error::msg)?;
    let v_grid = ranks.sum(v);
    let mut backend = MpiBackend::new(&ranks, CpuBackend::new(SplatKind::Atomic), schedule);
    if on_gpu {
        // Every rank opens its device (the first adapter); all stop together if one cannot.
        let gpu = GpuBackend::new(GpuOptions::default()).map_err(|e| format!("--backend gpu: {e}"));
        let gpu = ranks.agree("opening the GPU", gpu).map_err(anyhow::Error::msg)?;
        backend = backend.with_device(Box::new(GpuKeys(gpu)));
    }
    let mut frame = Frame::new(backend);
    if scene.pbvr.effective_mode() == Mode::Paper {
        frame.set_visible_volume(Some(v_grid));
    }

    // From here an error on one rank could leave the others in a collective: abort them all.
    let mut pic = Picture::filled(scene.camera.width, scene.camera.height, [0.0; 3]);
    let stats = match frame.render_into(&mesh, &scene, Default::default(), &mut pic) {
        Ok(s) => s,
        Err(e) => ranks.abort(&format!("rendering: {e}")),
    };
    let comp = frame.backend().stats;
    let (candidates, accepted, drawn) =
        (ranks.sum_u64(stats.candidates), ranks.sum_u64(stats.accepted), ranks.sum_u64(stats.drawn));
    let (sampled, skipped, culled) =
        (ranks.sum_u64(stats.cells_sampled), ranks.sum_u64(stats.cells_skipped), ranks.sum_u64(stats.cells_culled));
    let bytes_total = ranks.sum_u64(comp.bytes_sent);
    let bytes_max = ranks.max(comp.bytes_sent as f64);
    let composite_ms_max = ranks.max(comp.ms);
    let splat_ms_max = ranks.max(comp.splat_ms);
    let cells = ranks.sum_u64(part.cells as u64);
    let cells_max = ranks.max(part.cells as f64);
    let frame_ms_max = ranks.max(stats.frame_ms);
    if !ranks.is_root() {
        return Ok(());
    }
    let t = Instant::now();
    if let Err(e) = pic.save_png(output) {
        ranks.abort(&format!("writing {}: {e}", output.display()));
    }
    let write_ms = t.elapsed().as_secs_f64() * 1e3;
    if json {
        let mut v = serde_json::to_value(&stats)?;
        if let serde_json::Value::Object(m) = &mut v {
            m.insert("output".into(), json!(output.display().to_string()));
            for (k, x) in [
                ("candidates", candidates),
                ("accepted", accepted),
                ("drawn", drawn),
                ("cells_sampled", sampled),
                ("cells_skipped", skipped),
                ("cells_culled", culled),
                ("cells_total", cells),
            ] {
                m.insert(k.into(), json!(x));
            }
            m.insert(
                "mpi".into(),
                json!({
                    "ranks": size,
                    "schedule": schedule.name(),
                    "part": part,
                    "cells_max_per_rank": cells_max,
                    "buffers": comp.buffers,
                    "bytes_sent_total": bytes_total,
                    "bytes_sent_max": bytes_max,
                    "composite_ms_max": composite_ms_max,
                    "splat_ms_max": splat_ms_max,
                    "frame_ms_max": frame_ms_max,
                    "load_ms_rank0": load_ms,
                    "write_ms": write_ms,
                }),
            );
        }
        println!("{v}");
    } else {
        println!(
            "{}: {}x{}, {:?} mode, l = {}, {} ensemble(s), seed {}, {} ranks ({} of the mesh), {} compositing",
            output.display(),
            stats.width,
            stats.height,
            stats.mode,
            stats.subpixel_level,
            stats.ensembles,
            stats.seed,
            size,
            part.how,
            schedule.name()
        );
        println!("cells: {cells} total ({cells_max} most on one rank), {sampled} sampled, {skipped} skipped, {culled} culled");
        println!("particles: {candidates} generated, {accepted} accepted, {drawn} drawn");
        println!(
            "time: frame {frame_ms_max:.1} ms (slowest rank), splat {splat_ms_max:.1} ms, compositing {composite_ms_max:.1} ms; \
             {:.2} MB sent in all ({:.2} MB most by one rank)",
            bytes_total as f64 / 1e6,
            bytes_max / 1e6
        );
    }
    Ok(())
}

/// This rank's GPU splatting its part of the mesh; the keys go to the ranks' compositing.
struct GpuKeys(GpuBackend);

impl KeySplat for GpuKeys {
    fn name(&self) -> String {
        "gpu".into()
    }

    fn splat_keys(&mut self, frame: &Prepared<'_>, ensemble: u32, keys: &mut [u64]) -> pbvr_core::Result<DrawStats> {
        self.0.splat_keys(frame, ensemble, keys).map_err(pbvr_gpu::to_core)
    }
}

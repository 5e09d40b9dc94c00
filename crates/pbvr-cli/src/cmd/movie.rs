//! `pbvr movie SCENE|MESH|SERIES -o out.gif|out.mp4|DIR/`: an orbit of the
//! scene's camera (`--orbit DEGREES`, the whole sweep) and a `.pvd` series
//! played across the frames, drawn on one frame (`pbvr_core::movie`) with a
//! progress bar and the time left; Ctrl-C keeps the frames done so far.

use anyhow::{Context, Result};
use pbvr_core::backend::SplatKind;
use pbvr_core::movie::{self, Plan, Source};
use pbvr_core::scene::{defaults, SceneSpec};
use pbvr_core::series::{Series, Steps};
use pbvr_core::{Control, Frame};
use serde_json::json;
use std::path::PathBuf;
use std::time::Instant;

use super::overrides::Overrides;

/// Arguments of `pbvr movie`.
#[derive(clap::Args)]
pub struct Args {
    /// Scene file (JSON), a mesh file, or a `.pvd` series (or a scene whose mesh is one: its
    /// steps play across the frames).
    scene: PathBuf,
    /// The movie: `out.gif` (built in), `out.mp4` (made by `ffmpeg`, which must be on PATH),
    /// or a folder `DIR/` of `frame_0000.png`, ….
    #[arg(short, long)]
    output: PathBuf,
    /// The whole orbit in degrees, about the camera's view-up axis through its focal point
    /// (frame k is turned by DEGREES · k / frames). Default: 360 for a mesh, 0 for a series.
    #[arg(long, value_name = "DEGREES", allow_negative_numbers = true)]
    orbit: Option<f64>,
    /// Frames in the movie (default: 36 for an orbit, the number of steps for a series).
    #[arg(long)]
    frames: Option<u32>,
    /// Frames per second of the GIF or MP4.
    #[arg(long, default_value_t = 12.0)]
    fps: f64,
    #[command(flatten)]
    fields: crate::cmd::fields::FieldArgs,
    /// A series' transfer-function range when the scene gives none: `first` (step 0's) or
    /// `all` (the union over every step, which replaces the scene's range too).
    #[arg(long, value_parser = ["first", "all"], default_value = "first")]
    range: String,
    /// Write the complete scene of frame 0 (every default filled in) to FILE.json.
    #[arg(long, value_name = "FILE.json")]
    save_scene: Option<PathBuf>,
    #[command(flatten)]
    overrides: Overrides,
    /// Print one JSON object on stdout instead of the summary.
    #[arg(long)]
    json: bool,
}

/// Runs `pbvr movie`.
pub fn run(a: Args) -> Result<()> {
    // The output's kind is checked before anything is loaded.
    movie::Format::of(&a.output)?;
    if let Some(s) = &a.save_scene {
        pbvr_core::io::check_output(s, &["json"])?;
    }
    let is_scene = crate::cmd::render::is_scene_file(&a.scene)?;
    let mut spec = if is_scene { SceneSpec::load(&a.scene)? } else { SceneSpec::bare(&a.scene) };
    a.fields.apply(&mut spec)?;
    a.overrides.apply_spec(&mut spec)?;
    let size = a.overrides.size()?;
    let mesh_path = spec.mesh.clone().context("scene: key 'mesh': missing")?;
    let t = Instant::now();
    let mut loaded = crate::cmd::info::load_with_bar(&mesh_path)?;
    pbvr_core::derive::apply(&mut loaded.mesh, &spec.derived_fields)?;
    let load_ms = t.elapsed().as_secs_f64() * 1e3;
    let series = loaded.report.series.clone();
    let files: Option<Vec<PathBuf>> = series.as_ref().map(|s| s.iter().map(|(_, f)| f.clone()).collect());
    let (scene, taken, loaded) = match &series {
        Some(steps) => {
            let bar = crate::cmd::progress::Bar::new("reading every step's range");
            let s = Series::new(spec, loaded, steps.clone(), Steps::First, a.range == "all", size, &|f| bar.set(f))?;
            bar.finish();
            (s.scene.clone(), s.taken.clone(), s.into_first())
        }
        None => {
            let cells_in_file: usize = loaded.report.cells_in.values().sum();
            let (scene, taken) = spec.complete(&loaded.mesh, cells_in_file, size)?;
            (scene, taken, loaded)
        }
    };
    if let Some(path) = &a.save_scene {
        let text = defaults::to_json_text(&scene, &mesh_path.display().to_string());
        pbvr_core::io::write_atomic(path, text.as_bytes())?;
    }
    if !taken.is_empty() && !a.json {
        println!("defaults: {}", taken.join("; "));
    }
    let orbit = a.orbit.unwrap_or(if files.is_some() { 0.0 } else { 360.0 });
    let frames = a.frames.unwrap_or(match &files {
        Some(f) => f.len() as u32,
        None => 36,
    });
    let plan = Plan { frames, orbit, fps: a.fps };
    plan.check()?;
    let backend = crate::cmd::backend::choose(a.overrides.backend.as_deref().unwrap_or("cpu"), SplatKind::Atomic)?;
    let mut frame = Frame::new(backend);
    // Paper mode draws every view of the orbit from the one view-independent plan.
    frame.reuse_paper_plan = true;
    let bar = crate::cmd::progress::Bar::new("movie");
    let progress = |f: f64| bar.set(f);
    let control =
        Control { cancel: Some(crate::cmd::progress::interrupted()), progress: Some(&progress), ..Default::default() };
    let t = Instant::now();
    let report = pbvr_core::with_threads(a.overrides.threads, || {
        let source = match files {
            Some(files) => Source::Series { first: Box::new(loaded), files, derived: scene.derived_fields.clone() },
            None => Source::Mesh(&loaded.mesh),
        };
        movie::make(&mut frame, source, &scene, &plan, &a.output, control)
    });
    bar.finish();
    let report = report?;
    let total_ms = t.elapsed().as_secs_f64() * 1e3;
    let [median, min, max] = pbvr_core::bench::summary(&report.frame_ms);
    if a.json {
        let mut v = serde_json::to_value(&report)?;
        v["orbit"] = json!(orbit);
        v["fps"] = json!(a.fps);
        v["width"] = json!(scene.camera.width);
        v["height"] = json!(scene.camera.height);
        v["load_ms"] = json!(load_ms);
        v["total_ms"] = json!(total_ms);
        v["frame_ms_median"] = json!(median);
        v["defaults"] = json!(taken);
        v["series_steps"] = json!(series.as_ref().map(|s| s.len()));
        println!("{v}");
    } else {
        println!(
            "{}: {} of {} frames, {}x{}, orbit {orbit}°, {} fps; frame {median:.1} ms median ({min:.1}–{max:.1}), \
             writing {:.0} ms, {:.1} s in all",
            a.output.display(),
            report.written,
            report.frames,
            scene.camera.width,
            scene.camera.height,
            a.fps,
            report.write_ms,
            total_ms / 1e3
        );
    }
    if report.cancelled {
        anyhow::bail!("interrupted: {} of {} frames written to {}", report.written, report.frames, a.output.display());
    }
    Ok(())
}

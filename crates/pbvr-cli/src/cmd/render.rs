//! `pbvr render SCENE.json -o OUT.png` or `pbvr render MESH -o OUT.png`: loads
//! the scene (or takes a bare mesh) and the mesh, fills what the scene leaves
//! out with ParaView's defaults (docs/scene.md), applies the command-line
//! overrides, renders on the CPU, writes the PNG atomically and prints what it
//! did (a summary naming the defaults taken, or one JSON object with `--json`);
//! an empty or nearly empty picture gets warnings on stderr naming the cause.

use anyhow::{Context, Result};
use pbvr_core::backend::SplatKind;
use pbvr_core::scene::diagnose::{self, CellCounts};
use pbvr_core::scene::{defaults, SceneSpec};
use pbvr_core::{Control, Frame, Mesh, Picture, RenderStats, Scene};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::time::Instant;

use super::overrides::Overrides;

/// Arguments of `pbvr render`.
#[derive(clap::Args)]
pub struct Args {
    /// Scene file (JSON, format in docs/scene.md), or a mesh file (.vtu, .vtk, .pvtu,
    /// .pvd, .msh) to render with ParaView's defaults.
    scene: PathBuf,
    /// Output PNG (written atomically; the format and folder are checked first).
    #[arg(short, long)]
    output: PathBuf,
    #[command(flatten)]
    fields: crate::cmd::fields::FieldArgs,
    /// Write the complete scene that was rendered (every default filled in) to FILE.json.
    #[arg(long, value_name = "FILE.json")]
    save_scene: Option<PathBuf>,
    #[command(flatten)]
    overrides: Overrides,
    /// Renderer: particles (PBVR, the default) or raycast (the exact reference: one ray
    /// through each pixel centre, emission–absorption integrated exactly per tetrahedron).
    #[arg(long, value_parser = ["particles", "raycast"], default_value = "particles")]
    method: String,
    /// Print one JSON object on stdout instead of the summary (for a series: `steps`, one
    /// object per step, with `range`, `field`, `written` and `of`).
    #[arg(long)]
    json: bool,
    /// A `.pvd` series: which steps to draw, `all`, `first` (the default), a step index `N`
    /// (from 0) or `t=VALUE` (its time value). Several steps need an `-o` pattern:
    /// `-o frames/step_%04d.png` (`%d`, `%0Nd`: the step's index).
    #[arg(long, value_name = "all|N|t=VALUE")]
    time: Option<String>,
    /// A series' transfer-function range when the scene gives none: `first` (the first drawn
    /// step's field range) or `all` (the union over every step, ParaView's "rescale over all
    /// timesteps": no flicker; it replaces the scene's range too).
    #[arg(long, value_parser = ["first", "all"], default_value = "first")]
    range: String,
    /// Distributed: run under `mpirun -n N`; each rank draws its own part of the mesh (its run
    /// of a `.pvtu`'s pieces, or a spatial slice of one file) and rank 0 writes the picture
    /// (docs/mpi.md). Needs a build with `--features mpi`.
    #[arg(long)]
    pub mpi: bool,
    /// With --mpi: compositing schedule, reduce (MPI_Reduce/MPI_MIN), tiles (covered tiles only)
    /// or binary-swap.
    #[arg(long, value_parser = ["reduce", "tiles", "binary-swap"], default_value = "tiles")]
    pub composite: String,
    /// With --mpi and a .pvtu: deal the pieces to ranks by count or by size (bytes).
    #[arg(long, value_parser = ["count", "size"], default_value = "size")]
    pub deal: String,
}

/// Renders with the exact ray caster (a progress bar on a terminal), writes `output`, reports.
fn raycast_and_report(
    mesh: &Mesh,
    scene: &Scene,
    threads: Option<usize>,
    output: &Path,
    json: bool,
    defaults_taken: &[String],
) -> Result<()> {
    let bar = crate::cmd::progress::Bar::new("ray casting");
    let progress = |f: f64| bar.set(f);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads.unwrap_or(0)).build()?;
    let t = Instant::now();
    let (pic, stats) = pool.install(|| pbvr_core::raycast::render_with_progress(mesh, scene, &progress))?;
    let frame_ms = t.elapsed().as_secs_f64() * 1e3;
    bar.finish();
    pic.save_png(output)?;
    warn_if_empty(mesh, scene, &pic, None);
    if json {
        let mut v = serde_json::to_value(&stats)?;
        if let Value::Object(m) = &mut v {
            m.insert("method".into(), json!("raycast"));
            m.insert("defaults".into(), json!(defaults_taken));
            m.insert("frame_ms".into(), json!(frame_ms));
            m.insert("threads".into(), json!(pool.current_num_threads()));
            m.insert("output".into(), json!(output.display().to_string()));
        }
        println!("{v}");
    } else {
        println!(
            "{}: {}x{} ray cast, {} tetrahedra, {} rays hit, {} tet steps, {} pieces, {} fallbacks, {} folds, {} step-cap failures; {:.1} ms",
            output.display(),
            stats.width,
            stats.height,
            stats.tetrahedra,
            stats.rays_hit,
            stats.steps,
            stats.pieces,
            stats.fallbacks,
            stats.folds,
            stats.step_cap_hits,
            frame_ms
        );
    }
    Ok(())
}

/// Renders `scene` of `mesh`, writes `output`, and prints the summary or JSON, naming the
/// defaults the scene took (`defaults` in the JSON).
#[allow(clippy::too_many_arguments)]
pub fn render_and_report(
    mesh: &Mesh,
    scene: &Scene,
    backend: &str,
    threads: Option<usize>,
    output: &Path,
    json: bool,
    load_ms: f64,
    defaults_taken: &[String],
) -> Result<RenderStats> {
    let mut frame = Frame::new(crate::cmd::backend::choose(backend, SplatKind::Atomic)?);
    let (stats, write_ms) = pbvr_core::with_threads(threads, || Ok(render_step(&mut frame, mesh, scene, output)))??;
    if json {
        println!("{}", step_json(&stats, output, load_ms, write_ms, defaults_taken)?);
    } else {
        print_summary(&stats, output, load_ms, write_ms);
    }
    Ok(stats)
}

/// Renders one picture on `frame` (a progress bar on a terminal, Ctrl-C cancels), writes it
/// to `output` and warns on stderr if it is (nearly) empty. Returns the statistics and the
/// write time (ms).
fn render_step<B: pbvr_core::backend::Backend>(
    frame: &mut Frame<B>,
    mesh: &Mesh,
    scene: &Scene,
    output: &Path,
) -> pbvr_core::Result<(RenderStats, f64)> {
    let bar = crate::cmd::progress::Bar::new("rendering");
    let progress = |f: f64| bar.set(f);
    let control =
        Control { cancel: Some(crate::cmd::progress::interrupted()), progress: Some(&progress), ..Default::default() };
    let mut pic = Picture::filled(scene.camera.width, scene.camera.height, [0.0; 3]);
    let stats = frame.render_into(mesh, scene, control, &mut pic);
    bar.finish();
    let stats = stats?;
    let t = Instant::now();
    pic.save_png(output)?;
    let write_ms = t.elapsed().as_secs_f64() * 1e3;
    let cells =
        CellCounts { total: stats.cells_total, culled: stats.cells_culled, near_clipped: stats.cells_near_clipped };
    warn_if_empty(mesh, scene, &pic, Some(cells));
    Ok((stats, write_ms))
}

/// The JSON object `pbvr render --json` prints for one picture.
fn step_json(
    stats: &RenderStats,
    output: &Path,
    load_ms: f64,
    write_ms: f64,
    defaults_taken: &[String],
) -> serde_json::Result<Value> {
    let mut v = serde_json::to_value(stats)?;
    if let Value::Object(m) = &mut v {
        m.insert("output".into(), json!(output.display().to_string()));
        m.insert("particles_per_s".into(), json!(stats.candidates_per_s));
        m.insert("defaults".into(), json!(defaults_taken));
        if let Some(Value::Object(s)) = m.get_mut("stages_ms") {
            s.insert("load".into(), json!(load_ms));
            s.insert("write".into(), json!(write_ms));
        }
    }
    Ok(v)
}

/// The summary `pbvr render` prints for one picture.
fn print_summary(s: &RenderStats, output: &Path, load_ms: f64, write_ms: f64) {
    println!(
        "{}: {}x{}, {:?} mode, l = {}, {} ensemble(s), {} layer(s), seed {}, {} threads",
        output.display(),
        s.width,
        s.height,
        s.mode,
        s.subpixel_level,
        s.ensembles,
        s.layers,
        s.seed,
        s.threads
    );
    println!(
        "cells: {} total, {} sampled, {} skipped (transparent), {} culled (off-screen), {} near-clipped",
        s.cells_total, s.cells_sampled, s.cells_skipped, s.cells_culled, s.cells_near_clipped
    );
    println!(
        "particles: {} generated ({:.4e} expected per ensemble), {} accepted, {} drawn",
        s.candidates, s.candidates_expected, s.accepted, s.drawn
    );
    println!(
        "time: load {:.1} ms, prepare {:.1} ms, sample+splat {:.1} ms, resolve {:.1} ms, write {:.1} ms; frame {:.1} ms ({:.1} M particles/s)",
        load_ms, s.stages_ms.prepare, s.stages_ms.sample_splat, s.stages_ms.resolve, write_ms, s.frame_ms, s.candidates_per_s / 1e6
    );
}

/// What `pbvr render` of a series was asked for.
struct SeriesRequest<'a> {
    /// `--time`.
    time: &'a str,
    /// `--range all`.
    range_all: bool,
    /// `-o`, a pattern when several steps are drawn.
    output: &'a Path,
    /// `--method`.
    method: &'a str,
    /// `--backend`.
    backend: &'a str,
    /// `--threads`.
    threads: Option<usize>,
    /// `--json`.
    json: bool,
    /// `--size`.
    size: Option<(u32, u32)>,
    /// `--save-scene`.
    save_scene: Option<&'a Path>,
}

/// `pbvr render` of a `.pvd` series (or a scene whose mesh is one) with `--time` or
/// `--range all` (pbvr_core::series): one camera and one transfer function for every chosen
/// step, each step's picture written to its name from the `-o` pattern; the next step loads
/// while one renders, and Ctrl-C keeps the pictures written so far.
fn render_series(
    spec: SceneSpec,
    first: pbvr_core::Loaded,
    steps: Vec<(f64, PathBuf)>,
    r: &SeriesRequest<'_>,
    mesh_path: &Path,
) -> Result<()> {
    use pbvr_core::series::{self, Series, Steps};
    let which = Steps::parse(r.time)?;
    let chosen = which.select(&steps.iter().map(|s| s.0).collect::<Vec<_>>())?;
    series::prepare_outputs(r.output, &chosen)?;
    let bar = crate::cmd::progress::Bar::new("reading every step's range");
    let s = Series::new(spec, first, steps, which, r.range_all, r.size, &|f| bar.set(f))?;
    bar.finish();
    let (scene, taken) = (s.scene.clone(), s.taken.clone());
    if let Some(path) = r.save_scene {
        let text = defaults::to_json_text(&scene, &mesh_path_for(path, mesh_path));
        pbvr_core::io::write_atomic(path, text.as_bytes())?;
    }
    if !taken.is_empty() && !r.json {
        println!("defaults: {}", taken.join("; "));
    }
    let range = scene.transfer_function.range;
    let (n_chosen, n_steps) = (s.chosen.len(), s.steps.len());
    let times: Vec<f64> = s.steps.iter().map(|x| x.0).collect();
    if !r.json {
        let over = if r.range_all { format!("the union over all {n_steps} steps") } else { "the scene's".into() };
        println!("{n_chosen} step(s) of {n_steps}, range [{}, {}] ({over})", range[0], range[1]);
    }
    let mut frame = Frame::new(crate::cmd::backend::choose(r.backend, SplatKind::Atomic)?);
    let mut json_steps = Vec::new();
    let mut t_wait = Instant::now();
    let internal = |e: serde_json::Error| pbvr_core::Error::Internal(e.to_string());
    let outcome = pbvr_core::with_threads(r.threads, || {
        s.for_each(|i, loaded| {
            let wait_ms = t_wait.elapsed().as_secs_f64() * 1e3;
            let output = series::output_name(r.output, i);
            let mut v = if r.method == "raycast" {
                let t = Instant::now();
                let (pic, stats) = pbvr_core::raycast::render(&loaded.mesh, &scene)?;
                pic.save_png(&output)?;
                let mut v = serde_json::to_value(&stats).map_err(internal)?;
                v["frame_ms"] = json!(t.elapsed().as_secs_f64() * 1e3);
                v["output"] = json!(output.display().to_string());
                if !r.json {
                    println!("{}: step {i} (t = {}), ray cast", output.display(), times[i]);
                }
                v
            } else {
                let (stats, write_ms) = render_step(&mut frame, &loaded.mesh, &scene, &output)?;
                if !r.json {
                    println!(
                        "{}: step {i} (t = {}), {} particles drawn, frame {:.1} ms, waited {:.1} ms for the load",
                        output.display(),
                        times[i],
                        stats.drawn,
                        stats.frame_ms,
                        wait_ms
                    );
                }
                step_json(&stats, &output, wait_ms, write_ms, &[]).map_err(internal)?
            };
            v["step"] = json!(i);
            v["time"] = json!(times[i]);
            json_steps.push(v);
            t_wait = Instant::now();
            Ok(())
        })
    });
    let done = json_steps.len();
    if r.json {
        let field = &scene.field;
        println!(
            "{}",
            json!({"steps": json_steps, "range": range, "field": field, "defaults": taken, "written": done, "of": n_chosen})
        );
    }
    if let Err(e) = outcome {
        if matches!(e, pbvr_core::Error::Cancelled) {
            eprintln!("pbvr: interrupted: {done} of {n_chosen} steps written");
        }
        return Err(e.into());
    }
    Ok(())
}

/// Prints the warnings of an empty or nearly empty picture on stderr.
fn warn_if_empty(mesh: &Mesh, scene: &Scene, pic: &pbvr_core::Picture, cells: Option<CellCounts>) {
    let Ok(f) = mesh.field(scene.opacity_field()) else { return };
    for w in diagnose::empty_picture(mesh, scene, [f.min, f.max], pic, cells) {
        eprintln!("pbvr: warning: {w}");
    }
}

/// Whether `path` is a scene file (JSON) rather than a mesh: by extension, else by content.
pub(crate) fn is_scene_file(path: &Path) -> Result<bool> {
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    if ext == "json" {
        return Ok(true);
    }
    if matches!(ext.as_str(), "vtu" | "vtk" | "pvtu" | "pvd" | "msh") {
        return Ok(false);
    }
    use std::io::Read;
    let mut head = [0u8; 64];
    let n = std::fs::File::open(path)
        .and_then(|mut f| f.read(&mut head))
        .with_context(|| format!("{}: cannot read", path.display()))?;
    Ok(head[..n].iter().find(|b| !b.is_ascii_whitespace()) == Some(&b'{'))
}

/// The mesh path to write into a saved scene: relative to the scene's folder when
/// the mesh sits in it or below, else absolute.
fn mesh_path_for(scene_file: &Path, mesh: &Path) -> String {
    let abs = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    let m = abs(mesh);
    let dir = scene_file.parent().filter(|d| !d.as_os_str().is_empty()).map(abs).unwrap_or_else(|| abs(Path::new(".")));
    m.strip_prefix(&dir).map(|r| r.display().to_string()).unwrap_or_else(|_| m.display().to_string())
}

/// Runs `pbvr render`.
pub fn run(a: Args) -> Result<()> {
    if !pbvr_core::series::has_pattern(&a.output) {
        pbvr_core::io::check_output(&a.output, &["png"])?;
    }
    if let Some(s) = &a.save_scene {
        pbvr_core::io::check_output(s, &["json"])?;
    }
    let mut spec = if is_scene_file(&a.scene)? { SceneSpec::load(&a.scene)? } else { SceneSpec::bare(&a.scene) };
    a.fields.apply(&mut spec)?;
    a.overrides.apply_spec(&mut spec)?;
    let size = a.overrides.size()?;
    if a.mpi {
        #[cfg(feature = "mpi")]
        return crate::cmd::mpi::run(&a.output, &a.overrides, &a.method, &a.composite, &a.deal, a.json, spec, size);
        #[cfg(not(feature = "mpi"))]
        anyhow::bail!(
            "this pbvr was built without MPI: build it with `cargo build --release -p pbvr-cli --features mpi`"
        );
    }
    let t = Instant::now();
    let mesh_path = spec.mesh.clone().ok_or_else(|| anyhow::anyhow!("scene: key 'mesh': missing"))?;
    let mut loaded = crate::cmd::info::load_with_bar(&mesh_path)?;
    pbvr_core::derive::apply(&mut loaded.mesh, &spec.derived_fields)?;
    let load_ms = t.elapsed().as_secs_f64() * 1e3;
    if let Some(series) = loaded.report.series.clone().filter(|_| a.time.is_some() || a.range == "all") {
        let backend = a.overrides.backend.as_deref().unwrap_or("cpu");
        let request = SeriesRequest {
            time: a.time.as_deref().unwrap_or("first"),
            range_all: a.range == "all",
            output: &a.output,
            method: &a.method,
            backend,
            threads: a.overrides.threads,
            json: a.json,
            size,
            save_scene: a.save_scene.as_deref(),
        };
        return render_series(spec, loaded, series, &request, &mesh_path);
    }
    if a.time.is_some() {
        anyhow::bail!("--time: {} is not a series (a .pvd)", mesh_path.display());
    }
    pbvr_core::io::check_output(&a.output, &["png"])?;
    let cells_in_file: usize = loaded.report.cells_in.values().sum();
    let (scene, taken) = spec.complete(&loaded.mesh, cells_in_file, size)?;
    if let Some(path) = &a.save_scene {
        let text = defaults::to_json_text(&scene, &mesh_path_for(path, &mesh_path));
        pbvr_core::io::write_atomic(path, text.as_bytes())?;
    }
    if !taken.is_empty() && !a.json {
        println!("defaults: {}", taken.join("; "));
    }
    if a.method == "raycast" {
        return raycast_and_report(&loaded.mesh, &scene, a.overrides.threads, &a.output, a.json, &taken);
    }
    let backend = a.overrides.backend.as_deref().unwrap_or("cpu");
    render_and_report(&loaded.mesh, &scene, backend, a.overrides.threads, &a.output, a.json, load_ms, &taken)?;
    Ok(())
}

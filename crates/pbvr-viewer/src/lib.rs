//! `pbvr view`: the interactive particle-based volume renderer (docs/viewer.md).
//!
//! A desktop window on eframe/egui (wgpu renderer) showing a scene of a mesh:
//! ParaView's mouse conventions, a frame-budget [`controller`] that adapts the
//! work per frame (p_max and the subpixel level in paper mode; the level and the
//! render resolution in physical mode), progressive refinement at rest
//! ([`session`]), a transfer-function editor, volume/field switching, and
//! screenshot / save-scene. A scripted mode (`--orbit`, `--frames`,
//! `--rest-frames`, `--exit`) drives the same window for tests and benchmarks
//! and writes one JSON line per frame.
//!
//! The frames are drawn by `pbvr_core::Frame` on whichever backend the caller
//! gives (the CLI's `--backend cpu|gpu|auto`) and shown as an egui texture.

#![deny(missing_docs)]
#![allow(clippy::neg_cmp_op_on_partial_ord)] // `!(x > 0.0)` deliberately rejects NaN too
#![allow(clippy::needless_range_loop)] // the 3 × 3 least-squares updates index several arrays at once

pub mod app;
pub mod camera_ops;
pub mod controller;
pub mod histogram;
pub mod memory;
pub mod script;
pub mod session;

use anyhow::{bail, Context, Result};
use pbvr_core::io::Loaded;
use pbvr_core::scene::SceneSpec;
use pbvr_core::Scene;
use script::Script;
use session::Volume;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// `pbvr view`'s arguments.
#[derive(clap::Args, Debug, Clone)]
pub struct ViewArgs {
    /// A scene file (.json) or a mesh file (.vtu, .vtk, .msh, .pvd series); more mesh files
    /// after it are volumes to switch between.
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Target frame time in ms (the frame budget).
    #[arg(long, default_value_t = 1000.0 / 60.0)]
    pub budget_ms: f64,
    /// Scripted mode: orbit the camera this many degrees per frame (azimuth).
    #[arg(long, default_value_t = 0.0)]
    pub orbit: f64,
    /// Scripted mode: moving frames.
    #[arg(long)]
    pub frames: Option<u64>,
    /// Scripted mode: frames held still (refining) after the moving ones.
    #[arg(long, default_value_t = 0)]
    pub rest_frames: u64,
    /// Scripted mode: folder for screenshots (every 60 frames, at the end of the motion, and
    /// the last frame) and the scene of the last frame (`rest.json`).
    #[arg(long)]
    pub screenshot_dir: Option<PathBuf>,
    /// Scripted mode: one JSON line per frame {"frame","ms","particles","subpixel_level",
    /// "ensembles","rest"}.
    #[arg(long)]
    pub frame_log: Option<PathBuf>,
    /// Scripted mode (a soak): every N frames the next of a transfer-function edit, a field
    /// switch, a resize between two sizes and a volume switch (docs/reliability.md); the frame
    /// log then records each edit and the resident memory.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u64).range(1..))]
    pub soak_every: Option<u64>,
    /// Close the window when the script ends (exit status 0, or 1 on an error).
    #[arg(long)]
    pub exit: bool,
    /// Most ensembles accumulated at rest.
    #[arg(long, default_value_t = 16)]
    pub max_ensembles: u32,
    /// Field to show (a bare mesh: default the first scalar, else a vector's magnitude).
    #[arg(long)]
    pub field: Option<String>,
    /// Inner size of the window, WIDTHxHEIGHT (default: the picture beside the side panel,
    /// at most 1800x1000); the picture is scaled to fit. On a software rasteriser (lavapipe)
    /// painting the window costs time per window pixel (docs/viewer.md).
    #[arg(long, value_name = "WxH")]
    pub window: Option<String>,
    /// Renderer backend: cpu, gpu or auto (the CLI resolves it).
    #[arg(long, value_parser = ["cpu", "gpu", "auto"])]
    pub backend: Option<String>,
}

impl ViewArgs {
    /// The script, when any scripted flag is given.
    pub fn script(&self) -> Option<Script> {
        let scripted = self.frames.is_some()
            || self.rest_frames > 0
            || self.exit
            || self.frame_log.is_some()
            || self.soak_every.is_some();
        scripted.then(|| Script {
            orbit_deg: self.orbit,
            frames: self.frames.unwrap_or(0),
            rest_frames: self.rest_frames,
            screenshot_dir: self.screenshot_dir.clone(),
            frame_log: self.frame_log.clone(),
            soak_every: self.soak_every,
            exit: self.exit,
        })
    }
}

fn is_scene(path: &Path) -> bool {
    path.extension().is_some_and(|e| e.eq_ignore_ascii_case("json"))
}

/// How the first mesh is read (the CLI passes its loader with a progress bar).
pub type LoadFn<'a> = &'a dyn Fn(&Path) -> pbvr_core::Result<Loaded>;

/// What [`open`] gives: the first volume, its scene, and the files still to load (time, path).
pub type Opened = (Volume, Scene, Vec<(f64, PathBuf)>);

/// The first volume and scene of the inputs, and the files still to load (series members,
/// further meshes). A scene file is completed from its mesh as `pbvr render` completes it
/// (missing blocks take the documented defaults); a bare mesh takes them all.
pub fn open(args: &ViewArgs, load: LoadFn<'_>) -> Result<Opened> {
    let Some(first) = args.inputs.first() else { bail!("give a scene file or a mesh file") };
    let mut spec = if is_scene(first) {
        SceneSpec::load(first).with_context(|| format!("scene {}", first.display()))?
    } else {
        SceneSpec::bare(first)
    };
    if let Some(f) = &args.field {
        spec.field = Some(f.clone());
    }
    let mesh_path = spec.mesh.clone().context("scene: key 'mesh': missing")?;
    let loaded = load(&mesh_path).with_context(|| format!("mesh {}", mesh_path.display()))?;
    let mut rest: Vec<(f64, PathBuf)> = Vec::new();
    let mut first_path = mesh_path.clone();
    let mut first_time = 0.0;
    if let Some(series) = &loaded.report.series {
        if let Some((t, p)) = series.first() {
            first_path = p.clone();
            first_time = *t;
        }
        rest.extend(series.iter().skip(1).cloned());
    }
    for (i, p) in args.inputs.iter().enumerate().skip(1) {
        if is_scene(p) {
            bail!("only the first input may be a scene file, got {}", p.display());
        }
        rest.push((i as f64, p.clone()));
    }
    let cells_in_file: usize = loaded.report.cells_in.values().sum();
    let mut mesh = loaded.mesh;
    pbvr_core::derive::apply(&mut mesh, &spec.derived_fields)?;
    let (mut scene, _taken) = spec.complete(&mesh, cells_in_file, None)?;
    scene.mesh = Some(first_path.clone());
    Ok((Volume { mesh: Arc::new(mesh), path: Some(first_path), time: first_time }, scene, rest))
}

/// Files given as bytes (name, contents) in a set, found by the path a `.pvd` or `.pvtu`
/// names: that exact path, else a file of the same name.
fn lookup<'a>(files: &'a [(PathBuf, Vec<u8>)], path: &Path) -> Option<&'a [u8]> {
    let exact = files.iter().find(|(p, _)| p == path);
    let named = || files.iter().find(|(p, _)| p.file_name().is_some() && p.file_name() == path.file_name());
    exact.or_else(named).map(|(_, b)| b.as_slice())
}

/// `camera` rendering `width` × `height` pixels (the view angle kept).
pub fn with_image_size(camera: &pbvr_core::Camera, width: u32, height: u32) -> Result<pbvr_core::Camera> {
    let c = camera;
    Ok(pbvr_core::Camera::new(c.position, c.focal_point, c.view_up, c.projection, width, height)?)
}

/// What [`open_files`] gives: the first volume, its scene (ParaView's defaults on a bare
/// mesh), and the files still to load (time, name, contents).
pub type OpenedBytes = (Volume, Scene, Vec<(f64, PathBuf, Vec<u8>)>);

/// The first volume and scene of files given as bytes (the browser's dropped or fetched
/// files): the first file is the mesh (`.vtu`, `.vtk`, `.msh`, a `.pvtu` with its pieces
/// among the files, or a `.pvd` with its members); further files are more volumes to switch
/// between, unless they are the pieces or members the first names.
pub fn open_files(files: Vec<(PathBuf, Vec<u8>)>) -> Result<OpenedBytes> {
    let Some((first, bytes)) = files.first() else { bail!("no file given") };
    let linked = |p: &Path| -> pbvr_core::Result<Vec<u8>> {
        lookup(&files, p).map(<[u8]>::to_vec).ok_or_else(|| {
            pbvr_core::Error::Refused(format!(
                "{} names {}, which is not among the files given: open it together with {}",
                first.display(),
                p.display(),
                first.display()
            ))
        })
    };
    let loaded = pbvr_core::io::load_bytes_with(first, bytes, &|_| {}, &linked)
        .with_context(|| format!("mesh {}", first.display()))?;
    let mut rest = Vec::new();
    let mut first_path = first.clone();
    let mut first_time = 0.0;
    if let Some(series) = &loaded.report.series {
        if let Some((t, p)) = series.first() {
            first_path = p.clone();
            first_time = *t;
        }
        for (t, p) in series.iter().skip(1) {
            rest.push((*t, p.clone(), linked(p)?));
        }
    } else if !first.extension().is_some_and(|e| e.eq_ignore_ascii_case("pvtu")) {
        for (i, (p, b)) in files.iter().enumerate().skip(1) {
            rest.push((i as f64, p.clone(), b.clone()));
        }
    }
    let cells_in_file: usize = loaded.report.cells_in.values().sum();
    let mesh = loaded.mesh;
    let (mut scene, _taken) = SceneSpec::bare(&first_path).complete(&mesh, cells_in_file, None)?;
    scene.mesh = Some(first_path.clone());
    Ok((Volume { mesh: Arc::new(mesh), path: Some(first_path), time: first_time }, scene, rest))
}

#[cfg(not(target_arch = "wasm32"))]
/// Runs `pbvr view`: reads the first input with `load`, opens the window on the backend
/// `--backend` names (the GPU shares the window's wgpu device; `auto` falls back to the CPU
/// with a notice), runs the script if any, and returns when the window is closed.
pub fn run(args: ViewArgs, load: LoadFn<'_>) -> Result<()> {
    memory::settle_allocator();
    if !(args.budget_ms.is_finite() && args.budget_ms > 0.0) {
        bail!("--budget-ms must be a positive number, got {}", args.budget_ms);
    }
    if !args.orbit.is_finite() {
        bail!("--orbit must be a finite number of degrees, got {}", args.orbit);
    }
    if args.max_ensembles == 0 || args.max_ensembles > pbvr_core::limits::MAX_ENSEMBLES {
        bail!("--max-ensembles must be in 1..={}, got {}", pbvr_core::limits::MAX_ENSEMBLES, args.max_ensembles);
    }
    let window = match &args.window {
        None => None,
        Some(w) => match pbvr_core::scene::overrides::parse_size(w) {
            Some((a, b)) if (200..=16384).contains(&a) && (150..=16384).contains(&b) => Some((a, b)),
            _ => bail!(
                "--window must be WIDTHxHEIGHT with a width of 200 to 16384 and a height of 150 to 16384, got '{w}'"
            ),
        },
    };
    let backend = match args.backend.as_deref().unwrap_or("auto") {
        "cpu" => app::BackendChoice::Cpu,
        "gpu" => app::BackendChoice::Gpu,
        "auto" => app::BackendChoice::Auto,
        other => bail!("--backend must be one of cpu, gpu, auto, got '{other}'"),
    };
    if let Some(d) = &args.screenshot_dir {
        std::fs::create_dir_all(d).with_context(|| format!("cannot create {}", d.display()))?;
    }
    let (volume, scene, rest) = open(&args, load)?;
    app::run_window(app::Start {
        volume,
        scene,
        rest,
        backend,
        budget_ms: args.budget_ms,
        max_ensembles: args.max_ensembles,
        window,
        script: args.script(),
    })
}

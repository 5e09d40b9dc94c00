//! Movies: the frames of an orbit (the camera turned about its view-up axis
//! through the focal point, [`crate::bench::rotate`]) and of a time series (a
//! `.pvd`'s steps spread over the frames), drawn on one [`Frame`] (its plan and
//! buffers kept from frame to frame) and written as they come: a folder of
//! PNGs, an animated GIF (the `image` crate's encoder), or an MP4 through the
//! `ffmpeg` program (raw frames piped to its standard input). A cancelled movie
//! (Ctrl-C) keeps the frames done so far: the GIF and the MP4 are closed
//! properly with them.

use crate::backend::Backend;
use crate::derive::DerivedFields;
use crate::error::{Error, Result};
use crate::io::Loaded;
use crate::{Control, Frame, Mesh, Picture, Scene};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;

/// What a movie shows.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Plan {
    /// Frames in the movie (≥ 1).
    pub frames: u32,
    /// The whole orbit's sweep in degrees (frame k is turned by orbit · k / frames, so a 360°
    /// orbit loops without a repeated frame).
    pub orbit: f64,
    /// Frames per second of the GIF or MP4.
    pub fps: f64,
}

impl Plan {
    /// Checks the plan: 1..=100000 frames, a finite orbit, 0 < fps ≤ 240.
    pub fn check(&self) -> Result<()> {
        if self.frames == 0 || self.frames > 100_000 {
            return Err(Error::Refused(format!("--frames must be in 1..=100000, got {}", self.frames)));
        }
        if !self.orbit.is_finite() {
            return Err(Error::Refused(format!("--orbit must be a finite number of degrees, got {}", self.orbit)));
        }
        if !(self.fps > 0.0 && self.fps <= 240.0) {
            return Err(Error::Refused(format!("--fps must be in (0, 240], got {}", self.fps)));
        }
        Ok(())
    }

    /// The camera of frame `k` (the scene's turned by orbit · k / frames).
    pub fn camera(&self, scene: &Scene, k: u32) -> Result<crate::Camera> {
        crate::bench::rotate(&scene.camera, self.orbit * k as f64 / self.frames as f64)
    }

    /// The series step frame `k` shows, of `steps` (spread evenly: ⌊k · steps / frames⌋).
    pub fn step(&self, k: u32, steps: usize) -> usize {
        ((k as u64 * steps as u64) / self.frames as u64) as usize
    }
}

/// Where the frames go, chosen by the output's name.
#[derive(Clone, Debug, PartialEq)]
pub enum Format {
    /// A folder of `frame_0000.png`, … (a name ending in `/`, an existing folder, or a name
    /// without an extension).
    Frames(PathBuf),
    /// An animated GIF (`.gif`), looping.
    Gif(PathBuf),
    /// An H.264 MP4 (`.mp4`) made by `ffmpeg`.
    Mp4(PathBuf),
}

impl Format {
    /// The format of output `path`.
    pub fn of(path: &Path) -> Result<Format> {
        let text = path.to_string_lossy();
        let ext = path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase());
        if text.ends_with('/') || path.is_dir() || ext.is_none() {
            return Ok(Format::Frames(path.to_path_buf()));
        }
        match ext.as_deref() {
            Some("gif") => Ok(Format::Gif(path.to_path_buf())),
            Some("mp4") => Ok(Format::Mp4(path.to_path_buf())),
            Some(e) => Err(Error::Refused(format!(
                "{}: a movie is written as .gif, .mp4 or a folder of PNGs (DIR/), not .{e}",
                path.display()
            ))),
            None => unreachable!("a name without an extension is a folder"),
        }
    }
}

/// A movie being written.
enum Writer {
    Frames { dir: PathBuf, next: u32 },
    Gif { encoder: gif::Encoder<std::io::BufWriter<std::fs::File>>, part: PathBuf, path: PathBuf, delay: u16 },
    Mp4 { child: std::process::Child, part: PathBuf, path: PathBuf, width: u32, height: u32 },
}

/// The temporary name a movie is written under before it is renamed into place.
fn part_name(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
    path.with_file_name(format!(".{name}.partial"))
}

impl Writer {
    fn new(format: &Format, width: u32, height: u32, fps: f64) -> Result<Writer> {
        match format {
            Format::Frames(dir) => {
                std::fs::create_dir_all(dir).map_err(|e| Error::Io { path: dir.clone(), source: e })?;
                Ok(Writer::Frames { dir: dir.clone(), next: 0 })
            }
            Format::Gif(path) => {
                crate::io::check_output(path, &["gif"])?;
                let part = part_name(path);
                let f = std::fs::File::create(&part).map_err(|e| Error::Io { path: part.clone(), source: e })?;
                let bad = |e: gif::EncodingError| Error::Refused(format!("{}: {e}", path.display()));
                let (w, h) = (u16::try_from(width), u16::try_from(height));
                let (Ok(w), Ok(h)) = (w, h) else {
                    return Err(Error::Refused(format!("{}: a GIF is at most 65535 pixels a side", path.display())));
                };
                let mut encoder = gif::Encoder::new(std::io::BufWriter::new(f), w, h, &[]).map_err(bad)?;
                encoder.set_repeat(gif::Repeat::Infinite).map_err(bad)?;
                // GIF delays are in hundredths of a second.
                let delay = (100.0 / fps).round().clamp(1.0, u16::MAX as f64) as u16;
                Ok(Writer::Gif { encoder, part, path: path.clone(), delay })
            }
            Format::Mp4(path) => {
                crate::io::check_output(path, &["mp4"])?;
                let part = part_name(path);
                let mut cmd = std::process::Command::new("ffmpeg");
                cmd.args(["-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgb24"])
                    .args(["-s", &format!("{width}x{height}"), "-r", &format!("{fps}"), "-i", "-"])
                    // H.264 in 4:2:0 needs even sides: an odd one gets a black row or column.
                    .args(["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2", "-c:v", "libx264", "-pix_fmt", "yuv420p"])
                    .args(["-crf", "18", "-movflags", "+faststart", "-f", "mp4"])
                    .arg(&part)
                    .stdin(std::process::Stdio::piped())
                    .stdout(std::process::Stdio::null())
                    .stderr(std::process::Stdio::piped());
                // Its own process group: Ctrl-C stops pbvr, which then closes the movie.
                #[cfg(unix)]
                std::os::unix::process::CommandExt::process_group(&mut cmd, 0);
                let child = cmd.spawn().map_err(|e| {
                    if e.kind() == std::io::ErrorKind::NotFound {
                        Error::Refused(format!(
                            "{}: an MP4 is made by the program `ffmpeg`, which is not on PATH (install it, e.g. \
                             `apt-get install ffmpeg`), or write a .gif or a folder of PNGs (DIR/) instead",
                            path.display()
                        ))
                    } else {
                        Error::Refused(format!("cannot start ffmpeg: {e}"))
                    }
                })?;
                Ok(Writer::Mp4 { child, part, path: path.clone(), width, height })
            }
        }
    }

    fn push(&mut self, pic: &Picture) -> Result<()> {
        match self {
            Writer::Frames { dir, next } => {
                pic.save_png(&dir.join(format!("frame_{next:04}.png")))?;
                *next += 1;
                Ok(())
            }
            Writer::Gif { encoder, path, delay, .. } => {
                // A palette of 256 per frame by NeuQuant at speed 10 (of 1..=30: its usual trade
                // of palette quality for time).
                let mut f = gif::Frame::from_rgb_speed(pic.width as u16, pic.height as u16, &pic.to_rgb8(), 10);
                f.delay = *delay;
                encoder.write_frame(&f).map_err(|e| Error::Refused(format!("{}: {e}", path.display())))
            }
            Writer::Mp4 { child, path, width, height, .. } => {
                if (pic.width, pic.height) != (*width, *height) {
                    return Err(Error::Internal("an MP4's frames changed size".into()));
                }
                let stdin = child.stdin.as_mut().ok_or_else(|| Error::Internal("ffmpeg's input is closed".into()))?;
                stdin
                    .write_all(&pic.to_rgb8())
                    .map_err(|e| Error::Refused(format!("{}: ffmpeg stopped taking frames: {e}", path.display())))
            }
        }
    }

    fn finish(self) -> Result<()> {
        match self {
            Writer::Frames { .. } => Ok(()),
            Writer::Gif { encoder, part, path, .. } => {
                let w = encoder.into_inner().map_err(|e| Error::Refused(format!("{}: {e}", path.display())))?;
                w.into_inner()
                    .map_err(|e| Error::Refused(format!("{}: {e}", path.display())))?
                    .sync_all()
                    .map_err(|e| Error::Io { path: part.clone(), source: e })?;
                std::fs::rename(&part, &path).map_err(|e| Error::Io { path: path.clone(), source: e })
            }
            Writer::Mp4 { mut child, part, path, .. } => {
                // Closing ffmpeg's input ends the stream: it finishes the file.
                child.stdin = None;
                let out = child.wait_with_output().map_err(|e| Error::Refused(format!("ffmpeg: {e}")))?;
                if !out.status.success() {
                    let _ = std::fs::remove_file(&part);
                    return Err(Error::Refused(format!(
                        "{}: ffmpeg failed ({}): {}",
                        path.display(),
                        out.status,
                        String::from_utf8_lossy(&out.stderr).trim()
                    )));
                }
                std::fs::rename(&part, &path).map_err(|e| Error::Io { path: path.clone(), source: e })
            }
        }
    }
}

/// What a movie is drawn from.
pub enum Source<'a> {
    /// One mesh (an orbit).
    Mesh(&'a Mesh),
    /// A series: its step files (the first already loaded), spread over the frames, each
    /// step with these derived fields.
    Series {
        /// Step 0, loaded.
        first: Box<Loaded>,
        /// Every step's file, in order.
        files: Vec<PathBuf>,
        /// The scene's derived fields (applied to each step as it loads).
        derived: DerivedFields,
    },
}

/// What [`make`] did.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Report {
    /// Frames asked for.
    pub frames: u32,
    /// Frames written (fewer when cancelled).
    pub written: u32,
    /// Whether the movie was cancelled (its frames so far are kept).
    pub cancelled: bool,
    /// Render time of each frame written (ms).
    pub frame_ms: Vec<f64>,
    /// Time spent encoding and writing frames (ms, all frames).
    pub write_ms: f64,
    /// Time spent waiting for series steps to load (ms, all frames).
    pub load_wait_ms: f64,
    /// The movie written (a file, or the folder of PNGs).
    pub output: PathBuf,
}

/// Draws the movie of `plan` from `source` with `scene` (the camera of frame 0; a series
/// draws each step with the same scene) on `frame`, writing it to `output` (its format by
/// name: [`Format::of`]). `control`'s cancel stops it between or inside frames, keeping the
/// frames done; its progress gets the fraction of the whole movie.
pub fn make<B: Backend>(
    frame: &mut Frame<B>,
    source: Source<'_>,
    scene: &Scene,
    plan: &Plan,
    output: &Path,
    control: Control<'_>,
) -> Result<Report> {
    plan.check()?;
    let format = Format::of(output)?;
    let (width, height) = (scene.camera.width, scene.camera.height);
    let mut writer = Writer::new(&format, width, height, plan.fps)?;
    let mut report = Report {
        frames: plan.frames,
        written: 0,
        cancelled: false,
        frame_ms: Vec::new(),
        write_ms: 0.0,
        load_wait_ms: 0.0,
        output: output.to_path_buf(),
    };
    let mut pic = Picture::filled(width, height, scene.background.map(|c| c as f32));
    // Frame k of `mesh`: the turned camera, rendered, written.
    let mut draw_frame = |k: u32, mesh: &Mesh| -> Result<()> {
        if control.cancel.is_some_and(|c| c.load(Ordering::Relaxed)) {
            return Err(Error::Cancelled);
        }
        let mut s = scene.clone();
        s.camera = plan.camera(scene, k)?;
        let (base, per) = (k as f64 / plan.frames as f64, 1.0 / plan.frames as f64);
        let progress = |f: f64| {
            if let Some(p) = control.progress {
                p(base + f * per);
            }
        };
        let c = Control { cancel: control.cancel, progress: Some(&progress), allocations: control.allocations };
        let t = web_time::Instant::now();
        frame.render_into(mesh, &s, c, &mut pic)?;
        report.frame_ms.push(t.elapsed().as_secs_f64() * 1e3);
        let t = web_time::Instant::now();
        writer.push(&pic)?;
        report.write_ms += t.elapsed().as_secs_f64() * 1e3;
        report.written += 1;
        Ok(())
    };
    let mut load_wait_ms = 0.0;
    let result = match source {
        Source::Mesh(m) => (0..plan.frames).try_for_each(|k| draw_frame(k, m)),
        Source::Series { first, files, derived } => {
            // Each step once, in the order the frames show them (frame 0 shows step 0).
            let n = files.len();
            let mut order: Vec<usize> = (0..plan.frames).map(|k| plan.step(k, n)).collect();
            order.dedup();
            let rest = order[1..].iter().map(|&i| (i, files[i].clone())).collect();
            let (mut k, mut since) = (0u32, web_time::Instant::now());
            crate::series::each_step((0, *first), rest, derived, |i, step| {
                load_wait_ms += since.elapsed().as_secs_f64() * 1e3;
                while k < plan.frames && plan.step(k, n) == i {
                    draw_frame(k, &step.mesh)?;
                    k += 1;
                }
                since = web_time::Instant::now();
                Ok(())
            })
        }
    };
    report.load_wait_ms = load_wait_ms;
    match result {
        Ok(()) => {}
        Err(Error::Cancelled) => report.cancelled = true,
        Err(e) => {
            // The frames so far are still closed into a playable file.
            let _ = writer.finish();
            return Err(e);
        }
    }
    let t = web_time::Instant::now();
    if report.written > 0 || matches!(format, Format::Frames(_)) {
        writer.finish()?;
    } else if let Writer::Mp4 { mut child, part, .. } = writer {
        let _ = child.kill();
        let _ = child.wait();
        let _ = std::fs::remove_file(part);
    } else if let Writer::Gif { part, .. } = writer {
        let _ = std::fs::remove_file(part);
    }
    report.write_ms += t.elapsed().as_secs_f64() * 1e3;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::atomic::AtomicBool;

    /// Cancelled halfway (as Ctrl-C does), the GIF is closed with the frames done: it decodes,
    /// with exactly as many frames as the report says were written.
    #[test]
    fn a_cancelled_movie_keeps_its_frames() {
        let mesh = crate::generate::Block::with_cells(3000).unwrap().build(&["linear"]).unwrap();
        let spec = crate::scene::SceneSpec::parse(r#"{"pbvr": {"particles": 20000}}"#, Path::new(".")).unwrap();
        let (scene, _) = spec.complete(&mesh, mesh.tets.len(), Some((40, 30))).unwrap();
        let dir = std::env::temp_dir().join(format!("pbvr-movie-cancel-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let out = dir.join("c.gif");
        let cancel = AtomicBool::new(false);
        let progress = |f: f64| {
            if f >= 0.5 {
                cancel.store(true, Ordering::Relaxed);
            }
        };
        let control = Control { cancel: Some(&cancel), progress: Some(&progress), ..Default::default() };
        let plan = Plan { frames: 8, orbit: 90.0, fps: 10.0 };
        let mut frame = Frame::new(crate::backend::CpuBackend::default());
        let r = make(&mut frame, Source::Mesh(&mesh), &scene, &plan, &out, control).unwrap();
        assert!(r.cancelled && r.written >= 1 && r.written < 8, "{r:?}");
        let mut d = gif::DecodeOptions::new().read_info(std::fs::File::open(&out).unwrap()).unwrap();
        let mut n = 0;
        while d.read_next_frame().unwrap().is_some() {
            n += 1;
        }
        assert_eq!(n, r.written);
        assert!(!part_name(&out).exists(), "the partial file was renamed into place");
    }

    #[test]
    fn steps_spread_over_frames_and_formats_by_name() {
        let p = Plan { frames: 6, orbit: 0.0, fps: 12.0 };
        let steps: Vec<usize> = (0..6).map(|k| p.step(k, 3)).collect();
        assert_eq!(steps, vec![0, 0, 1, 1, 2, 2]);
        let p = Plan { frames: 2, ..p };
        assert_eq!((0..2).map(|k| p.step(k, 5)).collect::<Vec<_>>(), vec![0, 2]);
        assert!(matches!(Format::of(Path::new("a.gif")).unwrap(), Format::Gif(_)));
        assert!(matches!(Format::of(Path::new("a.MP4")).unwrap(), Format::Mp4(_)));
        assert!(matches!(Format::of(Path::new("frames/")).unwrap(), Format::Frames(_)));
        assert!(matches!(Format::of(Path::new("frames")).unwrap(), Format::Frames(_)));
        assert!(Format::of(Path::new("a.avi")).unwrap_err().to_string().contains(".gif, .mp4"));
        assert!(Plan { frames: 0, orbit: 0.0, fps: 1.0 }.check().is_err());
        assert!(Plan { frames: 1, orbit: f64::NAN, fps: 1.0 }.check().is_err());
    }
}

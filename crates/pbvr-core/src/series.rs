//! Time series outside the viewer (a `.pvd`'s steps): which steps to draw
//! (`--time all|N|t=VALUE`), each step's output name from a pattern
//! (`-o frames/step_%04d.png`), the transfer function's range over every step
//! (`--range all`, ParaView's "rescale over all timesteps"), and the steps
//! loaded one ahead on a background thread while the previous one renders
//! (inline where threads are missing, as in the browser).
//!
//! Caches keyed by a mesh's address (the frame's plan, a backend's resident
//! mesh) must not meet a new mesh at a freed one's address: a caller drawing
//! steps in turn keeps the step it drew last alive until the next one is drawn
//! (`pbvr render`, `pbvr movie` and Python's `render_series` do).

use crate::derive::DerivedFields;
use crate::error::{Error, Result};
use crate::io::Loaded;
use crate::scene::{defaults, SceneSpec};
use crate::Scene;
use std::path::{Path, PathBuf};

/// Which steps of a series to draw.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Steps {
    /// The first step (what a `.pvd` gives without `--time`).
    First,
    /// Every step, in order.
    All,
    /// The step of this index (from 0).
    Index(usize),
    /// The step of this time value.
    Time(f64),
}

impl Steps {
    /// Parses `all`, `first`, `N` or `t=VALUE`.
    pub fn parse(text: &str) -> Result<Steps> {
        let t = text.trim();
        let bad = || Error::Refused(format!("--time: '{text}': give all, first, a step index N, or t=VALUE"));
        match t {
            "all" => Ok(Steps::All),
            "first" => Ok(Steps::First),
            _ => {
                if let Some(v) = t.strip_prefix("t=") {
                    let x: f64 = v.trim().parse().map_err(|_| bad())?;
                    if !x.is_finite() {
                        return Err(bad());
                    }
                    Ok(Steps::Time(x))
                } else {
                    t.parse().map(Steps::Index).map_err(|_| bad())
                }
            }
        }
    }

    /// The indices of the chosen steps of a series with these `times`.
    pub fn select(&self, times: &[f64]) -> Result<Vec<usize>> {
        let n = times.len();
        let list = || times.iter().map(|t| t.to_string()).collect::<Vec<_>>().join(", ");
        match *self {
            Steps::First => Ok(vec![0]),
            Steps::All => Ok((0..n).collect()),
            Steps::Index(i) if i < n => Ok(vec![i]),
            Steps::Index(i) => Err(Error::Refused(format!("--time {i}: the series has {n} steps (0..={})", n - 1))),
            Steps::Time(t) => {
                // The step of that time, up to rounding of the written value.
                let tol = 1e-9 * times.iter().fold(1.0f64, |m, x| m.max(x.abs()));
                match times.iter().position(|x| (x - t).abs() <= tol) {
                    Some(i) => Ok(vec![i]),
                    None => Err(Error::Refused(format!("--time t={t}: no step has that time (times: {})", list()))),
                }
            }
        }
    }
}

/// Whether `pattern` holds a step number pattern (`%d`, `%04d`).
pub fn has_pattern(pattern: &Path) -> bool {
    split_pattern(&pattern.to_string_lossy()).is_some()
}

/// (before, zero-padded width, after) of the first `%d` / `%0Nd` in `text`.
fn split_pattern(text: &str) -> Option<(&str, usize, &str)> {
    let mut from = 0;
    while let Some(i) = text[from..].find('%').map(|i| i + from) {
        let rest = &text[i + 1..];
        let digits = rest.chars().take_while(|c| c.is_ascii_digit()).count();
        if rest[digits..].starts_with('d') {
            let width = if digits > 0 { rest[..digits].parse().ok()? } else { 0 };
            return Some((&text[..i], width, &rest[digits + 1..]));
        }
        from = i + 1;
    }
    None
}

/// The output name of step `index` from `pattern` (`frames/step_%04d.png` →
/// `frames/step_0003.png`); a name without a pattern is returned as it is.
pub fn output_name(pattern: &Path, index: usize) -> PathBuf {
    let text = pattern.to_string_lossy();
    match split_pattern(&text) {
        Some((a, w, b)) => PathBuf::from(format!("{a}{index:0w$}{b}")),
        None => pattern.to_path_buf(),
    }
}

/// Checks the output names of steps `chosen` from `pattern` (PNG; several steps need a
/// pattern) and makes the pattern's folder when it is missing (a series writes many files, as
/// a movie's folder does).
pub fn prepare_outputs(pattern: &Path, chosen: &[usize]) -> Result<()> {
    if chosen.len() > 1 && !has_pattern(pattern) {
        return Err(Error::Refused(format!(
            "-o {}: {} steps need a name pattern with the step number, e.g. frames/step_%04d.png",
            pattern.display(),
            chosen.len()
        )));
    }
    if has_pattern(pattern) {
        if let Some(dir) = pattern.parent().filter(|d| !d.as_os_str().is_empty() && !d.is_dir()) {
            std::fs::create_dir_all(dir).map_err(|e| Error::Io { path: dir.to_path_buf(), source: e })?;
        }
    }
    for &i in chosen {
        crate::io::check_output(&output_name(pattern, i), &["png"])?;
    }
    Ok(())
}

/// Loads step file `path` with `derived` applied.
pub fn load_step(path: &Path, derived: &DerivedFields) -> Result<Loaded> {
    let mut l = crate::io::load(path)?;
    crate::derive::apply(&mut l.mesh, derived)?;
    Ok(l)
}

/// The finite range of `field` over every file of `files` (each loaded in turn, with
/// `derived`), widened as a constant field's default range is; `progress` gets the
/// fraction done.
pub fn range_over(files: &[PathBuf], field: &str, derived: &DerivedFields, progress: &dyn Fn(f64)) -> Result<[f64; 2]> {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for (i, f) in files.iter().enumerate() {
        let l = load_step(f, derived)?;
        let fd = l.mesh.field(field).map_err(|e| Error::Refused(format!("{}: {e}", f.display())))?;
        if fd.min.is_finite() {
            lo = lo.min(fd.min);
        }
        if fd.max.is_finite() {
            hi = hi.max(fd.max);
        }
        progress((i + 1) as f64 / files.len() as f64);
    }
    crate::scene::defaults::widen(lo, hi)
        .ok_or_else(|| Error::Refused(format!("field '{field}' has no finite values in any step")))
}

/// Steps loaded in order, the next one on a background thread while the caller draws the
/// current one (at most one step ahead); loaded inline where no thread can be started.
pub struct Prefetch {
    rx: Option<std::sync::mpsc::Receiver<(usize, Result<Loaded>)>>,
    rest: std::vec::IntoIter<(usize, PathBuf)>,
    derived: DerivedFields,
}

impl Prefetch {
    /// Starts loading `steps` (index, file) with `derived` applied to each.
    pub fn new(steps: Vec<(usize, PathBuf)>, derived: DerivedFields) -> Prefetch {
        let (tx, rx) = std::sync::mpsc::sync_channel(0);
        let list = steps.clone();
        let d = derived.clone();
        let spawned = std::thread::Builder::new().name("pbvr-prefetch".into()).spawn(move || {
            for (i, f) in list {
                let r = load_step(&f, &d);
                let failed = r.is_err();
                if tx.send((i, r)).is_err() || failed {
                    return;
                }
            }
        });
        match spawned {
            Ok(_) => Prefetch { rx: Some(rx), rest: Vec::new().into_iter(), derived },
            Err(_) => Prefetch { rx: None, rest: steps.into_iter(), derived },
        }
    }
}

impl Iterator for Prefetch {
    type Item = (usize, Result<Loaded>);

    fn next(&mut self) -> Option<Self::Item> {
        match &self.rx {
            Some(rx) => rx.recv().ok(),
            None => self.rest.next().map(|(i, f)| (i, load_step(&f, &self.derived))),
        }
    }
}

/// A series ready to draw: the scene every step is drawn with (completed on the first chosen
/// step; with `range_all` the range over every step), and the chosen steps.
pub struct Series {
    /// The scene of every step.
    pub scene: Scene,
    /// The defaults the scene took, in words.
    pub taken: Vec<String>,
    /// The chosen steps' indices, in order.
    pub chosen: Vec<usize>,
    /// Every step's (time, file).
    pub steps: Vec<(f64, PathBuf)>,
    /// The first chosen step, loaded.
    first: Loaded,
}

impl Series {
    /// Chooses `which` of `steps` (step 0 is `first`, already loaded with the spec's derived
    /// fields), and completes `spec` on the first chosen step (`size` as `--size`); with
    /// `range_all` the transfer function's range is the union over every step (`progress`
    /// gets the fraction of steps read).
    pub fn new(
        mut spec: SceneSpec,
        first: Loaded,
        steps: Vec<(f64, PathBuf)>,
        which: Steps,
        range_all: bool,
        size: Option<(u32, u32)>,
        progress: &dyn Fn(f64),
    ) -> Result<Series> {
        let times: Vec<f64> = steps.iter().map(|s| s.0).collect();
        let chosen = which.select(&times)?;
        let first = if chosen[0] == 0 { first } else { load_step(&steps[chosen[0]].1, &spec.derived_fields)? };
        let field = match &spec.field {
            Some(f) => f.clone(),
            None => defaults::default_field(&first.mesh)
                .ok_or_else(|| Error::scene("field", "missing, and the first step has no fields"))?,
        };
        spec.field = Some(field.clone());
        if range_all {
            let files: Vec<PathBuf> = steps.iter().map(|s| s.1.clone()).collect();
            spec.transfer_function.range = Some(range_over(&files, &field, &spec.derived_fields, progress)?);
        }
        let cells_in_file: usize = first.report.cells_in.values().sum();
        let (scene, taken) = spec.complete(&first.mesh, cells_in_file, size)?;
        Ok(Series { scene, taken, chosen, steps, first })
    }

    /// The first chosen step, loaded (for a caller that draws the steps its own way, as a
    /// movie spreading them over its frames does).
    pub fn into_first(self) -> Loaded {
        self.first
    }

    /// Calls `draw(index, step)` for every chosen step in order, the next one loading in the
    /// background meanwhile; the step drawn last stays alive until the next is drawn (caches
    /// keyed by a mesh's address). Stops at the first error.
    pub fn for_each(self, draw: impl FnMut(usize, &Loaded) -> Result<()>) -> Result<()> {
        let rest: Vec<(usize, PathBuf)> = self.chosen[1..].iter().map(|&i| (i, self.steps[i].1.clone())).collect();
        each_step((self.chosen[0], self.first), rest, self.scene.derived_fields.clone(), draw)
    }
}

/// Calls `draw(index, step)` for `first` (a step already loaded, and its index), then for
/// each of `rest` (index, file) in order, loading the next one in the background meanwhile
/// ([`Prefetch`], with `derived` applied); the step drawn last stays alive until the next is
/// drawn (caches keyed by a mesh's address). Stops at the first error; a load's error names
/// its file.
pub fn each_step(
    first: (usize, Loaded),
    rest: Vec<(usize, PathBuf)>,
    derived: DerivedFields,
    mut draw: impl FnMut(usize, &Loaded) -> Result<()>,
) -> Result<()> {
    let files: Vec<(usize, PathBuf)> = rest.clone();
    let mut prefetch = Prefetch::new(rest, derived);
    let mut _previous: Option<Loaded> = None;
    let mut current = Some((first.0, Ok(first.1)));
    while let Some((i, loaded)) = current.take() {
        let loaded = loaded.map_err(|e| match files.iter().find(|f| f.0 == i) {
            Some((_, f)) => Error::Refused(format!("{}: {e}", f.display())),
            None => e,
        })?;
        draw(i, &loaded)?;
        _previous = Some(loaded);
        current = prefetch.next();
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn steps_and_names() {
        let times = [0.0, 0.5, 1.0];
        assert_eq!(Steps::parse("all").unwrap().select(&times).unwrap(), vec![0, 1, 2]);
        assert_eq!(Steps::parse("2").unwrap().select(&times).unwrap(), vec![2]);
        assert_eq!(Steps::parse("t=0.5").unwrap().select(&times).unwrap(), vec![1]);
        assert!(Steps::parse("3").unwrap().select(&times).unwrap_err().to_string().contains("3 steps"));
        assert!(Steps::parse("t=0.7").unwrap().select(&times).unwrap_err().to_string().contains("0.5"));
        assert!(Steps::parse("soon").is_err());
        assert_eq!(output_name(Path::new("f/step_%04d.png"), 3), PathBuf::from("f/step_0003.png"));
        assert_eq!(output_name(Path::new("f/s%d_x.png"), 12), PathBuf::from("f/s12_x.png"));
        assert_eq!(output_name(Path::new("f/100%.png"), 1), PathBuf::from("f/100%.png"));
        assert!(has_pattern(Path::new("a_%3d.png")) && !has_pattern(Path::new("a.png")));
    }
}

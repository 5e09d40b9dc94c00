//! A scripted run of the window (`--orbit`, `--frames`, `--rest-frames`,
//! `--screenshot-dir`, `--frame-log`, `--soak-every`, `--exit`): what it does, as the window
//! reads it, and the soak's edits (docs/reliability.md): every N frames the next of a
//! transfer-function edit, a field switch, a resize between two sizes and a volume switch,
//! applied to the session here so that the window only asks for them.

use crate::session::Session;
use anyhow::Result;
use pbvr_core::{Location, TransferFunction};
use std::path::PathBuf;

/// What a scripted run does, from `ViewArgs`.
#[derive(Clone, Debug, PartialEq)]
pub struct Script {
    /// Degrees of azimuth per moving frame.
    pub orbit_deg: f64,
    /// Moving frames.
    pub frames: u64,
    /// Still frames after them.
    pub rest_frames: u64,
    /// Screenshot folder.
    pub screenshot_dir: Option<PathBuf>,
    /// Frame log (JSON lines, each flushed as it is written).
    pub frame_log: Option<PathBuf>,
    /// Every this many frames, the next [`SoakEdit`] (`--soak-every N`).
    pub soak_every: Option<u64>,
    /// Close the window at the end.
    pub exit: bool,
}

/// One of the soak's edits, in the order [`SoakEdit::CYCLE`] takes them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SoakEdit {
    /// The opacity halved, then restored (new particles, same colours).
    TransferFunction,
    /// The next field of the mesh, the transfer function moved onto its range.
    Field,
    /// The render size (and the window) switched between two sizes.
    Resize,
    /// The next volume (series step), when more than one is loaded.
    Volume,
}

impl SoakEdit {
    /// The edits of one cycle, in order.
    pub const CYCLE: [SoakEdit; 4] = [SoakEdit::TransferFunction, SoakEdit::Field, SoakEdit::Resize, SoakEdit::Volume];

    /// The name the frame log gives it.
    pub fn name(self) -> &'static str {
        match self {
            SoakEdit::TransferFunction => "transfer_function",
            SoakEdit::Field => "field",
            SoakEdit::Resize => "resize",
            SoakEdit::Volume => "volume",
        }
    }
}

impl Script {
    /// The edit due before frame `frame` and how many edits came before it: every
    /// `soak_every` frames (none at frame 0), the next of [`SoakEdit::CYCLE`].
    pub fn soak_edit(&self, frame: u64) -> Option<(SoakEdit, u64)> {
        let n = self.soak_every.filter(|&n| n > 0)?;
        if frame == 0 || !frame.is_multiple_of(n) {
            return None;
        }
        let k = frame / n - 1;
        Some((SoakEdit::CYCLE[(k % 4) as usize], k))
    }
}

/// The two render sizes a soak switches between: the scene's own and three quarters of it.
fn soak_size(base: (u32, u32), k: u64) -> (u32, u32) {
    // `k` counts all edits; this resize is the (k / 4)-th one.
    if (k / 4).is_multiple_of(2) {
        ((base.0 * 3 / 4).max(1), (base.1 * 3 / 4).max(1))
    } else {
        base
    }
}

/// The two window inner sizes a soak switches between.
pub const SOAK_WINDOWS: [[f32; 2]; 2] = [[900.0, 640.0], [1040.0, 720.0]];

/// The scalars a mesh offers: each field, a vector as its magnitude.
fn scalars(session: &Session) -> Vec<String> {
    let m = session.mesh();
    let mut v: Vec<(bool, String)> = m
        .fields
        .iter()
        .map(|f| {
            let name = if f.components > 1 { format!("{}_magnitude", f.name) } else { f.name.clone() };
            (f.location == Location::Cell, name)
        })
        .collect();
    v.sort_by_key(|(cell, _)| *cell);
    v.into_iter().map(|(_, n)| n).collect()
}

/// `tf`'s points moved linearly from its range onto `range`.
fn moved(tf: &TransferFunction, range: [f64; 2]) -> pbvr_core::Result<TransferFunction> {
    let [a, b] = tf.range;
    let map = |x: f64| range[0] + (x - a) / (b - a) * (range[1] - range[0]);
    let rgb = tf.rgb_points.iter().map(|&(x, c)| (map(x), c)).collect();
    let op = tf.opacity_points.iter().map(|&(x, o)| (map(x), o)).collect();
    TransferFunction::new(range, rgb, op, tf.unit_distance)
}

/// Applies soak edit `edit` (the `k`-th edit of the run) to `session`, whose scene's own
/// image size is `base`. Returns what it did, in words (for the frame log), and the window
/// inner size to ask for when the edit is a resize.
pub fn apply_soak(
    session: &mut Session,
    edit: SoakEdit,
    k: u64,
    base: (u32, u32),
) -> Result<(String, Option<[f32; 2]>)> {
    match edit {
        SoakEdit::TransferFunction => {
            let tf = &session.scene.transfer_function;
            let f = if (k / 4).is_multiple_of(2) { 0.5 } else { 2.0 };
            let op = tf.opacity_points.iter().map(|&(x, a)| (x, (a * f).clamp(0.0, 1.0))).collect();
            session.scene.transfer_function =
                TransferFunction::new(tf.range, tf.rgb_points.clone(), op, tf.unit_distance)?;
            session.touch();
            Ok((format!("opacity x{f}"), None))
        }
        SoakEdit::Field => {
            let names = scalars(session);
            if names.is_empty() {
                return Ok(("field (the mesh has none)".into(), None));
            }
            let at = names.iter().position(|n| *n == session.scene.field);
            let next = names[at.map_or(0, |i| (i + 1) % names.len())].clone();
            if Some(&next) == at.map(|i| &names[i]) {
                return Ok((format!("field {next} (the only one)"), None));
            }
            let range = {
                let f = session.mesh().field(&next)?;
                if f.min < f.max && f.min.is_finite() && f.max.is_finite() {
                    [f.min, f.max]
                } else {
                    let c = if f.min.is_finite() { f.min } else { 0.0 };
                    [c - 1.0, c + 1.0]
                }
            };
            session.scene.transfer_function = moved(&session.scene.transfer_function, range)?;
            session.scene.field = next.clone();
            session.touch();
            Ok((format!("field {next}"), None))
        }
        SoakEdit::Resize => {
            let (w, h) = soak_size(base, k);
            session.scene.camera.width = w;
            session.scene.camera.height = h;
            session.controller.set_size((w, h));
            session.touch();
            Ok((format!("size {w}x{h}"), Some(SOAK_WINDOWS[((k / 4) % 2) as usize])))
        }
        SoakEdit::Volume => {
            let n = session.volumes().len();
            if n < 2 {
                return Ok(("volume (only one loaded)".into(), None));
            }
            let next = (session.current() + 1) % n;
            session.show_volume(next)?;
            Ok((format!("volume {next} of {n}"), None))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn soak_edits_come_every_n_frames_in_turn() {
        let s = Script {
            orbit_deg: 1.0,
            frames: 100,
            rest_frames: 0,
            screenshot_dir: None,
            frame_log: None,
            soak_every: Some(10),
            exit: true,
        };
        let due: Vec<(u64, SoakEdit)> = (0..100).filter_map(|f| s.soak_edit(f).map(|(e, _)| (f, e))).collect();
        assert_eq!(due.len(), 9);
        assert_eq!(due[0], (10, SoakEdit::TransferFunction));
        assert_eq!(due[1], (20, SoakEdit::Field));
        assert_eq!(due[2], (30, SoakEdit::Resize));
        assert_eq!(due[3], (40, SoakEdit::Volume));
        assert_eq!(due[4], (50, SoakEdit::TransferFunction));
        assert_eq!(Script { soak_every: None, ..s.clone() }.soak_edit(10), None);
        assert_eq!(Script { soak_every: Some(0), ..s }.soak_edit(10), None);
        // The resizes alternate between two sizes.
        assert_eq!(soak_size((800, 600), 2), (600, 450));
        assert_eq!(soak_size((800, 600), 6), (800, 600));
        assert_eq!(soak_size((800, 600), 10), (600, 450));
    }
}

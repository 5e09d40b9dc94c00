//! Every limit of the renderer in one place, and the checks of a scene against them: the
//! scene parser, the command line, the viewer, the Python bindings and the buffers all check
//! against these. [`check_scene`] runs wherever a scene is completed or changed by overrides
//! (`SceneSpec::complete`, `SceneSpec::into_complete`, `Scene::parse`, `Overrides::apply`), so
//! every front end meets it before a buffer is allocated; [`check_for`] adds a backend's own
//! limits (a GPU's binding size) for a caller that knows its backend.

use crate::backend::Capabilities;
use crate::error::{Error, Result};
use crate::scene::{PbvrSettings, Scene};

/// Largest subpixel level l (l × l subpixels per pixel).
pub const MAX_SUBPIXEL_LEVEL: u32 = 16;

/// Most depth layers per subpixel (3D superimposing).
pub const MAX_LAYERS: u32 = 64;

/// Most ensembles (independent passes) per render.
pub const MAX_ENSEMBLES: u32 = 65536;

/// Largest image side in pixels.
pub const MAX_IMAGE_SIDE: u32 = 16384;

/// Most worker threads.
pub const MAX_THREADS: usize = 4096;

/// Most candidates one render may draw (all ensembles together): about an hour of CPU time.
pub const MAX_CANDIDATES: f64 = 1e11;

/// Largest p_max of paper mode (the candidate cap).
pub const MAX_PARTICLES: u64 = MAX_CANDIDATES as u64;

/// Largest nearest-particle subpixel buffer, bytes (4 GiB: 2²⁹ u64 subpixels, so indices fit in u32).
pub const MAX_BUFFER_BYTES: u64 = 4 << 30;

/// Largest layered subpixel buffer, bytes (2 GiB).
pub const MAX_LAYER_BYTES: u64 = 2 << 30;

/// Bytes of the nearest-particle subpixel buffer of a `width × height` image at subpixel
/// level `level` (one u64 key per subpixel).
pub fn buffer_bytes(width: u32, height: u32, level: u32) -> u64 {
    width as u64 * height as u64 * (level as u64 * level as u64) * 8
}

/// Bytes of the layered buffer: [`buffer_bytes`] × `layers` (K keys per subpixel).
pub fn layer_bytes(width: u32, height: u32, level: u32, layers: u32) -> u64 {
    buffer_bytes(width, height, level).saturating_mul(layers as u64)
}

fn refuse(what: &str, msg: String) -> Error {
    Error::Refused(format!("{what}: {msg}"))
}

fn range<T: PartialOrd + std::fmt::Display>(what: &str, v: T, lo: T, hi: T) -> Result<()> {
    if lo <= v && v <= hi {
        Ok(())
    } else {
        Err(refuse(what, format!("{v} is outside {lo}..={hi} (pbvr_core::limits)")))
    }
}

/// Checks an image size and the renderer's knobs against the limits of this module, with a
/// subpixel buffer of at most `max_buffer` bytes and at most `max_layers` layers (the CPU's
/// own limits, or a device's: [`check_for`]). Allocates nothing.
pub fn check_settings(width: u32, height: u32, p: &PbvrSettings, max_buffer: u64, max_layers: u32) -> Result<()> {
    range("image width", width, 1, MAX_IMAGE_SIDE)?;
    range("image height", height, 1, MAX_IMAGE_SIDE)?;
    range("subpixel_level", p.subpixel_level, 1, MAX_SUBPIXEL_LEVEL)?;
    range("ensembles", p.ensembles, 1, MAX_ENSEMBLES)?;
    range("layers", p.layers, 1, MAX_LAYERS.min(max_layers))?;
    if let Some(n) = p.particles {
        range("particles", n, 1, MAX_PARTICLES)?;
    }
    let l = p.subpixel_level;
    let b = buffer_bytes(width, height, l);
    let cap = MAX_BUFFER_BYTES.min(max_buffer);
    if b > cap {
        return Err(refuse(
            "subpixel buffer",
            format!(
                "{width}x{height} pixels at subpixel level {l} need {:.2} GiB, more than the {:.2} GiB allowed: \
                 lower the size or the subpixel level",
                b as f64 / (1u64 << 30) as f64,
                cap as f64 / (1u64 << 30) as f64
            ),
        ));
    }
    if p.layers > 1 {
        let k = layer_bytes(width, height, l, p.layers);
        let cap = MAX_LAYER_BYTES.min(max_buffer);
        if k > cap {
            return Err(refuse(
                "layer buffer",
                format!(
                    "{} layers of {width}x{height} pixels at subpixel level {l} need {:.2} GiB, more than the {:.2} GiB \
                     allowed: lower the layers, the size or the subpixel level",
                    p.layers,
                    k as f64 / (1u64 << 30) as f64,
                    cap as f64 / (1u64 << 30) as f64
                ),
            ));
        }
    }
    Ok(())
}

/// Checks a complete scene against the CPU's limits (image side, subpixel level, layers,
/// ensembles, particles, buffer bytes). Allocates nothing.
pub fn check_scene(scene: &Scene) -> Result<()> {
    check_settings(scene.camera.width, scene.camera.height, &scene.pbvr, MAX_BUFFER_BYTES, MAX_LAYERS)
}

/// [`check_scene`] against a backend's own limits too: its largest subpixel buffer (for a
/// GPU, its storage-binding and buffer sizes) and its layer count.
pub fn check_for(scene: &Scene, caps: &Capabilities) -> Result<()> {
    check_settings(scene.camera.width, scene.camera.height, &scene.pbvr, caps.max_buffer_bytes, caps.max_layers)
        .map_err(|e| match e {
            Error::Refused(m) => Error::Refused(format!("{m} ({} backend: {})", caps.name, caps.device)),
            e => e,
        })
}

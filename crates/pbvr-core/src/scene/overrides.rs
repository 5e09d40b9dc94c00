//! Overrides of a scene's renderer knobs and image size, one definition for
//! every front end: `pbvr render`'s flags (`--mode --particles
//! --subpixel-level --ensembles --seed --layers --size --depth-enhancement --shade`)
//! and the Python bindings' keyword arguments of the same names. Values are
//! checked against [`crate::limits`] here, so both refuse the same way.

use super::camera::Camera;
use super::{Mode, PbvrSettings, Scene, SceneSpec};
use crate::error::{Error, Result};
use crate::limits;

/// What to change in a scene; `None` (or `false`) leaves the scene's value.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Overrides {
    /// Density model.
    pub mode: Option<Mode>,
    /// p_max of Eq. 1 (paper mode).
    pub particles: Option<u64>,
    /// Subpixel level l.
    pub subpixel_level: Option<u32>,
    /// Passes averaged.
    pub ensembles: Option<u32>,
    /// Seed of the random streams.
    pub seed: Option<u32>,
    /// Depth layers per subpixel (3D superimposing).
    pub layers: Option<u32>,
    /// Image size (width, height); the view angle or parallel scale is kept.
    pub size: Option<(u32, u32)>,
    /// Turn depth enhancement on.
    pub depth_enhancement: bool,
    /// Turn shading on (the scene's `shading` block, or its defaults).
    pub shade: bool,
}

fn check<T: PartialOrd + std::fmt::Display + Copy>(name: &str, v: T, lo: T, hi: T) -> Result<T> {
    if (lo..=hi).contains(&v) {
        Ok(v)
    } else {
        Err(Error::Refused(format!("{name} must be in {lo}..={hi}, got {v}")))
    }
}

impl Overrides {
    /// Applies the overrides to `scene` (knobs and size; the view angle or parallel scale is
    /// kept), then checks the result against [`limits::check_scene`] (the buffers' sizes
    /// too), so a front end refuses it before anything is allocated.
    pub fn apply(&self, scene: &mut Scene) -> Result<()> {
        self.apply_settings(&mut scene.pbvr)?;
        if self.shade {
            scene.shading.enabled = true;
        }
        if let Some((w, h)) = self.checked_size()? {
            let c = scene.camera;
            scene.camera = Camera::new(c.position, c.focal_point, c.view_up, c.projection, w, h)?;
        }
        limits::check_scene(scene)
    }

    /// The size override, checked against [`limits::MAX_IMAGE_SIDE`] (for a scene still to be
    /// completed from its mesh, which takes the size then).
    pub fn checked_size(&self) -> Result<Option<(u32, u32)>> {
        let Some((w, h)) = self.size else { return Ok(None) };
        let side = limits::MAX_IMAGE_SIDE;
        if !(1..=side).contains(&w) || !(1..=side).contains(&h) {
            return Err(Error::Refused(format!("size {w}x{h}: each side must be 1..={side}")));
        }
        Ok(Some((w, h)))
    }

    /// Applies every override but the size to a scene still to be completed from its mesh
    /// (its knobs and its shading).
    pub fn apply_spec(&self, spec: &mut SceneSpec) -> Result<()> {
        self.apply_settings(&mut spec.pbvr)?;
        if self.shade {
            spec.shading.enabled = true;
        }
        Ok(())
    }

    /// Applies every override but the size to the renderer's knobs, refusing values outside
    /// [`crate::limits`] (the message names the knob as the scene's `pbvr` key).
    pub fn apply_settings(&self, p: &mut PbvrSettings) -> Result<()> {
        if let Some(m) = self.mode {
            p.mode = Some(m);
        }
        if let Some(n) = self.particles {
            p.particles = Some(check("particles", n, 1, limits::MAX_PARTICLES)?);
        }
        if let Some(l) = self.subpixel_level {
            p.subpixel_level = check("subpixel_level", l, 1, limits::MAX_SUBPIXEL_LEVEL)?;
        }
        if let Some(r) = self.ensembles {
            p.ensembles = check("ensembles", r, 1, limits::MAX_ENSEMBLES)?;
        }
        if let Some(s) = self.seed {
            p.seed = s;
        }
        if let Some(k) = self.layers {
            p.layers = check("layers", k, 1, limits::MAX_LAYERS)?;
        }
        if self.depth_enhancement {
            p.depth_enhancement = true;
        }
        Ok(())
    }
}

/// A size written `WxH` (`1200x800`, `x` or `X`, spaces around the numbers allowed), or None
/// when the text is not of that form (the caller names the flag in its error).
pub fn parse_size(text: &str) -> Option<(u32, u32)> {
    let (w, h) = text.split_once(['x', 'X'])?;
    Some((w.trim().parse().ok()?, h.trim().parse().ok()?))
}

/// A mode by name (`paper`, `physical`).
pub fn parse_mode(name: &str) -> Result<Mode> {
    match name {
        "paper" => Ok(Mode::Paper),
        "physical" => Ok(Mode::Physical),
        other => Err(Error::Refused(format!("mode must be \"paper\" or \"physical\", got \"{other}\""))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    const S: &str = r#"{"field": "f",
      "camera": {"position": [0,0,5], "focal_point": [0,0,0], "view_angle": 30},
      "image": {"width": 64, "height": 48},
      "transfer_function": {"range": [0, 1], "rgb_points": [0, 0,0,1, 1, 1,0,0],
         "opacity_points": [0, 0, 1, 0.5], "unit_distance": 1}}"#;

    #[test]
    fn applies_and_refuses() {
        let mut s = Scene::parse(S, Path::new(".")).unwrap();
        let o = Overrides { seed: Some(9), ensembles: Some(2), size: Some((10, 20)), ..Default::default() };
        o.apply(&mut s).unwrap();
        assert_eq!((s.pbvr.seed, s.pbvr.ensembles, s.camera.width, s.camera.height), (9, 2, 10, 20));
        let e = Overrides { subpixel_level: Some(0), ..Default::default() }.apply(&mut s).unwrap_err().to_string();
        assert!(e.contains("subpixel_level must be in 1..=") && e.contains("got 0"), "{e}");
        assert!(Overrides { size: Some((0, 5)), ..Default::default() }.apply(&mut s).is_err());
        assert!(parse_mode("bogus").is_err());
    }
}

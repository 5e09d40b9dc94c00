//! The scene's `shading` block (docs/scene.md): Blinn–Phong lighting by the
//! drawn field's gradient, with vtkVolumeProperty's names and defaults. Every
//! key is optional; a block that is present is on unless it says
//! `"enabled": false`, and a scene without one is unshaded (bit for bit the
//! pictures of a renderer without shading). The rule itself is the kernels'
//! (`pbvr_kernels::shade`).

use crate::error::{Error, Result};
use serde_json::{json, Value};

/// Where the light is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Light {
    /// At the eye, pointing along the view: eye-space direction [0, 0, −1].
    Headlight,
    /// A direction in eye space (x to the right, y along view_up, z towards the viewer),
    /// pointing from the light; unit length.
    Direction([f64; 3]),
}

/// Which gradient a particle's normal comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum NormalsKind {
    /// Per-vertex gradients (volume-weighted means of the adjacent cells'), interpolated in
    /// the cell: continuous across cells.
    Smooth,
    /// Each cell's own constant gradient (KVS's choice: the tetrahedralisation shows).
    Flat,
}

/// The `shading` block.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Shading {
    /// Whether particles are lit (off: today's colours, bit for bit).
    pub enabled: bool,
    /// Ambient coefficient (0.1).
    pub ambient: f64,
    /// Diffuse coefficient (0.7).
    pub diffuse: f64,
    /// Specular coefficient (0.2), white.
    pub specular: f64,
    /// Specular exponent (10).
    pub specular_power: f64,
    /// Light both faces (|n·l|, |n·h|) (true).
    pub two_sided: bool,
    /// The light (the headlight).
    pub light: Light,
    /// Smooth or flat normals (smooth).
    pub normals: NormalsKind,
}

impl Default for Shading {
    /// Off, with VTK's coefficients.
    fn default() -> Shading {
        Shading {
            enabled: false,
            ambient: 0.1,
            diffuse: 0.7,
            specular: 0.2,
            specular_power: 10.0,
            two_sided: true,
            light: Light::Headlight,
            normals: NormalsKind::Smooth,
        }
    }
}

const KEYS: [&str; 8] =
    ["enabled", "ambient", "diffuse", "specular", "specular_power", "two_sided", "light", "normals"];

impl Shading {
    /// The defaults, turned on (`pbvr render --shade`).
    pub fn on() -> Shading {
        Shading { enabled: true, ..Shading::default() }
    }

    /// Parses a `shading` block (every key optional; on unless `enabled` is false).
    pub fn parse(v: &Value) -> Result<Shading> {
        let m = v.as_object().ok_or_else(|| Error::scene("shading", "must be an object"))?;
        super::check_keys(m, "shading", &KEYS)?;
        let mut s = Shading::on();
        if let Some(v) = m.get("enabled") {
            s.enabled = super::boolean(v, "shading.enabled")?;
        }
        if let Some(v) = m.get("two_sided") {
            s.two_sided = super::boolean(v, "shading.two_sided")?;
        }
        for (k, slot) in [
            ("ambient", &mut s.ambient),
            ("diffuse", &mut s.diffuse),
            ("specular", &mut s.specular),
            ("specular_power", &mut s.specular_power),
        ] {
            if let Some(v) = m.get(k) {
                let key = format!("shading.{k}");
                let x = super::num(v, &key)?;
                let hi = if k == "specular_power" { 1e4 } else { 100.0 };
                if !(0.0..=hi).contains(&x) {
                    return Err(Error::scene(&key, format!("must be in 0..={hi}, got {x}")));
                }
                *slot = x;
            }
        }
        if let Some(v) = m.get("light") {
            s.light = match v {
                Value::String(t) if t == "headlight" => Light::Headlight,
                Value::Array(_) => {
                    let d = super::vec3(v, "shading.light")?;
                    let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                    if !(n > 1e-12) {
                        return Err(Error::scene("shading.light", "a direction must not be zero"));
                    }
                    // (A unit vector as written back is kept as is: a saved scene reads back equal.)
                    Light::Direction(if (n - 1.0).abs() < 1e-12 { d } else { d.map(|c| c / n) })
                }
                _ => {
                    return Err(Error::scene(
                        "shading.light",
                        format!("must be \"headlight\" or an eye-space direction [x, y, z], got {v}"),
                    ))
                }
            };
        }
        if let Some(v) = m.get("normals") {
            s.normals = match v.as_str() {
                Some("smooth") => NormalsKind::Smooth,
                Some("flat") => NormalsKind::Flat,
                _ => return Err(Error::scene("shading.normals", format!("must be \"smooth\" or \"flat\", got {v}"))),
            };
        }
        Ok(s)
    }

    /// The whole block, every key written (defaults filled in).
    pub fn to_json(&self) -> Value {
        let light = match self.light {
            Light::Headlight => json!("headlight"),
            Light::Direction(d) => json!(d),
        };
        json!({
            "enabled": self.enabled,
            "ambient": self.ambient,
            "diffuse": self.diffuse,
            "specular": self.specular,
            "specular_power": self.specular_power,
            "two_sided": self.two_sided,
            "light": light,
            "normals": self.normals,
        })
    }

    /// The light's eye-space direction, pointing from the light (unit).
    pub fn light_eye(&self) -> [f64; 3] {
        match self.light {
            Light::Headlight => [0.0, 0.0, -1.0],
            Light::Direction(d) => d,
        }
    }

    /// The coefficients as the kernels take them.
    pub fn lighting(&self) -> pbvr_kernels::shade::Lighting {
        pbvr_kernels::shade::Lighting {
            ambient: self.ambient as f32,
            diffuse: self.diffuse as f32,
            specular: self.specular as f32,
            specular_power: self.specular_power as f32,
            two_sided: self.two_sided,
        }
    }

    /// The block with only what changes the particles (on/off and the normals): two scenes
    /// whose shading differs only in the lighting draw the same particles, so a recolour
    /// serves the edit.
    pub fn particle_part(&self) -> (bool, Option<NormalsKind>) {
        (self.enabled, self.enabled.then_some(self.normals))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_round_trip_and_errors_name_the_key() {
        let s = Shading::parse(&json!({})).unwrap();
        assert_eq!(s, Shading::on());
        assert_eq!(Shading::parse(&s.to_json()).unwrap(), s);
        let off = Shading::parse(&json!({"enabled": false})).unwrap();
        assert!(!off.enabled);
        let d = Shading::parse(&json!({"light": [0, 3, -4], "normals": "flat", "two_sided": false})).unwrap();
        assert_eq!(d.light, Light::Direction([0.0, 0.6, -0.8]));
        assert_eq!(d.normals, NormalsKind::Flat);
        assert_eq!(Shading::parse(&d.to_json()).unwrap(), d);
        for (v, key) in [
            (json!({"ambiant": 1}), "shading.ambiant"),
            (json!({"diffuse": -1}), "shading.diffuse"),
            (json!({"light": [0, 0, 0]}), "shading.light"),
            (json!({"light": "sun"}), "shading.light"),
            (json!({"normals": "round"}), "shading.normals"),
            (json!({"enabled": 1}), "shading.enabled"),
            (json!(3), "shading"),
        ] {
            let e = Shading::parse(&v).unwrap_err().to_string();
            assert!(e.contains(&format!("'{key}'")), "{v}: {e}");
        }
    }
}

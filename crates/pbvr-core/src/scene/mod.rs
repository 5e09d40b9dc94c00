//! Scene files (docs/scene.md): what to draw (mesh, field), how to look
//! at it (camera, image), the transfer function, and the renderer's knobs in
//! the optional `pbvr` block. Parsing is strict: unknown keys and bad values
//! are errors naming the key. A [`SceneSpec`] is a scene as written, blocks
//! optional; `defaults` completes it from the mesh into a [`Scene`].

pub mod camera;
pub mod defaults;
pub mod diagnose;
pub mod overrides;
pub mod presets;
pub mod shading;
pub mod tf;

use crate::error::{Error, Result};
use crate::limits;
use camera::{Camera, Projection};
use glam::DVec3;
use serde_json::{Map, Value};
use std::path::{Path, PathBuf};
use tf::TransferFunction;

/// Which particle density the renderer uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Mode {
    /// The paper's: p_cell = V_cell / V_grid · p_max, kept with probability = opacity.
    Paper,
    /// Density that converges to the emission–absorption integral.
    Physical,
}

/// The renderer's knobs (`pbvr` block); every key optional.
#[derive(Clone, Debug, PartialEq)]
pub struct PbvrSettings {
    /// p_max of Eq. 1; its presence selects paper mode by default.
    pub particles: Option<u64>,
    /// l: each pixel holds l × l subpixels.
    pub subpixel_level: u32,
    /// Seed of the counter-based random streams.
    pub seed: u32,
    /// Repetitions with independent streams, averaged.
    pub ensembles: u32,
    /// Depth layers per subpixel (3D superimposing); 1 = nearest particle only.
    pub layers: u32,
    /// Weight subpixels by ζ = (zmax − z)/(zmax − zmin).
    pub depth_enhancement: bool,
    /// Paper mode: cells whose mean opacity is below this are skipped.
    pub skip_threshold: f64,
    /// Explicit mode; `None` picks paper when `particles` is given.
    pub mode: Option<Mode>,
    /// Draw non-finite field values as transparent instead of refusing.
    pub nonfinite_transparent: bool,
}

impl Default for PbvrSettings {
    fn default() -> Self {
        PbvrSettings {
            particles: None,
            subpixel_level: 3,
            seed: 1,
            ensembles: 1,
            layers: 1,
            depth_enhancement: false,
            skip_threshold: 1e-3,
            mode: None,
            nonfinite_transparent: false,
        }
    }
}

impl PbvrSettings {
    /// The mode in effect: explicit, else paper when `particles` is given.
    pub fn effective_mode(&self) -> Mode {
        self.mode.unwrap_or(if self.particles.is_some() { Mode::Paper } else { Mode::Physical })
    }
}

/// A parsed scene.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    /// Mesh path, resolved against the scene file's folder; `None` when the mesh is given in
    /// memory (a program's arrays: the scene then has no `mesh` key).
    pub mesh: Option<PathBuf>,
    /// Name of the field to draw.
    pub field: String,
    /// Camera (clipping range not yet fitted to the mesh).
    pub camera: Camera,
    /// Background colour, RGB in 0..1.
    pub background: [f64; 3],
    /// Colour and opacity of the scalar.
    pub transfer_function: TransferFunction,
    /// Renderer knobs.
    pub pbvr: PbvrSettings,
    /// `derived_fields`: new fields by expression (name, expression), added to the mesh by
    /// [`crate::derive::apply`] before the scene is drawn.
    pub derived_fields: crate::derive::DerivedFields,
    /// `color_field`: the field that colours the particles, when not `field`.
    pub color_field: Option<String>,
    /// `opacity_field`: the field that decides where particles are (Eq. 1, the opacity
    /// bounds, the acceptance), when not `field`.
    pub opacity_field: Option<String>,
    /// `shading`: lighting by the opacity field's gradient (off unless the block is given).
    pub shading: shading::Shading,
}

fn obj<'a>(v: &'a Value, key: &str) -> Result<&'a Map<String, Value>> {
    v.as_object().ok_or_else(|| Error::scene(key, "must be an object"))
}

fn check_keys(m: &Map<String, Value>, prefix: &str, allowed: &[&str]) -> Result<()> {
    for k in m.keys() {
        if !allowed.contains(&k.as_str()) {
            let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
            return Err(Error::scene(&key, format!("unknown key (allowed: {})", allowed.join(", "))));
        }
    }
    Ok(())
}

fn get<'a>(m: &'a Map<String, Value>, prefix: &str, k: &str) -> Result<&'a Value> {
    m.get(k).ok_or_else(|| Error::scene(&join(prefix, k), "missing"))
}

fn join(prefix: &str, k: &str) -> String {
    if prefix.is_empty() {
        k.to_string()
    } else {
        format!("{prefix}.{k}")
    }
}

fn num(v: &Value, key: &str) -> Result<f64> {
    match v.as_f64() {
        Some(x) if x.is_finite() => Ok(x),
        _ => Err(Error::scene(key, format!("must be a finite number, got {v}"))),
    }
}

fn nums(v: &Value, key: &str) -> Result<Vec<f64>> {
    let a = v.as_array().ok_or_else(|| Error::scene(key, "must be an array of numbers"))?;
    a.iter().enumerate().map(|(i, x)| num(x, &format!("{key}[{i}]"))).collect()
}

fn vec3(v: &Value, key: &str) -> Result<[f64; 3]> {
    let a = nums(v, key)?;
    <[f64; 3]>::try_from(a.as_slice()).map_err(|_| Error::scene(key, format!("needs 3 numbers, got {}", a.len())))
}

fn uint(v: &Value, key: &str, lo: u64, hi: u64) -> Result<u64> {
    match v.as_u64() {
        Some(x) if (lo..=hi).contains(&x) => Ok(x),
        _ => Err(Error::scene(key, format!("must be an integer in {lo}..={hi}, got {v}"))),
    }
}

fn boolean(v: &Value, key: &str) -> Result<bool> {
    v.as_bool().ok_or_else(|| Error::scene(key, format!("must be true or false, got {v}")))
}

impl Scene {
    /// A scene for a mesh given in memory (no `mesh` path): draw `field` with `camera` and
    /// `transfer_function` on a black background, the renderer's knobs at their defaults.
    /// (For defaults taken from the mesh — camera, transfer function — use
    /// `SceneSpec::default().complete(&mesh, ...)`.)
    pub fn new(field: &str, camera: Camera, transfer_function: TransferFunction) -> Scene {
        Scene {
            mesh: None,
            field: field.to_string(),
            camera,
            background: [0.0; 3],
            transfer_function,
            pbvr: PbvrSettings::default(),
            derived_fields: Vec::new(),
            color_field: None,
            opacity_field: None,
            shading: shading::Shading::default(),
        }
    }

    /// The field that colours the particles: `color_field`, else `field`.
    pub fn color_field(&self) -> &str {
        self.color_field.as_deref().unwrap_or(&self.field)
    }

    /// The field that decides the opacity (and so where the particles are): `opacity_field`,
    /// else `field`.
    pub fn opacity_field(&self) -> &str {
        self.opacity_field.as_deref().unwrap_or(&self.field)
    }

    /// The mesh file, or an error naming the missing `mesh` key for a scene made for an
    /// in-memory mesh.
    pub fn mesh_path(&self) -> Result<&Path> {
        self.mesh.as_deref().ok_or_else(|| Error::scene("mesh", "missing (this scene was made for a mesh in memory)"))
    }

    /// Reads and parses a complete scene file (every block given); the mesh path
    /// is resolved against its folder and must exist. A scene that leaves blocks
    /// out is read with [`SceneSpec::load`] and completed from its mesh.
    pub fn load(path: &Path) -> Result<Scene> {
        let spec = SceneSpec::load(path)?;
        spec.into_complete()
    }

    /// Parses complete scene JSON; a relative mesh path is joined to `base` (not
    /// checked here). Missing blocks or keys are errors naming the key; use
    /// [`SceneSpec::parse`] and [`SceneSpec::complete`] to take the defaults.
    pub fn parse(text: &str, base: &Path) -> Result<Scene> {
        SceneSpec::parse(text, base)?.into_complete()
    }
}

/// A colour map named in a scene: its name and points on [0, 1].
#[derive(Clone, Debug, PartialEq)]
pub struct ColormapRef {
    /// What the scene said (`"Turbo"`, `"maps.json:Name"`, ...).
    pub name: String,
    /// Points on [0, 1], scaled to the range when the scene is completed.
    pub points: Vec<(f64, [f64; 3])>,
}

/// The camera block as given.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CameraSpec {
    /// Eye position.
    pub position: DVec3,
    /// Point looked at.
    pub focal_point: DVec3,
    /// Up direction.
    pub view_up: DVec3,
    /// Projection and its parameter.
    pub projection: Projection,
}

/// The image block as given.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImageSpec {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Background RGB in 0..1.
    pub background: [f64; 3],
}

/// The transfer-function block as given: every key optional.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct TfSpec {
    /// `range`.
    pub range: Option<[f64; 2]>,
    /// `rgb_points` (in scalar units).
    pub rgb_points: Option<Vec<(f64, [f64; 3])>>,
    /// `colormap` (in the block or at the root).
    pub colormap: Option<ColormapRef>,
    /// `opacity_points`.
    pub opacity_points: Option<Vec<(f64, f64)>>,
    /// `opacity_range`.
    pub opacity_range: Option<[f64; 2]>,
    /// `unit_distance`.
    pub unit_distance: Option<f64>,
}

/// A scene as written, before its mesh is known: what it leaves out is filled by
/// [`SceneSpec::complete`] from the mesh (see `scene::defaults` and docs/scene.md).
#[derive(Clone, Debug, PartialEq)]
pub struct SceneSpec {
    /// Mesh path, resolved against the scene file's folder; `None` for a mesh given in memory.
    pub mesh: Option<PathBuf>,
    /// `field`.
    pub field: Option<String>,
    /// `camera`.
    pub camera: Option<CameraSpec>,
    /// `image`.
    pub image: Option<ImageSpec>,
    /// `transfer_function` (all keys optional).
    pub transfer_function: TfSpec,
    /// Whether the scene had a `transfer_function` block at all.
    pub has_transfer_function: bool,
    /// Renderer knobs (`pbvr` block, missing keys at their defaults).
    pub pbvr: PbvrSettings,
    /// `derived_fields` (name, expression), in the file's order.
    pub derived_fields: crate::derive::DerivedFields,
    /// `color_field`.
    pub color_field: Option<String>,
    /// `opacity_field`.
    pub opacity_field: Option<String>,
    /// `shading` (off when the block is missing).
    pub shading: shading::Shading,
}

impl Default for SceneSpec {
    /// A spec with nothing given: a mesh in memory, everything taken from defaults.
    fn default() -> SceneSpec {
        SceneSpec {
            mesh: None,
            field: None,
            camera: None,
            image: None,
            transfer_function: TfSpec::default(),
            has_transfer_function: false,
            pbvr: PbvrSettings::default(),
            derived_fields: Vec::new(),
            color_field: None,
            opacity_field: None,
            shading: shading::Shading::default(),
        }
    }
}

impl SceneSpec {
    /// A spec for a bare mesh: everything but the mesh taken from defaults.
    pub fn bare(mesh: &Path) -> SceneSpec {
        SceneSpec { mesh: Some(mesh.to_path_buf()), ..SceneSpec::default() }
    }

    /// Reads and parses a scene file; the mesh path is resolved against its folder
    /// and must exist.
    pub fn load(path: &Path) -> Result<SceneSpec> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::Io { path: path.to_path_buf(), source: e })?;
        let base = path.parent().unwrap_or(Path::new("."));
        let spec = SceneSpec::parse(&text, base)?;
        let mesh = spec.mesh.as_deref().ok_or_else(|| Error::scene("mesh", "missing"))?;
        if !mesh.is_file() {
            return Err(Error::scene("mesh", format!("file not found: {}", mesh.display())));
        }
        Ok(spec)
    }

    /// Requires every block and key a mesh-free scene needs, and builds it (checked against
    /// [`limits::check_scene`]).
    pub fn into_complete(self) -> Result<Scene> {
        let field = self.field.ok_or_else(|| Error::scene("field", "missing"))?;
        let im = self.image.ok_or_else(|| Error::scene("image", "missing"))?;
        let c = self.camera.ok_or_else(|| Error::scene("camera", "missing"))?;
        if !self.has_transfer_function {
            return Err(Error::scene("transfer_function", "missing"));
        }
        let t = self.transfer_function;
        let range = t.range.ok_or_else(|| Error::scene("transfer_function.range", "missing"))?;
        let rgb = match (t.rgb_points, t.colormap) {
            (Some(p), _) => p,
            (None, Some(c)) => presets::scale_points(&c.points, range),
            (None, None) => return Err(Error::scene("transfer_function.rgb_points", "missing (or give colormap)")),
        };
        let opacity = t.opacity_points.ok_or_else(|| Error::scene("transfer_function.opacity_points", "missing"))?;
        let ud = t.unit_distance.ok_or_else(|| {
            Error::scene(
                "transfer_function.unit_distance",
                "missing (`pbvr render` takes the mesh's approximate cell length; docs/scene.md)",
            )
        })?;
        let camera = Camera::new(c.position, c.focal_point, c.view_up, c.projection, im.width, im.height)?;
        let mut transfer_function = TransferFunction::new(range, rgb, opacity, ud)?;
        transfer_function.opacity_range = t.opacity_range;
        let scene = Scene {
            mesh: self.mesh,
            field,
            camera,
            background: im.background,
            transfer_function,
            pbvr: self.pbvr,
            derived_fields: self.derived_fields,
            color_field: self.color_field,
            opacity_field: self.opacity_field,
            shading: self.shading,
        };
        limits::check_scene(&scene)?;
        Ok(scene)
    }

    /// Parses scene JSON, every block optional (`mesh` too: left out for a mesh given in
    /// memory); a relative mesh path is joined to `base` (not checked here). Given keys are
    /// checked strictly.
    pub fn parse(text: &str, base: &Path) -> Result<SceneSpec> {
        let root: Value =
            serde_json::from_str(text).map_err(|e| Error::scene("(file)", format!("not valid JSON: {e}")))?;
        let r = obj(&root, "(root)")?;
        check_keys(
            r,
            "",
            &[
                "mesh",
                "field",
                "color_field",
                "opacity_field",
                "camera",
                "image",
                "transfer_function",
                "colormap",
                "pbvr",
                "derived_fields",
                "shading",
            ],
        )?;
        let shading = match r.get("shading") {
            None => shading::Shading::default(),
            Some(v) => shading::Shading::parse(v)?,
        };
        let derived_fields = match r.get("derived_fields") {
            None => Vec::new(),
            Some(v) => {
                let m = obj(v, "derived_fields")?;
                let mut out = Vec::new();
                for (name, e) in m {
                    let text = match e {
                        Value::String(t) => t.clone(),
                        Value::Number(n) => n.to_string(),
                        _ => {
                            let m = format!("must be an expression (a string) or a number, got {e}");
                            return Err(crate::derive::derived_err(name, m));
                        }
                    };
                    if name.trim().is_empty() {
                        return Err(Error::scene("derived_fields", "a derived field needs a name"));
                    }
                    // Syntax is checked now, so a bad expression is named before any load.
                    crate::derive::parse(&text).map_err(|p| {
                        crate::derive::derived_err(name, format!("at character {}: {}", p.at, p.message))
                    })?;
                    out.push((name.clone(), text));
                }
                out
            }
        };
        let mesh = match r.get("mesh") {
            Some(m) => Some(m.as_str().ok_or_else(|| Error::scene("mesh", "must be a string"))?),
            None => None,
        };
        let name_key = |k: &str| -> Result<Option<String>> {
            match r.get(k) {
                None => Ok(None),
                Some(v) => {
                    let f = v.as_str().ok_or_else(|| Error::scene(k, "must be a string"))?;
                    if f.is_empty() {
                        return Err(Error::scene(k, "must not be empty"));
                    }
                    Ok(Some(f.to_string()))
                }
            }
        };
        let field = name_key("field")?;
        let color_field = name_key("color_field")?;
        let opacity_field = name_key("opacity_field")?;

        let image = match r.get("image") {
            None => None,
            Some(v) => {
                let im = obj(v, "image")?;
                check_keys(im, "image", &["width", "height", "background"])?;
                let side = limits::MAX_IMAGE_SIDE as u64;
                let width = uint(get(im, "image", "width")?, "image.width", 1, side)? as u32;
                let height = uint(get(im, "image", "height")?, "image.height", 1, side)? as u32;
                let background = match im.get("background") {
                    Some(v) => {
                        let b = vec3(v, "image.background")?;
                        if b.iter().any(|c| !(0.0..=1.0).contains(c)) {
                            return Err(Error::scene("image.background", "components must be in 0..1"));
                        }
                        b
                    }
                    None => [0.0; 3],
                };
                Some(ImageSpec { width, height, background })
            }
        };

        let camera = match r.get("camera") {
            None => None,
            Some(v) => {
                let c = obj(v, "camera")?;
                check_keys(c, "camera", &["position", "focal_point", "view_up", "view_angle", "parallel_scale"])?;
                let position = vec3(get(c, "camera", "position")?, "camera.position")?;
                let focal = vec3(get(c, "camera", "focal_point")?, "camera.focal_point")?;
                let up = match c.get("view_up") {
                    Some(v) => vec3(v, "camera.view_up")?,
                    None => [0.0, 1.0, 0.0],
                };
                let projection = match (c.get("view_angle"), c.get("parallel_scale")) {
                    (Some(_), Some(_)) => {
                        return Err(Error::scene(
                            "camera.parallel_scale",
                            "give either view_angle or parallel_scale, not both",
                        ))
                    }
                    (None, Some(v)) => Projection::Orthographic { parallel_scale: num(v, "camera.parallel_scale")? },
                    (Some(v), None) => Projection::Perspective { view_angle: num(v, "camera.view_angle")? },
                    (None, None) => Projection::Perspective { view_angle: 30.0 },
                };
                // Validate now (size-independent checks), so a bad camera is named before any load.
                Camera::new(DVec3::from(position), DVec3::from(focal), DVec3::from(up), projection, 1, 1)?;
                Some(CameraSpec {
                    position: DVec3::from(position),
                    focal_point: DVec3::from(focal),
                    view_up: DVec3::from(up),
                    projection,
                })
            }
        };

        let mut tf = TfSpec::default();
        let has_tf = r.get("transfer_function").is_some();
        let empty = Map::new();
        let t = match r.get("transfer_function") {
            Some(v) => obj(v, "transfer_function")?,
            None => &empty,
        };
        check_keys(
            t,
            "transfer_function",
            &["range", "opacity_range", "rgb_points", "opacity_points", "unit_distance", "colormap"],
        )?;
        if let Some(v) = t.get("range") {
            let range = nums(v, "transfer_function.range")?;
            let range: [f64; 2] = <[f64; 2]>::try_from(range.as_slice())
                .map_err(|_| Error::scene("transfer_function.range", "needs [min, max]"))?;
            if range[0] >= range[1] {
                return Err(Error::scene("transfer_function.range", format!("min must be < max, got {range:?}")));
            }
            tf.range = Some(range);
        }
        if let Some(v) = t.get("opacity_range") {
            let k = "transfer_function.opacity_range";
            let r = nums(v, k)?;
            let r: [f64; 2] = <[f64; 2]>::try_from(r.as_slice()).map_err(|_| Error::scene(k, "needs [min, max]"))?;
            if r[0] >= r[1] {
                return Err(Error::scene(k, format!("min must be < max, got {r:?}")));
            }
            tf.opacity_range = Some(r);
        }
        let (colormap, cm_key) = match (t.get("colormap"), r.get("colormap")) {
            (Some(v), _) => (Some(v), "transfer_function.colormap"),
            (None, Some(v)) => (Some(v), "colormap"),
            (None, None) => (None, "colormap"),
        };
        match (t.get("rgb_points"), colormap) {
            (Some(v), None) => {
                let k = "transfer_function.rgb_points";
                let a = nums(v, k)?;
                if a.is_empty() || a.len() % 4 != 0 {
                    return Err(Error::scene(k, "needs groups of 4 numbers: x, r, g, b"));
                }
                tf.rgb_points = Some(a.chunks_exact(4).map(|q| (q[0], [q[1], q[2], q[3]])).collect());
            }
            (None, Some(v)) => tf.colormap = Some(presets::resolve_colormap(v, base, cm_key)?),
            (Some(_), Some(_)) => return Err(Error::scene("colormap", "give either rgb_points or colormap, not both")),
            (None, None) => {}
        }
        if let Some(v) = t.get("opacity_points") {
            let k = "transfer_function.opacity_points";
            let a = nums(v, k)?;
            if a.is_empty() || a.len() % 2 != 0 {
                return Err(Error::scene(k, "needs pairs of numbers: x, a"));
            }
            tf.opacity_points = Some(a.chunks_exact(2).map(|q| (q[0], q[1])).collect());
        }
        if let Some(v) = t.get("unit_distance") {
            let ud = num(v, "transfer_function.unit_distance")?;
            if !(ud > 0.0) {
                return Err(Error::scene("transfer_function.unit_distance", format!("must be > 0, got {ud}")));
            }
            tf.unit_distance = Some(ud);
        }
        let mut pbvr = PbvrSettings::default();
        if let Some(v) = r.get("pbvr") {
            let p = obj(v, "pbvr")?;
            check_keys(
                p,
                "pbvr",
                &[
                    "particles",
                    "subpixel_level",
                    "seed",
                    "ensembles",
                    "layers",
                    "depth_enhancement",
                    "skip_threshold",
                    "mode",
                    "nonfinite_transparent",
                ],
            )?;
            if let Some(v) = p.get("particles") {
                pbvr.particles = Some(uint(v, "pbvr.particles", 1, limits::MAX_PARTICLES)?);
            }
            if let Some(v) = p.get("subpixel_level") {
                pbvr.subpixel_level = uint(v, "pbvr.subpixel_level", 1, limits::MAX_SUBPIXEL_LEVEL as u64)? as u32;
            }
            if let Some(v) = p.get("seed") {
                pbvr.seed = uint(v, "pbvr.seed", 0, u32::MAX as u64)? as u32;
            }
            if let Some(v) = p.get("ensembles") {
                pbvr.ensembles = uint(v, "pbvr.ensembles", 1, limits::MAX_ENSEMBLES as u64)? as u32;
            }
            if let Some(v) = p.get("layers") {
                pbvr.layers = uint(v, "pbvr.layers", 1, limits::MAX_LAYERS as u64)? as u32;
            }
            if let Some(v) = p.get("depth_enhancement") {
                pbvr.depth_enhancement = boolean(v, "pbvr.depth_enhancement")?;
            }
            if let Some(v) = p.get("nonfinite_transparent") {
                pbvr.nonfinite_transparent = boolean(v, "pbvr.nonfinite_transparent")?;
            }
            if let Some(v) = p.get("skip_threshold") {
                let x = num(v, "pbvr.skip_threshold")?;
                if !(0.0..=1.0).contains(&x) {
                    return Err(Error::scene("pbvr.skip_threshold", "must be in 0..1"));
                }
                pbvr.skip_threshold = x;
            }
            if let Some(v) = p.get("mode") {
                pbvr.mode = Some(match v.as_str() {
                    Some("paper") => Mode::Paper,
                    Some("physical") => Mode::Physical,
                    _ => return Err(Error::scene("pbvr.mode", format!("must be \"paper\" or \"physical\", got {v}"))),
                });
            }
        }
        Ok(SceneSpec {
            mesh: mesh.map(|m| base.join(m)),
            field,
            camera,
            image,
            transfer_function: tf,
            has_transfer_function: has_tf,
            pbvr,
            derived_fields,
            color_field,
            opacity_field,
            shading,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"{"mesh": "m.vtu", "field": "f",
      "camera": {"position": [0,0,5], "focal_point": [0,0,0], "view_up": [0,1,0], "view_angle": 30},
      "image": {"width": 64, "height": 48},
      "transfer_function": {"range": [0, 1], "rgb_points": [0, 0,0,1, 1, 1,0,0],
         "opacity_points": [0, 0, 1, 0.5], "unit_distance": 0.1},
      "pbvr": {"particles": 1000, "subpixel_level": 2}}"#;

    #[test]
    fn parses_and_defaults() {
        let s = Scene::parse(GOOD, Path::new("/d")).unwrap();
        assert_eq!(s.mesh.as_deref(), Some(Path::new("/d/m.vtu")));
        assert_eq!(s.pbvr.subpixel_level, 2);
        assert_eq!(s.pbvr.effective_mode(), Mode::Paper);
        assert_eq!(s.pbvr.seed, 1);
    }

    #[test]
    fn errors_name_the_key() {
        let cases = [
            (GOOD.replace("\"view_up\"", "\"viewup\""), "camera.viewup"),
            (GOOD.replace("\"range\": [0, 1]", "\"range\": [1, 1]"), "transfer_function.range"),
            (GOOD.replace("\"width\": 64", "\"width\": -3"), "image.width"),
            (GOOD.replace("\"subpixel_level\": 2", "\"subpixel_level\": 2, \"bogus\": 1"), "pbvr.bogus"),
            (GOOD.replace("\"field\": \"f\",", ""), "field"),
        ];
        for (text, key) in cases {
            let e = Scene::parse(&text, Path::new(".")).unwrap_err().to_string();
            assert!(e.contains(&format!("'{key}'")), "{key}: {e}");
        }
    }
}

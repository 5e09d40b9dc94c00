//! The defaults a scene takes from its mesh, as ParaView would show a freshly
//! loaded data set (docs/scene.md): the first point field, a camera framing
//! the bounds (ParaView's "reset camera"), ParaView's default colour map and
//! opacity ramp over the field's range, and its default scalar opacity unit
//! distance (the "approximate cell length"). Every block or key a scene leaves
//! out is filled here, and each default taken is reported by name.

use super::camera::{Camera, Projection};
use super::tf::TransferFunction;
use super::{presets, ImageSpec, Scene, SceneSpec};
use crate::error::{Error, Result};
use crate::mesh::{Aabb, Location, Mesh};
use glam::DVec3;

/// Image size used when a scene has no `image` block and no `--size` is given.
pub const DEFAULT_SIZE: (u32, u32) = (800, 600);

/// View angle of the default camera (ParaView's, degrees).
pub const DEFAULT_VIEW_ANGLE: f64 = 30.0;

/// ParaView's default scalar opacity unit distance: the bounding-box diagonal
/// divided by the cube root of the number of cells (vtkSMBoundsDomain,
/// APPROXIMATE_CELL_LENGTH); the diagonal itself when there are no cells.
pub fn approximate_cell_length(bounds: &Aabb, cells: usize) -> f64 {
    let d = bounds.diagonal();
    let n = (cells as f64).cbrt();
    if n > 0.0 && n.is_finite() {
        d / n
    } else {
        d
    }
}

/// ParaView's "reset camera" (vtkRenderer::ResetCamera) for a view looking down
/// −z with +y up: the focal point at the centre of `bounds`, and the eye back
/// along +z far enough that the bounding sphere (radius half the diagonal) fills
/// the view angle (the horizontal one when the image is taller than wide).
pub fn reset_camera(bounds: &Aabb, view_angle: f64, width: u32, height: u32) -> Result<Camera> {
    frame_bounds(bounds, view_angle, DVec3::Z, DVec3::Y, width, height)
}

/// [`reset_camera`] from any direction: the eye on the ray from the centre of `bounds`
/// along `towards_eye` (need not be unit), `view_up` as given; the bounding sphere fills the
/// view angle (the horizontal one when the image is taller than wide). The viewer's reset and
/// axis views use it.
pub fn frame_bounds(
    bounds: &Aabb,
    view_angle: f64,
    towards_eye: DVec3,
    view_up: DVec3,
    width: u32,
    height: u32,
) -> Result<Camera> {
    let c = DVec3::from(bounds.center());
    let mut r = 0.5 * bounds.diagonal();
    if !(r > 0.0) {
        r = 0.5; // VTK: a zero-size box counts as radius 0.5
    }
    let aspect = width as f64 / height as f64;
    let mut angle = view_angle.to_radians();
    if aspect < 1.0 {
        angle = 2.0 * ((0.5 * angle).tan() * aspect).atan();
    }
    let distance = r / (0.5 * angle).sin();
    let dir = towards_eye
        .try_normalize()
        .ok_or_else(|| Error::scene("camera", "the direction towards the eye must not be zero"))?;
    Camera::new(c + dir * distance, c, view_up, Projection::Perspective { view_angle }, width, height)
}

/// The field a scene without `field` draws: the first point field, else the
/// first cell field; a vector's magnitude (`NAME_magnitude`), as ParaView colours by.
pub fn default_field(mesh: &Mesh) -> Option<String> {
    let f = mesh.fields.iter().find(|f| f.location == Location::Point).or_else(|| mesh.fields.first())?;
    Some(if f.components > 1 { format!("{}_magnitude", f.name) } else { f.name.clone() })
}

impl SceneSpec {
    /// Completes the scene from `mesh` (whose file held `cells_in_file` cells):
    /// every missing block or key takes its default (docs/scene.md). `size`
    /// (`--size`) stands in for a missing `image` block, or overrides its size.
    /// Returns the scene and a list of the defaults taken, in words; refused when the scene
    /// asks more than [`crate::limits::check_scene`] allows.
    pub fn complete(
        &self,
        mesh: &Mesh,
        cells_in_file: usize,
        size: Option<(u32, u32)>,
    ) -> Result<(Scene, Vec<String>)> {
        let mut taken = Vec::new();
        let field = match &self.field {
            Some(f) => f.clone(),
            None => {
                let f = default_field(mesh)
                    .ok_or_else(|| Error::scene("field", "missing, and the mesh has no fields to default to"))?;
                taken.push(format!("field '{f}' (first point field)"));
                f
            }
        };
        for (name, text) in &self.derived_fields {
            if !mesh.fields.iter().any(|f| &f.name == name && f.expression.as_deref() == Some(text.as_str())) {
                return Err(Error::Internal(format!(
                    "derived field '{name}' was not added to the mesh before the scene was completed \
                     (pbvr_core::derive::apply)"
                )));
            }
        }
        // The colour field gives `range`; the opacity field the opacity points' default range.
        let color_name = self.color_field.clone().unwrap_or_else(|| field.clone());
        let opacity_name = self.opacity_field.clone().unwrap_or_else(|| field.clone());
        // Each field looked up once (a vector's magnitude is made by the lookup), under the key
        // that names it.
        let fm = mesh.field(&field).map_err(|e| Error::scene("field", e.to_string()))?;
        let pick = |given: &Option<String>, key: &str| -> Result<std::borrow::Cow<'_, crate::mesh::Field>> {
            match given {
                Some(n) if *n != field => mesh.field(n).map_err(|e| Error::scene(key, e.to_string())),
                _ => Ok(std::borrow::Cow::Borrowed(&*fm)),
            }
        };
        let fd = pick(&self.color_field, "color_field")?;
        let fo = pick(&self.opacity_field, "opacity_field")?;
        let separate = color_name != opacity_name;

        let image = match (self.image, size) {
            (Some(im), Some((w, h))) => ImageSpec { width: w, height: h, ..im },
            (Some(im), None) => im,
            (None, s) => {
                let (w, h) = s.unwrap_or(DEFAULT_SIZE);
                if s.is_none() {
                    taken.push(format!("image {w}x{h}"));
                }
                ImageSpec { width: w, height: h, background: [0.0; 3] }
            }
        };

        let camera = match self.camera {
            Some(c) => Camera::new(c.position, c.focal_point, c.view_up, c.projection, image.width, image.height)?,
            None => {
                taken.push("camera (ParaView's reset camera: looking down -z, +y up, 30° view angle)".to_string());
                reset_camera(&mesh.bounds, DEFAULT_VIEW_ANGLE, image.width, image.height)?
            }
        };

        let t = &self.transfer_function;
        let range = match t.range {
            Some(r) => r,
            None => {
                let r = widen(fd.min, fd.max).ok_or_else(|| {
                    Error::scene(
                        "transfer_function.range",
                        format!("missing, and field '{color_name}' has no finite values"),
                    )
                })?;
                taken.push(format!("range [{}, {}] (field range)", r[0], r[1]));
                r
            }
        };
        let rgb = match (&t.rgb_points, &t.colormap) {
            (Some(p), _) => p.clone(),
            (None, Some(c)) => presets::scale_points(&c.points, range),
            (None, None) => {
                let p = presets::lookup(presets::DEFAULT_PRESET)
                    .ok_or_else(|| Error::scene("colormap", "the default preset is missing from the bundle"))?;
                taken.push(format!("colormap '{}' (ParaView's default)", p.name));
                p.scaled_to(range)
            }
        };
        let opacity_range = match (t.opacity_range, separate) {
            (Some(r), _) => Some(r),
            (None, false) => None,
            (None, true) => {
                let r = widen(fo.min, fo.max).ok_or_else(|| {
                    Error::scene(
                        "transfer_function.opacity_range",
                        format!("missing, and opacity field '{opacity_name}' has no finite values"),
                    )
                })?;
                taken.push(format!("opacity_range [{}, {}] (opacity field range)", r[0], r[1]));
                Some(r)
            }
        };
        let opacity = match &t.opacity_points {
            Some(p) => p.clone(),
            None => {
                let [lo, hi] = opacity_range.unwrap_or(range);
                taken.push("opacity ramp 0 → 1 over the range (ParaView's default)".to_string());
                vec![(lo, 0.0), (hi, 1.0)]
            }
        };
        let unit_distance = match t.unit_distance {
            Some(u) => u,
            None => {
                let u = approximate_cell_length(&mesh.bounds, cells_in_file.max(1));
                taken.push(format!("unit_distance {u:.6} (approximate cell length)"));
                u
            }
        };
        let mut transfer_function = TransferFunction::new(range, rgb, opacity, unit_distance)?;
        transfer_function.opacity_range = opacity_range;
        let scene = Scene {
            mesh: self.mesh.clone(),
            field,
            camera,
            background: image.background,
            transfer_function,
            pbvr: self.pbvr.clone(),
            derived_fields: self.derived_fields.clone(),
            color_field: self.color_field.clone(),
            opacity_field: self.opacity_field.clone(),
            shading: self.shading,
        };
        // Every front end completes its scene here: the limits (buffer sizes included) are
        // checked before any buffer is made.
        crate::limits::check_scene(&scene)?;
        Ok((scene, taken))
    }
}

/// `[min, max]` as a valid range: a constant field gets a small interval around its value.
pub(crate) fn widen(min: f64, max: f64) -> Option<[f64; 2]> {
    if !(min.is_finite() && max.is_finite()) {
        return None;
    }
    if min < max {
        return Some([min, max]);
    }
    let d = if min == 0.0 { 1.0 } else { min.abs() * 1e-3 };
    Some([min - d, max + d])
}

/// The complete scene as JSON (the scene format, every key written), for
/// `--save-scene`; `mesh` is the path to write for the mesh.
pub fn to_json(scene: &Scene, mesh: &str) -> serde_json::Value {
    use serde_json::json;
    let c = &scene.camera;
    let mut cam = json!({
        "position": c.position.to_array(),
        "focal_point": c.focal_point.to_array(),
        "view_up": c.view_up.to_array(),
    });
    match c.projection {
        Projection::Perspective { view_angle } => cam["view_angle"] = json!(view_angle),
        Projection::Orthographic { parallel_scale } => cam["parallel_scale"] = json!(parallel_scale),
    }
    let t = &scene.transfer_function;
    let rgb: Vec<f64> = t.rgb_points.iter().flat_map(|(x, c)| [*x, c[0], c[1], c[2]]).collect();
    let op: Vec<f64> = t.opacity_points.iter().flat_map(|(x, a)| [*x, *a]).collect();
    let p = &scene.pbvr;
    let mut pbvr = json!({
        "subpixel_level": p.subpixel_level,
        "seed": p.seed,
        "ensembles": p.ensembles,
        "layers": p.layers,
        "depth_enhancement": p.depth_enhancement,
        "skip_threshold": p.skip_threshold,
        "mode": p.effective_mode(),
        "nonfinite_transparent": p.nonfinite_transparent,
    });
    if let Some(n) = p.particles {
        pbvr["particles"] = json!(n);
    }
    let mut v = json!({
        "mesh": mesh,
        "field": scene.field,
        "camera": cam,
        "image": { "width": c.width, "height": c.height, "background": scene.background },
        "transfer_function": {
            "range": t.range,
            "rgb_points": rgb,
            "opacity_points": op,
            "unit_distance": t.unit_distance,
        },
        "pbvr": pbvr,
    });
    if let Some(r) = t.opacity_range {
        v["transfer_function"]["opacity_range"] = json!(r);
    }
    for (k, f) in [("color_field", &scene.color_field), ("opacity_field", &scene.opacity_field)] {
        if let Some(f) = f {
            v[k] = json!(f);
        }
    }
    if scene.shading.enabled {
        v["shading"] = scene.shading.to_json();
    }
    if !scene.derived_fields.is_empty() {
        let derived: serde_json::Map<String, serde_json::Value> =
            scene.derived_fields.iter().map(|(n, e)| (n.clone(), json!(e))).collect();
        v["derived_fields"] = serde_json::Value::Object(derived);
    }
    v
}

/// [`to_json`] as text in the scene format's key order, one block per line.
pub fn to_json_text(scene: &Scene, mesh: &str) -> String {
    let v = to_json(scene, mesh);
    let keys = [
        "mesh",
        "field",
        "color_field",
        "opacity_field",
        "derived_fields",
        "camera",
        "image",
        "transfer_function",
        "shading",
        "pbvr",
    ];
    let lines: Vec<String> =
        keys.iter().filter(|k| v.get(**k).is_some()).map(|k| format!("  \"{k}\": {}", v[*k])).collect();
    format!("{{\n{}\n}}\n", lines.join(",\n"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Field;
    use std::path::Path;

    /// The box [0,2]x[0,1]x[0,1] as 6 Kuhn tetrahedra, with a cell field, a vector
    /// v = (x, 0, 0) and f = x + 2y + 3z.
    fn cube() -> Mesh {
        let pts: Vec<[f32; 3]> =
            (0..8).map(|i| [2.0 * (i & 1) as f32, ((i >> 1) & 1) as f32, (i >> 2) as f32]).collect();
        let p64 = |i: u32| pts[i as usize].map(|c| c as f64);
        let tets: Vec<[u32; 4]> = [[0, 1, 3, 7], [0, 1, 5, 7], [0, 2, 3, 7], [0, 2, 6, 7], [0, 4, 5, 7], [0, 4, 6, 7]]
            .into_iter()
            .map(|t: [u32; 4]| {
                if crate::mesh::signed_volume(p64(t[0]), p64(t[1]), p64(t[2]), p64(t[3])) > 0.0 {
                    t
                } else {
                    [t[0], t[2], t[1], t[3]]
                }
            })
            .collect();
        let f: Vec<f64> = pts.iter().map(|p| (p[0] + 2.0 * p[1] + 3.0 * p[2]) as f64).collect();
        let v: Vec<f64> = pts.iter().flat_map(|p| [p[0] as f64, 0.0, 0.0]).collect();
        let fields = vec![
            Field::from_f64("c", Location::Cell, 1, &[1.0; 6]),
            Field::from_f64("v", Location::Point, 3, &v),
            Field::from_f64("f", Location::Point, 1, &f),
        ];
        Mesh::new(pts, tets, fields).unwrap()
    }

    #[test]
    fn cell_length_is_diagonal_over_cube_root_of_cells() {
        let b = Aabb { min: [0.0; 3], max: [2.0, 3.0, 6.0] }; // diagonal 7
        assert!((approximate_cell_length(&b, 343) - 1.0).abs() < 1e-12);
        assert!((approximate_cell_length(&b, 0) - 7.0).abs() < 1e-12);
    }

    #[test]
    fn reset_camera_puts_the_bounding_sphere_at_the_view_edge() {
        let b = Aabb { min: [-1.0, -2.0, 0.0], max: [3.0, 2.0, 2.0] };
        for (w, h) in [(800, 600), (300, 600)] {
            let c = reset_camera(&b, 30.0, w, h).unwrap();
            assert_eq!(c.focal_point, DVec3::new(1.0, 0.0, 1.0));
            let r = 0.5 * b.diagonal();
            let d = (c.position - c.focal_point).length();
            assert!((c.position - c.focal_point).normalize().dot(DVec3::Z) > 1.0 - 1e-12);
            // The sphere's tangent cone from the eye has half-angle asin(r / d): equal to
            // half the vertical angle when w ≥ h, to half the horizontal one otherwise.
            let half_v = 15f64.to_radians();
            let half = if w >= h { half_v } else { (half_v.tan() * w as f64 / h as f64).atan() };
            assert!(((r / d).asin() - half).abs() < 1e-12, "{w}x{h}");
        }
    }

    #[test]
    fn bare_mesh_takes_every_default_and_names_them() {
        let m = cube();
        let spec = SceneSpec::bare(Path::new("m.vtu"));
        let (s, taken) = spec.complete(&m, 6, None).unwrap();
        // The first point field is the vector v: its magnitude, |x| on [0, 2].
        assert_eq!(s.field, "v_magnitude");
        assert_eq!(s.transfer_function.range, [0.0, 2.0]);
        assert_eq!(s.transfer_function.opacity_points, vec![(0.0, 0.0), (2.0, 1.0)]);
        let ud = 6f64.sqrt() / 6f64.cbrt();
        assert!((s.transfer_function.unit_distance - ud).abs() < 1e-12);
        assert_eq!((s.camera.width, s.camera.height), DEFAULT_SIZE);
        assert_eq!(taken.len(), 7, "{taken:?}");
        assert!(taken.iter().any(|t| t.contains("unit_distance")));
        // --size stands in for the image block.
        let (s, _) = spec.complete(&m, 6, Some((64, 32))).unwrap();
        assert_eq!((s.camera.width, s.camera.height), (64, 32));
    }

    #[test]
    fn a_scene_keeps_what_it_gives_and_round_trips_through_save() {
        let m = cube();
        let text = r#"{"mesh": "m.vtu", "field": "f", "transfer_function": {"range": [1, 5], "colormap": "turbo"}}"#;
        let spec = SceneSpec::parse(text, Path::new("/d")).unwrap();
        let (s, taken) = spec.complete(&m, 6, None).unwrap();
        assert_eq!(s.transfer_function.range, [1.0, 5.0]);
        assert!(!taken.iter().any(|t| t.starts_with("range") || t.starts_with("colormap")), "{taken:?}");
        assert!(taken.iter().any(|t| t.starts_with("unit_distance")), "{taken:?}");
        let saved = to_json_text(&s, "m.vtu");
        assert_eq!(saved.lines().count(), 8, "{saved}");
        let again = Scene::parse(&saved, Path::new("/d")).unwrap();
        // serde_json parses floats to within an ulp or so, not always bit-exactly.
        let (a, b) = (&again.transfer_function, &s.transfer_function);
        let near = |x: f64, y: f64| (x - y).abs() <= 1e-12 * x.abs().max(1.0);
        assert_eq!(a.rgb_points.len(), b.rgb_points.len());
        assert!(a
            .rgb_points
            .iter()
            .zip(&b.rgb_points)
            .all(|(p, q)| near(p.0, q.0) && (0..3).all(|k| near(p.1[k], q.1[k]))));
        assert!(near(a.unit_distance, b.unit_distance) && a.opacity_points == b.opacity_points && a.range == b.range);
        assert!((again.camera.position - s.camera.position).length() < 1e-12);
        assert_eq!((again.camera.width, again.camera.height), (s.camera.width, s.camera.height));
        // The saved scene states the mode in effect.
        assert_eq!(again.pbvr.mode, Some(s.pbvr.effective_mode()));
        assert_eq!(super::super::PbvrSettings { mode: None, ..again.pbvr.clone() }, s.pbvr);
        // A complete scene takes no defaults.
        let (_, none) = SceneSpec::parse(&saved, Path::new("/d")).unwrap().complete(&m, 6, None).unwrap();
        assert!(none.is_empty(), "{none:?}");
    }
}

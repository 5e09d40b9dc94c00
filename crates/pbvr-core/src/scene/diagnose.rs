//! Why a picture came out empty: after a render, counts the pixels that differ
//! from the background and, when (nearly) none do, names the causes it can
//! prove from the scene and the mesh — the mesh behind the camera, the camera
//! inside the bounds, every cell off-screen or clipped by the near plane, the
//! transfer function transparent over the field's range — as warnings for stderr.

use super::Scene;
use crate::mesh::Mesh;
use crate::picture::Picture;
use glam::DVec3;

/// A picture counts as nearly empty when fewer than this fraction of its pixels
/// differ from the background.
pub const NEARLY_EMPTY: f64 = 1e-3;

/// Pixels that differ from the background by more than 1.5/255 in a channel.
pub fn pixels_drawn(pic: &Picture, background: [f64; 3]) -> usize {
    let tol = 1.5 / 255.0;
    pic.pixels.iter().filter(|p| (0..3).any(|k| (p[k] as f64 - background[k]).abs() > tol)).count()
}

/// Cell counts of a render (particle renderer) that help name a cause.
#[derive(Clone, Copy, Debug, Default)]
pub struct CellCounts {
    /// Tetrahedra in the mesh.
    pub total: u64,
    /// Cells culled off-screen or before the near plane.
    pub culled: u64,
    /// Cells crossing the near plane.
    pub near_clipped: u64,
}

/// Warnings for an empty or nearly empty picture (none when it shows something):
/// the first says how empty, the others name each cause found. `field_range` is
/// the finite range of the drawn field.
pub fn empty_picture(
    mesh: &Mesh,
    scene: &Scene,
    field_range: [f64; 2],
    pic: &Picture,
    cells: Option<CellCounts>,
) -> Vec<String> {
    let total = pic.pixels.len().max(1);
    let drawn = pixels_drawn(pic, scene.background);
    if drawn as f64 >= NEARLY_EMPTY * total as f64 && drawn > 0 {
        return Vec::new();
    }
    let mut w = vec![if drawn == 0 {
        format!("the picture is empty: all {total} pixels are background")
    } else {
        format!("the picture is nearly empty: {drawn} of {total} pixels differ from the background")
    }];
    w.extend(causes(mesh, scene, field_range, cells));
    if w.len() == 1 {
        let t = &scene.transfer_function;
        w.push(format!(
            "no single cause found: the largest opacity over the field's range is {:.3} per unit_distance {}; \
             the mesh is {:.4} across (a smaller unit_distance or higher opacity_points make it denser)",
            t.max_opacity_in(field_range[0], field_range[1]),
            t.unit_distance,
            mesh.bounds.diagonal()
        ));
    }
    w
}

/// Every cause of an empty picture that the scene and mesh prove, in words.
pub fn causes(mesh: &Mesh, scene: &Scene, field_range: [f64; 2], cells: Option<CellCounts>) -> Vec<String> {
    let mut out = Vec::new();
    let cam = &scene.camera;
    let corners = mesh.bounds.corners().map(|c| cam.to_view(DVec3::from(c)));
    let perspective = cam.tan_half_angle().is_some();
    let inside = (0..3).all(|k| {
        let p = cam.position.to_array()[k];
        p >= mesh.bounds.min[k] && p <= mesh.bounds.max[k]
    });
    if perspective && corners.iter().all(|v| v.z <= 0.0) {
        out.push(format!(
            "the mesh is behind the camera: camera.focal_point {:?} lies away from the mesh (bounds centre {:?})",
            cam.focal_point.to_array(),
            mesh.bounds.center()
        ));
    } else if inside {
        out.push(format!(
            "the camera is inside the mesh's bounding box (camera.position {:?})",
            cam.position.to_array()
        ));
    }
    let all_culled = cells.is_some_and(|c| c.total > 0 && c.culled >= c.total);
    let offscreen_geometry = corners.iter().all(|v| v.z > 0.0) && {
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for c in mesh.bounds.corners() {
            if let Some((x, y, _)) = cam.project(DVec3::from(c)) {
                lo = [lo[0].min(x), lo[1].min(y)];
                hi = [hi[0].max(x), hi[1].max(y)];
            }
        }
        hi[0] < 0.0 || hi[1] < 0.0 || lo[0] > cam.width as f64 || lo[1] > cam.height as f64
    };
    if (all_culled || offscreen_geometry) && !out.iter().any(|o| o.contains("behind")) {
        out.push("every cell is off-screen: the camera looks past the mesh".to_string());
    }
    if let Some(c) = cells {
        if c.total > 0 && c.near_clipped > 0 && c.near_clipped + c.culled >= c.total {
            out.push(format!("every visible cell ({}) is clipped by the near plane", c.near_clipped));
        }
    }
    let t = &scene.transfer_function;
    if t.max_opacity_in(field_range[0], field_range[1]) < 1e-6 {
        let (a, b) = (t.opacity_points[0].0, t.opacity_points[t.opacity_points.len() - 1].0);
        out.push(format!(
            "the transfer function is transparent over field '{}''s range [{}, {}] (opacity_points span [{a}, {b}])",
            scene.opacity_field(),
            field_range[0],
            field_range[1]
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::generate::Block;
    use crate::scene::SceneSpec;
    use std::path::Path;

    fn scene(mesh: &Mesh, camera: &str, opacity: &str) -> Scene {
        let text = format!(
            r#"{{"mesh": "m.vtu", "field": "linear", "image": {{"width": 40, "height": 30}}, {camera}
               "transfer_function": {{"opacity_points": {opacity}}}}}"#
        );
        SceneSpec::parse(&text, Path::new(".")).unwrap().complete(mesh, 6, None).unwrap().0
    }

    #[test]
    fn causes_are_named_from_geometry_counts_and_opacity() {
        // The block [-1, 1]^3, f = x + 2y + 3z in [-6, 6].
        let m = Block::with_cells(48).unwrap().build(&["linear"]).unwrap();
        let r = [-6.0, 6.0];
        let behind = scene(&m, r#""camera": {"position": [0, 0, 5], "focal_point": [0, 0, 9]},"#, "[-6, 0.5]");
        let c = causes(&m, &behind, r, None);
        assert!(c.len() == 1 && c[0].contains("behind"), "{c:?}");
        let inside = scene(&m, r#""camera": {"position": [0, 0, 0.5], "focal_point": [0, 0, -1]},"#, "[-6, 0.5]");
        let c = causes(&m, &inside, r, Some(CellCounts { total: 100, culled: 40, near_clipped: 60 }));
        assert!(c.iter().any(|s| s.contains("inside")) && c.iter().any(|s| s.contains("near plane")), "{c:?}");
        let past = scene(&m, r#""camera": {"position": [30, 0, 5], "focal_point": [30, 0, 0]},"#, "[-6, 0.5]");
        let c = causes(&m, &past, r, None);
        assert!(c.len() == 1 && c[0].contains("off-screen"), "{c:?}");
        // Opacity only above the data's range: transparent over it; a good scene has no cause.
        let clear = scene(&m, "", "[7, 0, 9, 1]");
        let c = causes(&m, &clear, r, None);
        assert!(c.len() == 1 && c[0].contains("transparent"), "{c:?}");
        let good = scene(&m, "", "[-6, 0.5]");
        assert!(causes(&m, &good, r, Some(CellCounts { total: 10, culled: 0, near_clipped: 0 })).is_empty());
    }

    #[test]
    fn only_an_empty_or_nearly_empty_picture_is_warned_about() {
        let m = Block::with_cells(48).unwrap().build(&["linear"]).unwrap();
        let s = scene(&m, "", "[-6, 0.5]");
        let mut pic = Picture::filled(40, 30, [0.0; 3]);
        let w = empty_picture(&m, &s, [-6.0, 6.0], &pic, None);
        assert!(w[0].contains("empty: all 1200 pixels") && w.len() == 2, "{w:?}");
        pic.pixels[7] = [0.5, 0.0, 0.0];
        assert!(empty_picture(&m, &s, [-6.0, 6.0], &pic, None)[0].contains("nearly empty: 1 of 1200"));
        for p in pic.pixels.iter_mut().take(12) {
            *p = [0.5, 0.0, 0.0];
        }
        assert!(empty_picture(&m, &s, [-6.0, 6.0], &pic, None).is_empty());
    }
}

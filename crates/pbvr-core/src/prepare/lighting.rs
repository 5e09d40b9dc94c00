//! A shaded frame's lighting (docs/rendering.md, "Shading"): the opacity
//! field's gradients and the normal rule the particles carry
//! (`pbvr_kernels::shade::Normals`), and in world space the direction towards
//! the light and, per subpixel, towards the eye — what the resolve lights
//! each subpixel's particle with. The ray caster uses the same light and its
//! own rays.

use super::gradient::Gradients;
use crate::scene::camera::{Camera, Projection};
use crate::scene::shading::Shading;
use glam::DVec3;
use pbvr_kernels::lut::Table;
use pbvr_kernels::shade::{Lighting, Normals};

/// The direction towards the eye from what subpixel (X, Y) shows: −(d₀ + (X + ½)·d_x + (Y + ½)·d_y)
/// normalised, the reverse of the camera's ray through the subpixel's centre (for an
/// orthographic camera d_x = d_y = 0 and d₀ is the view direction).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Eye {
    /// The ray direction at subpixel coordinates (−½, −½).
    pub d0: [f32; 3],
    /// Its change per subpixel to the right.
    pub dx: [f32; 3],
    /// Its change per subpixel down.
    pub dy: [f32; 3],
}

impl Eye {
    /// The eye of `camera` at subpixel level `level`.
    pub fn of(camera: &Camera, level: u32) -> Eye {
        let f = camera.frame();
        let v = |d: DVec3| d.to_array().map(|c| c as f32);
        match camera.projection {
            Projection::Orthographic { .. } => Eye { d0: v(f.forward), dx: [0.0; 3], dy: [0.0; 3] },
            Projection::Perspective { .. } => {
                let th = camera.tan_half_angle().unwrap_or(1.0);
                let (w, h, l) = (camera.width as f64, camera.height as f64, level as f64);
                let a = camera.aspect();
                // Camera::ray at pixel (px, py) = ((X + ½)/l, (Y + ½)/l).
                let d0 = f.forward - f.right * (th * a) + f.up * th;
                let dx = f.right * (2.0 * th * a / (w * l));
                let dy = -f.up * (2.0 * th / (h * l));
                Eye { d0: v(d0), dx: v(dx), dy: v(dy) }
            }
        }
    }

    /// The unit direction towards the eye from subpixel (x, y).
    #[inline(always)]
    pub fn towards(&self, x: u32, y: u32) -> [f32; 3] {
        let (fx, fy) = (x as f32 + 0.5, y as f32 + 0.5);
        let d: [f32; 3] = std::array::from_fn(|k| self.d0[k] + fx * self.dx[k] + fy * self.dy[k]);
        let r = -1.0 / (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        [d[0] * r, d[1] * r, d[2] * r]
    }
}

/// The light's world direction towards it: the eye-space direction from the light of
/// `shading` (x right, y up, z towards the viewer) turned by `camera`'s frame and reversed.
pub fn towards_light(shading: &Shading, camera: &Camera) -> DVec3 {
    let f = camera.frame();
    let d = shading.light_eye();
    // Eye space: x = right, y = up, z = −forward.
    let world = f.right * d[0] + f.up * d[1] - f.forward * d[2];
    -world.normalize()
}

/// What a shaded frame lights its particles with.
#[derive(Clone, Copy, Debug)]
pub struct FrameShading<'a> {
    /// The opacity field's gradients (smooth or flat, as the scene says).
    pub gradients: &'a Gradients,
    /// The normal rule the particles carry (colour table, gradient floor).
    pub normals: Normals,
    /// The coefficients.
    pub lighting: Lighting,
    /// World direction towards the light (unit).
    pub light: [f32; 3],
    /// Per subpixel, the direction towards the eye.
    pub eye: Eye,
}

impl<'a> FrameShading<'a> {
    /// The lighting of `shading` seen by `camera` at subpixel level `level`, with the colour
    /// table `colors` and gradients `gradients` whose floor is `g_min2`.
    pub fn new(
        shading: &Shading,
        camera: &Camera,
        level: u32,
        colors: Table,
        gradients: &'a Gradients,
        g_min2: f32,
    ) -> FrameShading<'a> {
        FrameShading {
            gradients,
            normals: Normals { table: colors, g_min2 },
            lighting: shading.lighting(),
            light: towards_light(shading, camera).to_array().map(|c| c as f32),
            eye: Eye::of(camera, level),
        }
    }

    /// What the particles carry depends on (gradients, colour table, floor), for records kept
    /// across frames: two frames with the same identity give their particles the same words.
    pub fn identity(&self) -> ((usize, usize, bool), [u32; 3]) {
        let t = self.normals.table;
        (self.gradients.identity(), [t.lo.to_bits(), t.scale.to_bits(), self.normals.g_min2.to_bits()])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::shading::Light;

    #[test]
    fn the_eye_is_the_reverse_of_the_cameras_ray() {
        for projection in
            [Projection::Perspective { view_angle: 35.0 }, Projection::Orthographic { parallel_scale: 2.0 }]
        {
            let c = Camera::new(
                DVec3::new(1.0, 2.0, 7.0),
                DVec3::new(0.5, -0.3, 0.2),
                DVec3::new(0.1, 1.0, 0.0),
                projection,
                40,
                30,
            )
            .unwrap();
            let l = 3;
            let eye = Eye::of(&c, l);
            for (x, y) in [(0, 0), (119, 89), (37, 61)] {
                let (_, d) = c.ray((x as f64 + 0.5) / l as f64, (y as f64 + 0.5) / l as f64);
                let v = eye.towards(x, y);
                for k in 0..3 {
                    assert!((v[k] as f64 + d[k]).abs() < 1e-6, "{projection:?} ({x}, {y}): {v:?} against {d:?}");
                }
            }
            // The headlight shines along the view: towards it is towards the eye.
            let head = towards_light(&Shading::on(), &c);
            assert!((head + c.frame().forward).length() < 1e-12);
            // A light from the right (pointing left) lies to the right.
            let right = Shading { light: Light::Direction([-1.0, 0.0, 0.0]), ..Shading::on() };
            assert!((towards_light(&right, &c) - c.frame().right).length() < 1e-12);
        }
    }
}

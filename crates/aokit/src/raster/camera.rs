//! A pinhole perspective camera.

use glam::Vec3;

/// A perspective camera looking from `eye` at `target`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub eye: Vec3,
    pub target: Vec3,
    pub up: Vec3,
    /// Vertical field of view in degrees.
    pub fov_y_deg: f32,
}

/// Direction a framed view looks from, towards the scene centre: front-right and above, so
/// that a model standing on a ground plane shows its contact shadows.
const FRAMING_DIRECTION: Vec3 = Vec3::new(0.55, 0.45, 1.0);

impl Camera {
    /// Frames the box `[lo, hi]` (y up) so its bounding sphere fits the narrower field of view.
    pub fn framing(lo: Vec3, hi: Vec3, aspect: f32, fov_y_deg: f32) -> Camera {
        Self::framing_up(lo, hi, aspect, fov_y_deg, Vec3::Y)
    }

    /// As [`Camera::framing`] with `up` (a unit axis) as the scene's up: the view comes from
    /// front-right and above *with respect to `up`*, and the image's up is `up`.
    pub fn framing_up(lo: Vec3, hi: Vec3, aspect: f32, fov_y_deg: f32, up: Vec3) -> Camera {
        let turn = glam::Quat::from_rotation_arc(Vec3::Y, up.normalize());
        let centre = (lo + hi) * 0.5;
        let radius = ((hi - lo).length() * 0.5).max(f32::MIN_POSITIVE);
        let half_y = (fov_y_deg.to_radians() * 0.5).tan();
        let half = half_y.min(half_y * aspect).atan();
        let distance = radius / half.sin() * 1.02;
        Camera {
            eye: centre + turn * FRAMING_DIRECTION.normalize() * distance,
            target: centre,
            up: up.normalize(),
            fov_y_deg,
        }
    }

    /// Checks the camera can form an image: finite, eye ≠ target, up not along the view.
    pub fn validate(&self) -> Result<(), String> {
        // The field of view first: a framed camera's eye is placed from it, so a bad one
        // shows up as an eye at infinity.
        if !(self.fov_y_deg > 0.0 && self.fov_y_deg < 180.0) {
            return Err(format!(
                "field of view {} is not in (0, 180) degrees",
                self.fov_y_deg
            ));
        }
        if !(self.eye.is_finite() && self.target.is_finite() && self.up.is_finite()) {
            return Err("camera vectors must be finite".into());
        }
        // Far beyond any mesh aokit reads (±1e9), and far below where the view direction's
        // squared length overflows f32 (which made "up parallel to the view" of an eye at 1e30).
        let limit = 1e12f32;
        if self.eye.abs().max_element() > limit || self.target.abs().max_element() > limit {
            return Err(format!(
                "camera eye and target must lie within ±{limit:e} scene units"
            ));
        }
        let f = self.target - self.eye;
        if f.length_squared() == 0.0 {
            return Err("camera eye and target coincide".into());
        }
        if f.normalize()
            .cross(self.up.normalize_or_zero())
            .length_squared()
            < 1e-12
        {
            return Err("camera up is parallel to the view direction".into());
        }
        Ok(())
    }

    /// The primary ray through the centre of pixel `(x, y)` of a `width × height` image
    /// (row 0 at the top): `(origin, unit direction)`.
    /// Per-pixel loops should build the [`View`](super::gbuffer::View) once and call its `ray`.
    pub fn ray(&self, x: u32, y: u32, width: u32, height: u32) -> (Vec3, Vec3) {
        super::gbuffer::View::new(self, width, height).ray(x, y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Framing with another up axis is the Y-up framing turned onto it: the eye as high above
    /// the target along `up`, the image's up along `up`.
    #[test]
    fn framing_follows_the_up_axis() {
        let (lo, hi) = (Vec3::new(-1.0, -0.5, 0.0), Vec3::new(1.0, 0.5, 2.0));
        let y = Camera::framing(lo, hi, 1.5, 40.0);
        assert_eq!(y, Camera::framing_up(lo, hi, 1.5, 40.0, Vec3::Y));
        for up in [Vec3::Z, Vec3::NEG_Z, Vec3::X] {
            let c = Camera::framing_up(lo, hi, 1.5, 40.0, up);
            assert_eq!(c.up, up);
            assert_eq!(c.target, y.target);
            let height = |cam: &Camera, u: Vec3| (cam.eye - cam.target).dot(u);
            assert!((height(&c, up) - height(&y, Vec3::Y)).abs() < 1e-4);
            assert!(((c.eye - c.target).length() - (y.eye - y.target).length()).abs() < 1e-4);
            c.validate().unwrap();
        }
    }
}

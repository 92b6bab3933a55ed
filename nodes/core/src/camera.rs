//! `Camera`: a resolved perspective camera with its image size, and the projection of SPEC 1.
//!
//! Camera space: `xc` right, `yc` up, `zc` the distance along the view axis (positive in front).
//! Pixels: with `k = (H/2) / tan(vfov/2)`, `px = W/2 + k xc/zc`, `py = H/2 - k yc/zc`,
//! origin at the top-left corner of the image, x right, y down.

use glam::{DVec2, DVec3};
use serde::{Deserialize, Serialize};

/// A perspective camera and the image it renders to.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// Eye position in world space.
    pub eye: DVec3,
    /// Unit view direction.
    pub forward: DVec3,
    /// Unit up direction, orthogonal to `forward`.
    pub up: DVec3,
    /// Vertical field of view in degrees.
    pub vfov_deg: f64,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
}

impl Camera {
    /// A camera at `eye` looking at `target`, with `up` as the approximate up direction.
    /// Returns `None` when `eye == target` or `up` is parallel to the view direction.
    pub fn look_at(eye: DVec3, target: DVec3, up: DVec3, vfov_deg: f64, width: u32, height: u32) -> Option<Self> {
        let forward = (target - eye).try_normalize()?;
        let right = forward.cross(up).try_normalize()?;
        let up = right.cross(forward);
        Some(Self { eye, forward, up, vfov_deg, width, height })
    }

    /// The unit right direction.
    pub fn right(&self) -> DVec3 {
        self.forward.cross(self.up)
    }

    /// The orthonormal view basis `(right, up, forward)`, `up` made perpendicular to the view
    /// direction; `None` for a camera that cannot see: a degenerate or non-finite direction, a
    /// non-finite eye, or a vertical field of view outside (0, 180) degrees.
    pub fn view_basis(&self) -> Option<(DVec3, DVec3, DVec3)> {
        let fov_ok = self.vfov_deg.is_finite() && self.vfov_deg > 0.0 && self.vfov_deg < 180.0;
        if !fov_ok || !self.eye.is_finite() {
            return None;
        }
        let forward = self.forward.try_normalize()?;
        let right = self.right().try_normalize()?;
        Some((right, right.cross(forward), forward))
    }

    /// Horizontal field of view in degrees, from the vertical one and the aspect ratio.
    pub fn hfov_deg(&self) -> f64 {
        let half = (self.vfov_deg.to_radians() / 2.0).tan() * self.width as f64 / self.height as f64;
        2.0 * half.atan().to_degrees()
    }

    /// The focal length in pixels, `k = (H/2) / tan(vfov/2)`.
    pub fn focal_px(&self) -> f64 {
        self.height as f64 / 2.0 / (self.vfov_deg.to_radians() / 2.0).tan()
    }

    /// World point to camera space `(xc, yc, zc)`.
    pub fn to_camera(&self, p: DVec3) -> DVec3 {
        let d = p - self.eye;
        DVec3::new(d.dot(self.right()), d.dot(self.up), d.dot(self.forward))
    }

    /// Camera-space point to pixel coordinates; meaningful only for `zc > 0`.
    pub fn camera_to_pixel(&self, c: DVec3) -> DVec2 {
        let k = self.focal_px();
        DVec2::new(self.width as f64 / 2.0 + k * c.x / c.z, self.height as f64 / 2.0 - k * c.y / c.z)
    }

    /// World point to `(px, py, zc)`; `None` when the point is not in front of the eye.
    pub fn project(&self, p: DVec3) -> Option<DVec3> {
        let c = self.to_camera(p);
        (c.z > 0.0).then(|| {
            let px = self.camera_to_pixel(c);
            DVec3::new(px.x, px.y, c.z)
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn centre_projects_to_image_centre_and_up_is_up() {
        let cam = Camera::look_at(DVec3::new(0.0, 0.0, 5.0), DVec3::ZERO, DVec3::Y, 40.0, 1920, 1080).unwrap();
        let c = cam.project(DVec3::ZERO).unwrap();
        assert!((c.x - 960.0).abs() < 1e-9 && (c.y - 540.0).abs() < 1e-9 && (c.z - 5.0).abs() < 1e-9);
        let above = cam.project(DVec3::new(0.0, 1.0, 0.0)).unwrap();
        assert!(above.y < 540.0, "+Y world must be up in the image (smaller py)");
        let right = cam.project(DVec3::new(1.0, 0.0, 0.0)).unwrap();
        assert!(right.x > 960.0, "+X world seen from +Z must be right in the image");
        // A point on the top edge of the vertical field of view lands on py = 0.
        let t = (20.0f64).to_radians().tan() * 5.0;
        let top = cam.project(DVec3::new(0.0, t, 0.0)).unwrap();
        assert!(top.y.abs() < 1e-9);
        assert!(cam.project(DVec3::new(0.0, 0.0, 6.0)).is_none());
    }
}

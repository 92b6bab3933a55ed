//! The EXR layout of [`Buffers`] that `write_exr` writes and `load_exr` reads back: channel and
//! attribute names, the background depth, and the camera as OpenEXR's standard `worldToCamera`
//! and `worldToNDC` matrices.
//!
//! **Matrices** follow OpenEXR (Imath `M44f`): points are row vectors multiplied on the left,
//! `p' = p M`, so the translation is the last row; the 16 floats are stored row by row.
//! - `worldToCamera`: world to OpenEXR's (and RenderMan's) camera space: left-handed, `x` right,
//!   `y` up, `z` the viewing direction (points in front have `z > 0`). That is exactly SPEC 1's
//!   camera space `(xc, yc, zc)`, so the matrix is the view basis and the eye, nothing flipped.
//! - `worldToNDC`: world to normalized device coordinates: `(0, 0)` the top-left and `(1, 1)` the
//!   bottom-right corner of the display window, `x` right, `y` down, after the division by `w`
//!   (`w = zc`). Its `z` (which readers discard) is RenderMan's screen depth, 0 at the near and
//!   1 at the far end of the buffers' depth range.
//!
//! A camera comes back from the two matrices when `worldToCamera` is a rigid motion and
//! `worldToNDC` a centred perspective with square pixels ([`camera_from_matrices`]); anything
//! else is refused with the reason, and the loader then goes on without a camera.

use glam::{DMat4, DVec3, DVec4};
use regionink_core::{Buffers, Camera};

/// `Z` of background pixels: finite, as compositors need, and Blender's value for "nothing".
pub const BACKGROUND_Z: f32 = 1e10;

/// Header attribute (`V2f`): the camera distances normalized depth 0 and 1 stand for.
pub const DEPTH_RANGE_ATTRIBUTE: &str = "regionink_depth_range";
/// Header attribute (`float`): buffer pixels per image pixel.
pub const SCALE_ATTRIBUTE: &str = "regionink_scale";

/// `worldToCamera` of `camera` as OpenEXR stores it (row-vector convention, row by row).
pub fn world_to_camera(camera: &Camera) -> Option<DMat4> {
    let (r, u, f) = camera.view_basis()?;
    let e = camera.eye;
    // Columns of the column-vector matrix are the rows of the stored one: build it transposed.
    Some(DMat4::from_cols(
        DVec4::new(r.x, u.x, f.x, 0.0),
        DVec4::new(r.y, u.y, f.y, 0.0),
        DVec4::new(r.z, u.z, f.z, 0.0),
        DVec4::new(-e.dot(r), -e.dot(u), -e.dot(f), 1.0),
    ))
}

/// Camera space to homogeneous NDC for `camera` and a depth range (row-vector convention).
fn camera_to_ndc(camera: &Camera, near: f64, far: f64) -> DMat4 {
    let k = camera.focal_px();
    let (kx, ky) = (k / f64::from(camera.width), k / f64::from(camera.height));
    let (near, far) = if near > 0.0 && far > near { (near, far) } else { (1.0, 2.0) };
    let a = far / (far - near);
    DMat4::from_cols(
        DVec4::new(kx, 0.0, 0.0, 0.0),
        DVec4::new(0.0, -ky, 0.0, 0.0),
        DVec4::new(0.5, 0.5, a, 1.0),
        DVec4::new(0.0, 0.0, -a * near, 0.0),
    )
}

/// `worldToNDC` of `camera` (row-vector convention), its `z` spanning `depth_range`.
pub fn world_to_ndc(camera: &Camera, depth_range: [f32; 2]) -> Option<DMat4> {
    // Row vectors: p W2N = (p W2C) C2N, so W2N = W2C C2N as ordinary matrix products.
    let w2c = row_vector(world_to_camera(camera)?);
    let c2n = row_vector(camera_to_ndc(camera, f64::from(depth_range[0]), f64::from(depth_range[1])));
    Some(column_storage(w2c * c2n))
}

/// A stored matrix (a `DMat4` whose column `i` is the file's row `i`, so that
/// [`DMat4::to_cols_array`] is the file's order) as the ordinary matrix `M` of `p' = p M`,
/// whose `row(i)` is the file's row `i`: products then read as OpenEXR composes them.
fn row_vector(stored: DMat4) -> DMat4 {
    stored.transpose()
}

/// The inverse of [`row_vector`].
fn column_storage(m: DMat4) -> DMat4 {
    m.transpose()
}

/// The 16 floats of a stored matrix, row by row (what goes in the file).
pub fn to_floats(stored: DMat4) -> [f32; 16] {
    // `stored` has the file's rows as its columns: column-major array order is row order.
    stored.to_cols_array().map(|v| v as f32)
}

/// A stored matrix from the file's 16 floats (row by row).
pub fn from_floats(floats: &[f32; 16]) -> DMat4 {
    DMat4::from_cols_array(&floats.map(f64::from))
}

/// Multiplies a world point by a stored matrix: `(x, y, z, 1) M`, divided by `w`.
pub fn transform_point(stored: DMat4, p: DVec3) -> DVec3 {
    let v = DVec4::new(p.x, p.y, p.z, 1.0);
    let m = row_vector(stored);
    let out = DVec4::new(v.dot(m.col(0)), v.dot(m.col(1)), v.dot(m.col(2)), v.dot(m.col(3)));
    out.truncate() / out.w
}

/// The camera two stored matrices describe, for an image of `width x height` pixels, or why
/// there is none.
pub fn camera_from_matrices(w2c: DMat4, w2n: DMat4, width: u32, height: u32) -> Result<Camera, String> {
    if !(w2c.is_finite() && w2n.is_finite()) {
        return Err("the camera matrices are not finite".into());
    }
    let m = row_vector(w2c);
    // Rows of the upper 3 x 3 hold (r_i, u_i, f_i): its columns are the basis vectors.
    let (r, u, f) = (m.col(0).truncate(), m.col(1).truncate(), m.col(2).truncate());
    let (r, u, f) = (DVec3::new(r.x, r.y, r.z), DVec3::new(u.x, u.y, u.z), DVec3::new(f.x, f.y, f.z));
    const TOL: f64 = 1e-4;
    let orthonormal = [r.length() - 1.0, u.length() - 1.0, f.length() - 1.0, r.dot(u), r.dot(f), u.dot(f)]
        .iter()
        .all(|d| d.abs() < TOL);
    if !orthonormal || (r.cross(u) + f).length() > TOL || m.col(3).truncate().length() > TOL {
        return Err(
            "worldToCamera is not a rigid motion into a left-handed camera space (x right, y up, z forward)".into()
        );
    }
    let t = m.row(3).truncate();
    let eye = -(t.x * r + t.y * u + t.z * f);
    // Camera to NDC: inverse(W2C) W2N, rows of inverse(W2C) being (r, 0), (u, 0), (f, 0), (eye, 1).
    let inv = DMat4::from_cols(r.extend(0.0), u.extend(0.0), f.extend(0.0), eye.extend(1.0)).transpose();
    let c2n = inv * row_vector(w2n);
    let w = c2n.row(2).w;
    if !(w.is_finite() && w > 0.0) || [c2n.row(0).w, c2n.row(1).w, c2n.row(3).w].iter().any(|v| v.abs() > TOL * w) {
        return Err("worldToNDC is not a perspective projection along the camera's z axis".into());
    }
    let (kx, ky) = (c2n.row(0).x / w, -c2n.row(1).y / w);
    let (cx, cy) = (c2n.row(2).x / w, c2n.row(2).y / w);
    let skew = [c2n.row(0).y, c2n.row(1).x, c2n.row(3).x, c2n.row(3).y].iter().any(|v| v.abs() > TOL * w);
    if skew || (cx - 0.5).abs() > TOL || (cy - 0.5).abs() > TOL || !(kx > 0.0 && ky > 0.0) {
        return Err("worldToNDC is not a centred perspective (off-centre, skewed or mirrored)".into());
    }
    let aspect = f64::from(width) / f64::from(height);
    if ((ky / kx) / aspect - 1.0).abs() > 1e-3 {
        return Err(format!(
            "worldToNDC has an aspect ratio of {:.4}, the image {width} x {height} one of {aspect:.4} (non-square pixels)",
            ky / kx
        ));
    }
    let vfov_deg = 2.0 * (0.5 / ky).atan().to_degrees();
    Ok(Camera { eye, forward: f, up: u, vfov_deg, width, height })
}

/// The stored matrices of `buffers.camera`, when it has one that can see.
pub fn buffers_matrices(buffers: &Buffers) -> Option<(DMat4, DMat4)> {
    let camera = buffers.camera.as_ref()?;
    Some((world_to_camera(camera)?, world_to_ndc(camera, buffers.depth_range)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn camera() -> Camera {
        Camera::look_at(DVec3::new(1.9, 2.2, 3.1), DVec3::new(0.1, 0.9, -0.04), DVec3::Y, 40.0, 1920, 1080).unwrap()
    }

    #[test]
    fn matrices_map_world_points_as_the_camera_projects_them() {
        let cam = camera();
        let w2c = world_to_camera(&cam).unwrap();
        let w2n = world_to_ndc(&cam, [2.0, 6.0]).unwrap();
        for p in [DVec3::ZERO, DVec3::new(0.3, 1.2, -0.4), DVec3::new(-0.5, 0.2, 0.6)] {
            let c = transform_point(w2c, p);
            assert!((c - cam.to_camera(p)).length() < 1e-12, "worldToCamera gives SPEC 1's camera space");
            let px = cam.project(p).unwrap();
            let ndc = transform_point(w2n, p);
            assert!((ndc.x * 1920.0 - px.x).abs() < 1e-9 && (ndc.y * 1080.0 - px.y).abs() < 1e-9);
        }
        // The image's corners and depth range.
        let (r, u, f) = cam.view_basis().unwrap();
        let top_left = cam.eye + 4.0 * f - r * (4.0 * 960.0 / cam.focal_px()) + u * (4.0 * 540.0 / cam.focal_px());
        let ndc = transform_point(w2n, top_left);
        assert!(ndc.x.abs() < 1e-12 && ndc.y.abs() < 1e-12, "{ndc}");
        assert!(transform_point(w2n, cam.eye + 2.0 * f).z.abs() < 1e-12);
        assert!((transform_point(w2n, cam.eye + 6.0 * f).z - 1.0).abs() < 1e-12);
    }

    #[test]
    fn the_camera_comes_back_from_its_f32_matrices() {
        let cam = camera();
        let floats = |m| from_floats(&to_floats(m));
        let w2c = floats(world_to_camera(&cam).unwrap());
        let w2n = floats(world_to_ndc(&cam, [2.0, 6.0]).unwrap());
        let back = camera_from_matrices(w2c, w2n, 1920, 1080).unwrap();
        assert!((back.eye - cam.eye).length() < 1e-5, "{:?}", back.eye);
        assert!((back.forward - cam.forward).length() < 1e-6 && (back.up - cam.up).length() < 1e-6);
        assert!((back.vfov_deg - 40.0).abs() < 1e-4, "{}", back.vfov_deg);
        // A point projects to within a thousandth of a pixel.
        let p = DVec3::new(0.3, 1.2, -0.4);
        assert!((back.project(p).unwrap() - cam.project(p).unwrap()).truncate().length() < 1e-3);
        // The stored order is row by row with the translation last, as Imath's M44f.
        let stored = to_floats(world_to_camera(&cam).unwrap());
        assert_eq!(stored[3], 0.0);
        assert_eq!(stored[15], 1.0);
        assert!((f64::from(stored[12]) + cam.eye.dot(cam.right())).abs() < 1e-6);
    }

    #[test]
    fn matrices_that_are_no_camera_are_refused_with_the_reason() {
        let cam = camera();
        let (w2c, w2n) = (world_to_camera(&cam).unwrap(), world_to_ndc(&cam, [2.0, 6.0]).unwrap());
        let scaled = w2c * DMat4::from_scale(DVec3::splat(2.0));
        assert!(camera_from_matrices(scaled, w2n, 1920, 1080).unwrap_err().contains("not a rigid motion"));
        let err = camera_from_matrices(w2c, w2n, 1000, 1000).unwrap_err();
        assert!(err.contains("aspect ratio"), "{err}");
        let err = camera_from_matrices(w2c, DMat4::IDENTITY, 1920, 1080).unwrap_err();
        assert!(err.contains("not a perspective"), "{err}");
        assert!(camera_from_matrices(DMat4::NAN, w2n, 1920, 1080).unwrap_err().contains("not finite"));
    }
}

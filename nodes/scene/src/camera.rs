//! The `camera` stage: resolves a [`Camera`] from flat parameters (so `--set camera.azimuth=30`
//! works) in one of three modes.
//!
//! - `Orbit` (SPEC 1): target c = centre of the scene's bounding box ([`Scene::bounds`], the
//!   vertices used by triangles, world space), r = half its diagonal,
//!   d = (cos el sin az, sin el, cos el cos az), D = margin r / sin(min(vfov, hfov) / 2),
//!   eye = c + D d, looking at c with +Y up. The up vector is the derivative of d along
//!   elevation, which equals the look-at up for |el| < 90 and stays defined at el = +-90
//!   (looking straight down or up, the image's up is the azimuth's "away" direction).
//! - `LookAt`: explicit `eye`, `target`, `up`, `fov`; the scene input is optional.
//! - `Gltf`: camera number `gltf_camera` of the scene (from the model file): its eye, forward,
//!   up and vertical field of view; an orthographic camera is an error.

use std::sync::Arc;

use glam::DVec3;
use regionink_core::stage::{outputs, require_finite, typed_input};
use regionink_core::{
    Camera, Context, Inputs, Outputs, ParamIssue, Params, PortSpec, Scene, Stage, StageError, Value, ValueKind,
};
use serde::{Deserialize, Serialize};

/// How the camera is placed.
#[derive(Serialize, Deserialize, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum CameraMode {
    /// Around the scene's bounding box (SPEC 1).
    #[default]
    Orbit,
    /// At `eye`, looking at `target`.
    LookAt,
    /// A camera stored in the model file.
    Gltf,
}

/// Parameters of `camera` (flat on purpose: every field can be set from the command line).
#[derive(Serialize, Deserialize, Clone, Debug, PartialEq, Params)]
#[serde(default, deny_unknown_fields)]
pub struct CameraParams {
    /// Orbit (default), LookAt or Gltf
    pub mode: CameraMode,
    /// Orbit: degrees around +Y; 0 puts the camera on +Z, 90 on +X
    pub azimuth: f64,
    /// Orbit: degrees above the horizontal plane, -90..=90
    pub elevation: f64,
    /// Orbit/LookAt: vertical field of view in degrees, 0 < fov < 180
    pub fov: f64,
    /// Orbit: framing margin, > 0; 1 makes the bounding sphere touch the image
    #[param(positive)]
    pub margin: f64,
    /// LookAt: eye position in world space
    pub eye: [f64; 3],
    /// LookAt: point looked at
    pub target: [f64; 3],
    /// LookAt: approximate up direction
    pub up: [f64; 3],
    /// Gltf: index of the camera among the model file's cameras
    pub gltf_camera: usize,
    /// image width in pixels
    pub width: u32,
    /// image height in pixels
    pub height: u32,
    /// LookAt/Gltf: allow the eye inside a closed object, for interiors (false: an error, as it is usually a misplaced camera)
    pub allow_inside: bool,
}

impl Default for CameraParams {
    fn default() -> Self {
        Self {
            mode: CameraMode::Orbit,
            azimuth: 30.0,
            elevation: 20.0,
            fov: 40.0,
            margin: 1.05,
            eye: [0.0, 0.0, 5.0],
            target: [0.0, 0.0, 0.0],
            up: [0.0, 1.0, 0.0],
            gltf_camera: 0,
            width: 1920,
            height: 1080,
            allow_inside: false,
        }
    }
}

/// Largest accepted image side, in pixels.
pub const MAX_IMAGE_SIDE: u32 = 32768;

/// The `camera` stage.
pub struct CameraStage;

impl Stage for CameraStage {
    type Params = CameraParams;

    fn name(&self) -> &'static str {
        "camera"
    }

    fn version(&self) -> u32 {
        1
    }

    fn doc(&self) -> &'static str {
        "Resolves the perspective camera and image size: Orbit frames the scene's bounding box from \
         azimuth/elevation (SPEC 1), LookAt is explicit, Gltf takes a camera stored in the model file."
    }

    fn validate(&self, p: &Self::Params) -> Vec<ParamIssue> {
        let mut issues = Vec::new();
        require_finite(&mut issues, "azimuth", p.azimuth);
        if !(p.elevation.is_finite() && (-90.0..=90.0).contains(&p.elevation)) {
            issues
                .push(ParamIssue::new("elevation", format!("must be between -90 and 90 degrees, got {}", p.elevation)));
        }
        if !(p.fov.is_finite() && p.fov > 0.0 && p.fov < 180.0) {
            issues.push(ParamIssue::new("fov", format!("must be strictly between 0 and 180 degrees, got {}", p.fov)));
        }
        for (name, v) in [("eye", p.eye), ("target", p.target), ("up", p.up)] {
            if v.iter().any(|x| !x.is_finite()) {
                issues.push(ParamIssue::new(name, format!("must be three finite numbers, got {v:?}")));
            }
        }
        if p.mode == CameraMode::LookAt {
            let (eye, target, up) = (DVec3::from(p.eye), DVec3::from(p.target), DVec3::from(p.up));
            if eye.is_finite() && target.is_finite() && up.is_finite() {
                if eye == target {
                    issues.push(ParamIssue::new("target", "must differ from eye"));
                } else if Camera::look_at(eye, target, up, 40.0, 1, 1).is_none() {
                    issues.push(ParamIssue::new(
                        "up",
                        "must not be zero or parallel to the view direction (target - eye)",
                    ));
                }
            }
        }
        for (name, v) in [("width", p.width), ("height", p.height)] {
            if v == 0 || v > MAX_IMAGE_SIDE {
                issues.push(ParamIssue::new(name, format!("must be 1..={MAX_IMAGE_SIDE} pixels, got {v}")));
            }
        }
        issues
    }

    fn inputs(&self, p: &Self::Params) -> Vec<PortSpec> {
        let port =
            PortSpec::new("scene", ValueKind::Scene, "the scene to frame (Orbit) or whose cameras to use (Gltf)");
        vec![if p.mode == CameraMode::LookAt { port.optional() } else { port }]
    }

    fn outputs(&self, _p: &Self::Params) -> Vec<PortSpec> {
        vec![PortSpec::new("camera", ValueKind::Camera, "the resolved perspective camera and image size")]
    }

    fn run(&self, ctx: &Context, inputs: &Inputs, p: &Self::Params) -> Result<Outputs, StageError> {
        let scene = match p.mode {
            CameraMode::LookAt => inputs.get("scene").and_then(Value::as_scene),
            _ => Some(typed_input::<regionink_core::Scene>(inputs, "scene")?),
        };
        let camera = match p.mode {
            CameraMode::Orbit => orbit(scene.map(Arc::as_ref).unwrap_or(&Scene::default()), p)?,
            CameraMode::LookAt => {
                let cam = Camera::look_at(p.eye.into(), p.target.into(), p.up.into(), p.fov, p.width, p.height)
                    .ok_or_else(|| {
                        StageError::param(
                            "up",
                            "eye, target and up do not define a view (eye == target or up parallel)",
                        )
                    })?;
                if let Some(scene) = scene
                    && let Some((lo, hi)) = scene.bounds()
                {
                    let c = (lo.as_dvec3() + hi.as_dvec3()) / 2.0;
                    if cam.to_camera(c).z <= 0.0 {
                        ctx.warn("the scene's centre is behind the LookAt camera");
                    }
                }
                cam
            }
            CameraMode::Gltf => from_file(scene.map(Arc::as_ref).unwrap_or(&Scene::default()), p)?,
        };
        if p.mode != CameraMode::Orbit
            && let Some(scene) = scene
        {
            check_view(scene, &camera, p.allow_inside)?;
        }
        Ok(outputs([("camera", Value::Camera(Arc::new(camera)))]))
    }
}

/// Whether the ray from `origin` along `dir` crosses triangle `t` (Möller–Trumbore, front or back).
fn ray_hits(origin: DVec3, dir: DVec3, t: [DVec3; 3]) -> bool {
    let (e1, e2) = (t[1] - t[0], t[2] - t[0]);
    let pv = dir.cross(e2);
    let det = e1.dot(pv);
    if det.abs() < 1e-14 {
        return false;
    }
    let inv = 1.0 / det;
    let tv = origin - t[0];
    let u = tv.dot(pv) * inv;
    if !(0.0..=1.0).contains(&u) {
        return false;
    }
    let qv = tv.cross(e1);
    let v = dir.dot(qv) * inv;
    if v < 0.0 || u + v > 1.0 {
        return false;
    }
    e2.dot(qv) * inv > 0.0
}

/// A placed camera that cannot draw the scene is an error: every vertex behind it, or the eye
/// inside a closed object (an odd number of crossings along each of three rays), unless
/// `allow_inside`.
pub fn check_view(scene: &Scene, camera: &Camera, allow_inside: bool) -> Result<(), StageError> {
    let vertices = || scene.objects.iter().flat_map(|o| o.positions.iter());
    if vertices().next().is_none() {
        return Ok(());
    }
    if vertices().all(|v| camera.to_camera(v.as_dvec3()).z <= 0.0) {
        return Err(StageError::param(
            "eye",
            format!(
                "every vertex of the scene is behind the camera (eye {:?}, looking along {:?}): nothing would be drawn",
                camera.eye.to_array(),
                camera.forward.to_array()
            ),
        ));
    }
    if allow_inside {
        return Ok(());
    }
    // Directions no mesh edge is likely to be parallel to.
    let rays =
        [DVec3::new(0.5801, 0.6101, 0.5432), DVec3::new(-0.7063, 0.1234, 0.6962), DVec3::new(0.1111, -0.9512, 0.2873)];
    for o in &scene.objects {
        let inside = rays.iter().all(|dir| {
            let crossings = o
                .triangles
                .iter()
                .filter(|t| ray_hits(camera.eye, *dir, t.map(|i| o.positions[i as usize].as_dvec3())))
                .count();
            crossings % 2 == 1
        });
        if inside {
            return Err(StageError::param(
                "eye",
                format!(
                    "the eye {:?} is inside object `{}`: the drawing would show its inside; move the camera out, or \
                     set allow_inside: true for an interior view",
                    camera.eye.to_array(),
                    o.name
                ),
            ));
        }
    }
    Ok(())
}

/// The orbit camera of SPEC 1 for `scene`.
pub fn orbit(scene: &Scene, p: &CameraParams) -> Result<Camera, StageError> {
    let (lo, hi) = scene.bounds().ok_or_else(|| StageError::new("cannot orbit an empty scene: it has no triangles"))?;
    let (lo, hi) = (lo.as_dvec3(), hi.as_dvec3());
    let centre = (lo + hi) / 2.0;
    let mut r = (hi - lo).length() / 2.0;
    if !(r > 0.0 && r.is_finite()) {
        r = 1.0; // a scene that is a single point: any distance frames it
    }
    let (az, el) = (p.azimuth.to_radians(), p.elevation.to_radians());
    let d = DVec3::new(el.cos() * az.sin(), el.sin(), el.cos() * az.cos());
    let mut camera = Camera {
        eye: centre,
        forward: -d,
        // d/d(el) of d: orthogonal to d, equal to the +Y look-at up for |el| < 90, defined at +-90.
        up: DVec3::new(-el.sin() * az.sin(), el.cos(), -el.sin() * az.cos()),
        vfov_deg: p.fov,
        width: p.width,
        height: p.height,
    };
    let half = camera.vfov_deg.min(camera.hfov_deg()).to_radians() / 2.0;
    let distance = p.margin * r / half.sin();
    camera.eye = centre + distance * d;
    Ok(camera)
}

/// Camera `p.gltf_camera` of the scene.
pub fn from_file(scene: &Scene, p: &CameraParams) -> Result<Camera, StageError> {
    let n = scene.cameras.len();
    let c = scene.cameras.get(p.gltf_camera).ok_or_else(|| {
        StageError::param(
            "gltf_camera",
            if n == 0 {
                "the scene has no cameras (only glTF files carry cameras)".to_string()
            } else {
                format!("camera {} does not exist: the scene has {n} camera(s), numbered 0..{}", p.gltf_camera, n - 1)
            },
        )
    })?;
    let yfov = c.yfov_deg.ok_or_else(|| {
        StageError::param(
            "gltf_camera",
            format!("camera {} (`{}`) is orthographic; only perspective cameras are supported", p.gltf_camera, c.name),
        )
    })?;
    if !(yfov.is_finite() && yfov > 0.0 && yfov < 180.0) {
        return Err(StageError::param(
            "gltf_camera",
            format!("camera {} has an invalid yfov of {yfov} degrees", p.gltf_camera),
        ));
    }
    Ok(Camera { eye: c.eye, forward: c.forward, up: c.up, vfov_deg: yfov, width: p.width, height: p.height })
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;
    use regionink_core::{MeshObject, SceneCamera};

    fn unit_box_scene() -> Scene {
        Scene {
            objects: vec![MeshObject {
                name: "b".into(),
                positions: vec![Vec3::splat(-0.5), Vec3::splat(0.5), Vec3::new(0.5, -0.5, -0.5)],
                triangles: vec![[0, 1, 2]],
                rest: Vec::new(),
                ..Default::default()
            }],
            cameras: vec![],
            ..Default::default()
        }
    }

    #[test]
    fn orbit_matches_spec_formula() {
        let cam = orbit(&unit_box_scene(), &CameraParams::default()).unwrap();
        // D = 1.05 * (sqrt 3 / 2) / sin(20 deg)
        let d = 1.05 * 3f64.sqrt() / 2.0 / 20f64.to_radians().sin();
        assert!((cam.eye.length() - d).abs() < 1e-12);
        assert!((cam.eye.x - d * 20f64.to_radians().cos() * 0.5).abs() < 1e-12);
        // Same as look_at with +Y up.
        let la = Camera::look_at(cam.eye, DVec3::ZERO, DVec3::Y, 40.0, 1920, 1080).unwrap();
        assert!((la.up - cam.up).length() < 1e-12 && (la.forward - cam.forward).length() < 1e-12);
        let c = cam.project(DVec3::ZERO).unwrap();
        assert!((c.x - 960.0).abs() < 1e-9 && (c.y - 540.0).abs() < 1e-9);
    }

    #[test]
    fn orbit_at_the_poles_has_no_nan() {
        for el in [90.0, -90.0] {
            let p = CameraParams { elevation: el, ..Default::default() };
            let cam = orbit(&unit_box_scene(), &p).unwrap();
            assert!(cam.eye.is_finite() && cam.up.is_finite() && cam.forward.is_finite());
            assert!(cam.up.dot(cam.forward).abs() < 1e-12 && (cam.up.length() - 1.0).abs() < 1e-12);
            assert!(cam.project(DVec3::ZERO).is_some());
        }
    }

    #[test]
    fn validation_names_parameters() {
        let s = CameraStage;
        let bad = CameraParams {
            elevation: 91.0,
            fov: f64::NAN,
            margin: -1.0,
            width: 0,
            eye: [f64::INFINITY, 0.0, 0.0],
            ..Default::default()
        };
        let names: Vec<String> = regionink_core::stage::param_issues(&s, &bad).into_iter().map(|i| i.param).collect();
        assert_eq!(names, ["margin", "elevation", "fov", "eye", "width"]);
        let la =
            CameraParams { mode: CameraMode::LookAt, eye: [0.0, 5.0, 0.0], target: [0.0; 3], ..Default::default() };
        assert_eq!(s.validate(&la)[0].param, "up");
        assert!(s.validate(&CameraParams::default()).is_empty());
        assert!(s.inputs(&la)[0].optional && !s.inputs(&CameraParams::default())[0].optional);
        assert_eq!(regionink_core::DynStage::param_docs(&s).len(), 12);
    }

    #[test]
    fn a_camera_facing_away_or_inside_a_closed_object_is_an_error() {
        // A closed unit cube around the origin (12 triangles) and an open square beneath it.
        let v = |x: f32, y: f32, z: f32| Vec3::new(x, y, z);
        let corner = |i: usize| {
            v(if i & 1 == 0 { -1. } else { 1. }, if i & 2 == 0 { -1. } else { 1. }, if i & 4 == 0 { -1. } else { 1. })
        };
        let quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]];
        let cube = MeshObject {
            name: "cube".into(),
            positions: (0..8).map(corner).collect(),
            triangles: quads.iter().flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]]).collect(),
            rest: Vec::new(),
            ..Default::default()
        };
        let floor = MeshObject {
            name: "floor".into(),
            positions: vec![v(-5., -2., -5.), v(5., -2., -5.), v(5., -2., 5.), v(-5., -2., 5.)],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
            rest: Vec::new(),
            ..Default::default()
        };
        let scene = Scene { objects: vec![cube, floor], ..Default::default() };
        let cam = |eye: [f64; 3], target: [f64; 3]| {
            Camera::look_at(eye.into(), target.into(), DVec3::Y, 40.0, 64, 64).unwrap()
        };
        assert!(check_view(&scene, &cam([4.0, 3.0, 6.0], [0.0; 3]), false).is_ok());
        // Above the open floor, outside the cube: fine.
        assert!(check_view(&scene, &cam([0.0, -1.5, 3.0], [0.0, -1.5, 0.0]), false).is_ok());
        let inside = check_view(&scene, &cam([0.2, 0.1, 0.3], [0.0, 0.0, 1.0]), false).unwrap_err();
        assert!(inside.to_string().contains("inside object `cube`"), "{inside}");
        assert!(check_view(&scene, &cam([0.2, 0.1, 0.3], [0.0, 0.0, 1.0]), true).is_ok());
        let away = check_view(&scene, &cam([0.0, 0.0, 20.0], [0.0, 0.0, 40.0]), false).unwrap_err();
        assert!(away.to_string().contains("behind the camera"), "{away}");
    }

    #[test]
    fn flat_params_parse_from_ron() {
        let p: CameraParams = ron::from_str("(mode: LookAt, eye: (1, 2, 3), azimuth: 45)").unwrap();
        assert_eq!(p.eye, [1.0, 2.0, 3.0]);
        assert_eq!(p.azimuth, 45.0);
        assert!(ron::from_str::<CameraParams>("(orbit: (azimuth: 1))").is_err());
    }

    #[test]
    fn gltf_camera_errors_list_the_count() {
        let mut scene = unit_box_scene();
        let e = from_file(&scene, &CameraParams::default()).unwrap_err();
        assert!(e.message.contains("no cameras"));
        scene.cameras = vec![
            SceneCamera { name: "p".into(), eye: DVec3::Z, forward: -DVec3::Z, up: DVec3::Y, yfov_deg: Some(30.0) },
            SceneCamera { name: "o".into(), eye: DVec3::Z, forward: -DVec3::Z, up: DVec3::Y, yfov_deg: None },
        ];
        let cam = from_file(&scene, &CameraParams::default()).unwrap();
        assert_eq!(cam.vfov_deg, 30.0);
        let e = from_file(&scene, &CameraParams { gltf_camera: 1, ..Default::default() }).unwrap_err();
        assert!(e.message.contains("orthographic"));
        let e = from_file(&scene, &CameraParams { gltf_camera: 5, ..Default::default() }).unwrap_err();
        assert!(e.message.contains("has 2 camera(s)"), "{}", e.message);
    }
}

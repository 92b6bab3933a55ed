//! Mesh helpers shared by the loaders and the procedural scene: dropping invalid triangles
//! ([`sanitize`]), the up-axis rotation, and mesh checks used by tests.
//!
//! **Invariant:** after [`sanitize`], every triangle of every object has three distinct,
//! in-range indices whose vertices are finite.

use glam::Vec3;
use regionink_core::MeshObject;

/// Counts of triangles [`sanitize`] dropped, by reason.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Dropped {
    /// A vertex was NaN or infinite.
    pub non_finite: usize,
    /// An index was past the end of the positions.
    pub out_of_range: usize,
    /// Two or three indices were the same (degenerate; OBJ `l` lines come back like this).
    pub repeated: usize,
    /// Objects left without any triangle, removed.
    pub empty_objects: usize,
}

impl Dropped {
    /// Total triangles dropped.
    pub fn triangles(&self) -> usize {
        self.non_finite + self.out_of_range + self.repeated
    }

    /// One warning line, or `None` when nothing was dropped.
    pub fn warning(&self, what: &str) -> Option<String> {
        if self.triangles() == 0 && self.empty_objects == 0 {
            return None;
        }
        Some(format!(
            "{what}: dropped {} triangle(s): {} with a NaN/infinite vertex, {} with an out-of-range index, \
             {} degenerate (repeated index); {} object(s) left empty were removed",
            self.triangles(),
            self.non_finite,
            self.out_of_range,
            self.repeated,
            self.empty_objects
        ))
    }
}

/// Drops triangles with non-finite vertices, out-of-range or repeated indices, and objects left
/// empty. Returns what was dropped.
pub fn sanitize(objects: &mut Vec<MeshObject>) -> Dropped {
    let mut dropped = Dropped::default();
    for object in objects.iter_mut() {
        let n = object.positions.len();
        let finite: Vec<bool> = object.positions.iter().map(|p| p.is_finite()).collect();
        let keep: Vec<bool> = object
            .triangles
            .iter()
            .map(|t| {
                if t.iter().any(|&i| i as usize >= n) {
                    dropped.out_of_range += 1;
                    false
                } else if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
                    dropped.repeated += 1;
                    false
                } else if !t.iter().all(|&i| finite[i as usize]) {
                    dropped.non_finite += 1;
                    false
                } else {
                    true
                }
            })
            .collect();
        let mut kept = keep.iter();
        object.triangles.retain(|_| kept.next().copied().unwrap_or(false));
        if object.triangle_materials.len() == keep.len() {
            let mut kept = keep.iter();
            object.triangle_materials.retain(|_| kept.next().copied().unwrap_or(false));
        } else {
            object.triangle_materials.clear();
        }
        if object.uvs.len() != n {
            object.uvs.clear();
        }
    }
    let before = objects.len();
    objects.retain(|o| !o.triangles.is_empty());
    dropped.empty_objects = before - objects.len();
    dropped
}

/// Rotates a Z-up point to Y-up: `(x, y, z) -> (x, z, -y)` (a -90 degree turn about +X, the
/// same as Blender's glTF exporter), keeping the frame right-handed.
pub fn z_up_to_y_up(p: Vec3) -> Vec3 {
    Vec3::new(p.x, p.z, -p.y)
}

/// [`z_up_to_y_up`] in double precision.
pub fn z_up_to_y_up_d(p: glam::DVec3) -> glam::DVec3 {
    glam::DVec3::new(p.x, p.z, -p.y)
}

/// Topology facts of one mesh, used by tests: whether every directed edge appears once and its
/// reverse once (closed, consistently oriented, edge-manifold), the signed volume (positive for
/// outward counter-clockwise winding), and whether any two vertices share a position.
#[derive(Clone, Debug, PartialEq)]
pub struct MeshCheck {
    /// Every directed edge has exactly one opposite twin and appears once.
    pub closed_oriented: bool,
    /// Signed volume by the divergence theorem.
    pub volume: f64,
    /// Two stored vertices have bit-identical positions.
    pub duplicate_positions: bool,
}

/// Computes [`MeshCheck`] for `object`.
pub fn check_mesh(object: &MeshObject) -> MeshCheck {
    use std::collections::HashMap;
    let mut directed: HashMap<(u32, u32), u32> = HashMap::new();
    let mut volume = 0.0f64;
    for t in &object.triangles {
        for k in 0..3 {
            *directed.entry((t[k], t[(k + 1) % 3])).or_default() += 1;
        }
        let p = |i: u32| object.positions[i as usize].as_dvec3();
        volume += p(t[0]).dot(p(t[1]).cross(p(t[2]))) / 6.0;
    }
    let closed_oriented = directed.iter().all(|(&(a, b), &c)| c == 1 && directed.get(&(b, a)) == Some(&1));
    let mut keys: Vec<[u32; 3]> =
        object.positions.iter().map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()]).collect();
    keys.sort_unstable();
    let duplicate_positions = keys.windows(2).any(|w| w[0] == w[1]);
    MeshCheck { closed_oriented, volume, duplicate_positions }
}

/// Splits every triangle into four at its edge midpoints (shared midpoints are one vertex, so
/// a closed mesh stays closed): four times the triangles, the same shape. Benchmarks use it to
/// make million-triangle meshes from real models.
pub fn subdivide(o: &MeshObject) -> MeshObject {
    let mut positions = o.positions.clone();
    let mut rest = o.rest.clone();
    let mut uvs = o.uvs.clone();
    let mut mids: std::collections::HashMap<(u32, u32), u32> = std::collections::HashMap::new();
    let mut mid = |a: u32, b: u32, positions: &mut Vec<glam::Vec3>| {
        *mids.entry((a.min(b), a.max(b))).or_insert_with(|| {
            positions.push((positions[a as usize] + positions[b as usize]) * 0.5);
            if !rest.is_empty() {
                rest.push((rest[a as usize] + rest[b as usize]) * 0.5);
            }
            if !uvs.is_empty() {
                uvs.push((uvs[a as usize] + uvs[b as usize]) * 0.5);
            }
            (positions.len() - 1) as u32
        })
    };
    let mut triangles = Vec::with_capacity(o.triangles.len() * 4);
    for &[a, b, c] in &o.triangles {
        let (ab, bc, ca) = (mid(a, b, &mut positions), mid(b, c, &mut positions), mid(c, a, &mut positions));
        triangles.extend([[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
    }
    let triangle_materials = o.triangle_materials.iter().flat_map(|&m| [m; 4]).collect();
    MeshObject { name: o.name.clone(), positions, triangles, rest, uvs, triangle_materials }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sanitize_counts_each_reason_and_removes_empty_objects() {
        let mut objects = vec![
            MeshObject {
                name: "a".into(),
                positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::new(f32::NAN, 0.0, 0.0)],
                triangles: vec![[0, 1, 2], [0, 1, 3], [0, 1, 9], [1, 1, 2], [2, 1, 0]],
                rest: Vec::new(),
                ..Default::default()
            },
            MeshObject {
                name: "b".into(),
                positions: vec![Vec3::ZERO],
                triangles: vec![[0, 0, 0]],
                rest: Vec::new(),
                ..Default::default()
            },
        ];
        let d = sanitize(&mut objects);
        assert_eq!(d, Dropped { non_finite: 1, out_of_range: 1, repeated: 2, empty_objects: 1 });
        assert_eq!(objects.len(), 1);
        assert_eq!(objects[0].triangles, vec![[0, 1, 2], [2, 1, 0]]);
        assert!(d.warning("f.obj").unwrap().contains("dropped 4 triangle(s)"));
        assert_eq!(Dropped::default().warning("x"), None);
    }

    #[test]
    fn z_up_rotation_is_proper() {
        // +Z (up in a Z-up file) becomes +Y; +Y (forward) becomes -Z; handedness kept.
        assert_eq!(z_up_to_y_up(Vec3::Z), Vec3::Y);
        assert_eq!(z_up_to_y_up(Vec3::Y), -Vec3::Z);
        let (x, y, z) = (z_up_to_y_up(Vec3::X), z_up_to_y_up(Vec3::Y), z_up_to_y_up(Vec3::Z));
        assert_eq!(x.cross(y), z);
    }

    #[test]
    fn tetrahedron_check() {
        let o = MeshObject {
            name: "t".into(),
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y, Vec3::Z],
            triangles: vec![[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]],
            rest: Vec::new(),
            ..Default::default()
        };
        let c = check_mesh(&o);
        assert!(c.closed_oriented && c.volume > 0.0 && !c.duplicate_positions, "{c:?}");
    }
}

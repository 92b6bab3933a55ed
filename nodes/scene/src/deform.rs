//! Vertex deformation for `load_mesh` when an animation plays: morph targets (POSITION
//! displacements blended by weights) and skins (JOINTS_n / WEIGHTS_n vertices moved by the
//! joints' world matrices times their inverse bind matrices).
//!
//! Owns the checks of what it reads: skin joints and inverse bind matrices (MAT4 float, at
//! least one per joint, finite), joint and weight sets (VEC4 of the component types the glTF
//! 2.0 spec allows, one per vertex, joint indices within the skin, finite weights), morph
//! target positions (VEC3, one per vertex) and weight counts (one per target). A bad file is
//! an error naming the file and the accessor, never a panic.
//!
//! A skinned vertex is placed in world space by `sum(w_i J_i) / sum(w_i)`, the node's own
//! transform ignored as glTF requires; a vertex whose weights sum to zero is placed by the
//! node's transform, like an unskinned one.

use std::path::Path;

use glam::{DMat4, DVec3};
use gltf::accessor::{DataType, Dimensions};
use gltf::mesh::Semantic;
use regionink_core::StageError;

use crate::gltf_load::{Limits, check_viewless, read_rows};

/// The joint matrices of `skin` (joint world matrix times inverse bind matrix, one per joint),
/// given the world matrix of every node (`None` for a node in a cycle, never placed).
pub(crate) fn joint_matrices(
    path: &Path,
    buffers: &[Vec<u8>],
    limits: Limits,
    skin: &gltf::Skin,
    world: &[Option<DMat4>],
) -> Result<Vec<DMat4>, StageError> {
    let what = format!("skin {}", skin.index());
    let joints: Vec<gltf::Node> = skin.joints().collect();
    if joints.is_empty() {
        return Err(StageError::file(path, format!("{what} has no joints")));
    }
    let inverse_bind: Vec<DMat4> = match skin.inverse_bind_matrices() {
        None => vec![DMat4::IDENTITY; joints.len()],
        Some(acc) => {
            let role = format!("inverseBindMatrices of {what}");
            if acc.dimensions() != Dimensions::Mat4 || acc.data_type() != DataType::F32 {
                return Err(StageError::file(
                    path,
                    format!(
                        "accessor {} ({role}) is {:?} of {:?}; expected Mat4 of float",
                        acc.index(),
                        acc.dimensions(),
                        acc.data_type()
                    ),
                ));
            }
            check_viewless(path, &acc, &role, limits.viewless)?;
            if acc.count() < joints.len() {
                return Err(StageError::file(
                    path,
                    format!(
                        "accessor {} ({role}) has {} matrices for {} joints",
                        acc.index(),
                        acc.count(),
                        joints.len()
                    ),
                ));
            }
            let rows = read_rows::<16>(path, &acc, buffers)?;
            if let Some(i) = rows.iter().position(|m| m.iter().any(|x| !x.is_finite())) {
                return Err(StageError::file(
                    path,
                    format!("accessor {} ({role}): matrix {i} is not finite", acc.index()),
                ));
            }
            rows.iter().map(DMat4::from_cols_array).collect()
        }
    };
    joints
        .iter()
        .zip(&inverse_bind)
        .map(|(joint, ibm)| {
            let w = world.get(joint.index()).copied().flatten().ok_or_else(|| {
                StageError::file(
                    path,
                    format!("{what}: joint node {} is not in the node hierarchy (a cycle)", joint.index()),
                )
            })?;
            Ok(w * *ibm)
        })
        .collect()
}

/// Adds the POSITION targets of `prim` weighted by `weights` (one per target) to `positions`.
pub(crate) fn morph(
    path: &Path,
    buffers: &[Vec<u8>],
    limits: Limits,
    what: &str,
    prim: &gltf::Primitive,
    weights: &[f64],
    positions: &mut [DVec3],
) -> Result<(), StageError> {
    let targets = prim.morph_targets().len();
    if targets == 0 {
        return Ok(());
    }
    if weights.len() != targets {
        return Err(StageError::file(
            path,
            format!("{what}: {} morph weight(s) for {targets} morph target(s)", weights.len()),
        ));
    }
    if let Some(i) = weights.iter().position(|w| !w.is_finite()) {
        return Err(StageError::file(path, format!("{what}: morph weight {i} is {}", weights[i])));
    }
    for (j, (target, &w)) in prim.morph_targets().zip(weights).enumerate() {
        let Some(acc) = target.positions() else { continue };
        let role = format!("POSITION of morph target {j} of {what}");
        let t = acc.data_type();
        if acc.dimensions() != Dimensions::Vec3 || !(t == DataType::F32 || acc.normalized()) {
            return Err(StageError::file(
                path,
                format!(
                    "accessor {} ({role}) is {:?} of {t:?}; expected Vec3 of float or normalized integers",
                    acc.index(),
                    acc.dimensions()
                ),
            ));
        }
        if acc.count() != positions.len() {
            return Err(StageError::file(
                path,
                format!(
                    "accessor {} ({role}) has {} elements for {} vertices",
                    acc.index(),
                    acc.count(),
                    positions.len()
                ),
            ));
        }
        check_viewless(path, &acc, &role, limits.viewless)?;
        if w == 0.0 {
            continue;
        }
        for (p, d) in positions.iter_mut().zip(read_rows::<3>(path, &acc, buffers)?) {
            *p += w * DVec3::from_array(d);
        }
    }
    Ok(())
}

/// The positions of `prim` (in the mesh's space) skinned into world space by `joints`, and
/// whether most vertices are mirrored (a skin matrix of negative determinant). `node_world`
/// places vertices whose weights sum to zero.
#[allow(clippy::too_many_arguments)]
pub(crate) fn skin(
    path: &Path,
    buffers: &[Vec<u8>],
    limits: Limits,
    what: &str,
    prim: &gltf::Primitive,
    joints: &[DMat4],
    node_world: &DMat4,
    positions: &[DVec3],
) -> Result<(Vec<DVec3>, bool), StageError> {
    let n = positions.len();
    let mut matrices = vec![DMat4::ZERO; n];
    let mut sums = vec![0.0f64; n];
    let mut sets = 0;
    while let (Some(j_acc), Some(w_acc)) = (prim.get(&Semantic::Joints(sets)), prim.get(&Semantic::Weights(sets))) {
        let j_role = format!("JOINTS_{sets} of {what}");
        let w_role = format!("WEIGHTS_{sets} of {what}");
        if j_acc.dimensions() != Dimensions::Vec4
            || !matches!(j_acc.data_type(), DataType::U8 | DataType::U16)
            || j_acc.normalized()
        {
            return Err(StageError::file(
                path,
                format!(
                    "accessor {} ({j_role}) is {:?} of {:?}; expected Vec4 of unsigned 8/16-bit integers",
                    j_acc.index(),
                    j_acc.dimensions(),
                    j_acc.data_type()
                ),
            ));
        }
        let wt = w_acc.data_type();
        if w_acc.dimensions() != Dimensions::Vec4
            || !(wt == DataType::F32 || (w_acc.normalized() && matches!(wt, DataType::U8 | DataType::U16)))
        {
            return Err(StageError::file(
                path,
                format!(
                    "accessor {} ({w_role}) is {:?} of {wt:?}; expected Vec4 of float or normalized unsigned 8/16-bit \
                     integers",
                    w_acc.index(),
                    w_acc.dimensions()
                ),
            ));
        }
        for (acc, role) in [(&j_acc, &j_role), (&w_acc, &w_role)] {
            if acc.count() != n {
                return Err(StageError::file(
                    path,
                    format!("accessor {} ({role}) has {} elements for {n} vertices", acc.index(), acc.count()),
                ));
            }
            check_viewless(path, acc, role, limits.viewless)?;
        }
        let js = read_rows::<4>(path, &j_acc, buffers)?;
        let ws = read_rows::<4>(path, &w_acc, buffers)?;
        for (v, (jv, wv)) in js.iter().zip(&ws).enumerate() {
            for (&j, &w) in jv.iter().zip(wv) {
                if !w.is_finite() {
                    return Err(StageError::file(
                        path,
                        format!("accessor {} ({w_role}): the weight of vertex {v} is {w}", w_acc.index()),
                    ));
                }
                if w == 0.0 {
                    continue;
                }
                let joint = joints.get(j as usize).ok_or_else(|| {
                    StageError::file(
                        path,
                        format!(
                            "accessor {} ({j_role}): vertex {v} uses joint {j} but the skin has {} joints",
                            j_acc.index(),
                            joints.len()
                        ),
                    )
                })?;
                matrices[v] += *joint * w;
                sums[v] += w;
            }
        }
        sets += 1;
    }
    if sets == 0 {
        return Err(StageError::file(path, format!("{what} is skinned but has no JOINTS_0 and WEIGHTS_0 attributes")));
    }
    let mut mirrored = 0usize;
    let placed = positions
        .iter()
        .zip(matrices.iter().zip(&sums))
        .map(|(&p, (m, &sum))| {
            let m = if sum != 0.0 { *m * (1.0 / sum) } else { *node_world };
            if m.determinant() < 0.0 {
                mirrored += 1;
            }
            m.transform_point3(p)
        })
        .collect();
    Ok((placed, mirrored * 2 > n))
}

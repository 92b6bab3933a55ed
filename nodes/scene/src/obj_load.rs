//! OBJ reading for `load_mesh`, through tobj on bytes the `Context` read.
//!
//! Only positions and faces matter here, so the text is first reduced to `v`, `f`, `o` and `g`
//! lines with face corners cut to their position index (`7/3/2` -> `7`): texture and normal
//! references can then never be out of range, `l`/`p` lines never become degenerate
//! triangles, and no material library is ever opened (the material loader returns nothing
//! anyway). Polygons are fan-triangulated by tobj; each `o`/`g` becomes one `MeshObject`.

use std::path::Path;

use glam::Vec3;
use regionink_core::{Context, MeshObject, Scene, StageError};

/// Parses OBJ `bytes` (the content of `path`) into a scene (not yet sanitised).
pub(crate) fn load_obj(ctx: &Context, path: &Path, bytes: &[u8]) -> Result<Scene, StageError> {
    let text = String::from_utf8_lossy(bytes);
    let reduced = reduce(&text);
    ctx.check_cancelled()?;
    // The struct update keeps this compiling if feature unification adds tobj options.
    #[allow(clippy::needless_update)]
    let options = tobj::LoadOptions {
        single_index: true,
        triangulate: true,
        ignore_points: true,
        ignore_lines: true,
        ..Default::default()
    };
    let mut reader = std::io::Cursor::new(reduced.as_bytes());
    let (models, _materials) = tobj::load_obj_buf(&mut reader, &options, |_| Ok((Vec::new(), Default::default())))
        .map_err(|e| StageError::file(path, format!("invalid OBJ: {e}")))?;
    let mut objects = Vec::with_capacity(models.len());
    for (i, model) in models.into_iter().enumerate() {
        let mesh = model.mesh;
        let positions: Vec<Vec3> = mesh.positions.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])).collect();
        let triangles: Vec<[u32; 3]> = mesh.indices.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let name =
            if model.name.is_empty() || model.name == "unnamed_object" { format!("object{i}") } else { model.name };
        objects.push(MeshObject { name, positions, triangles });
    }
    Ok(Scene { objects, cameras: Vec::new() })
}

/// Keeps the lines tobj needs for geometry, with face corners cut to their position index.
fn reduce(text: &str) -> String {
    let mut out = String::with_capacity(text.len() / 2);
    for line in text.lines() {
        let line = line.trim_start();
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => {
                // Keep x y z only (vertex colours are not needed).
                out.push('v');
                for w in words.take(3) {
                    out.push(' ');
                    out.push_str(w);
                }
                out.push('\n');
            }
            Some("f") => {
                out.push('f');
                for w in words {
                    out.push(' ');
                    out.push_str(w.split('/').next().unwrap_or(w));
                }
                out.push('\n');
            }
            Some("o") | Some("g") => {
                out.push_str(line);
                out.push('\n');
            }
            _ => {}
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(text: &str) -> Result<Scene, StageError> {
        let dir = tempfile::tempdir().unwrap();
        let ctx = Context::detached("t", dir.path());
        load_obj(&ctx, Path::new("m.obj"), text.as_bytes())
    }

    #[test]
    fn reduce_cuts_corners_and_drops_other_lines() {
        let r = reduce(
            "# c\nmtllib a.mtl\nv 1 2 3 0.5 0.5 0.5\nvt 0 0\nvn 0 0 1\nusemtl x\nf 1/1/1 2//1 3/2\nl 1 2\no box\n",
        );
        assert_eq!(r, "v 1 2 3\nf 1 2 3\no box\n");
    }

    #[test]
    fn groups_become_objects_and_quads_triangulate() {
        let s = load("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\ng a\nf 1 2 3 4\ng b\nf -4 -3 -2\nl 1 3\n").unwrap();
        assert_eq!(s.objects.len(), 2);
        assert_eq!(s.objects[0].name, "a");
        assert_eq!(s.objects[0].triangles.len(), 2);
        assert_eq!(s.objects[1].triangles.len(), 1);
        assert_eq!(s.objects[1].positions.len(), 3);
    }

    #[test]
    fn out_of_range_indices_are_errors_naming_the_file() {
        for bad in ["f 1 2 9", "f 0 1 2", "f -9 1 2", "f 1 2 x", "f 1 2 99999999999999999999999"] {
            let e = load(&format!("v 0 0 0\nv 1 0 0\nv 0 1 0\n{bad}\n")).unwrap_err();
            assert!(e.message.starts_with("m.obj: invalid OBJ"), "{bad}: {}", e.message);
        }
    }
}

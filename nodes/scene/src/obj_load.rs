//! OBJ reading for `load_mesh`, through tobj on bytes the `Context` read.
//!
//! Only positions and faces matter here, so the text is first reduced to `v`, `f`, `o` and `g`
//! lines with face corners cut to their position index (`7/3/2` -> `7`): texture and normal
//! references can then never be out of range (tobj never sees them), and `l`/`p` lines never
//! become degenerate triangles. Polygons are fan-triangulated by tobj; each `o`/`g` becomes one
//! `MeshObject`. Materials (`mtllib`, `usemtl`, `vt`) are read by `obj_materials` and laid
//! onto tobj's triangles afterwards, only when the file names a material library.
//!
//! The same pass checks every line it keeps exactly as tobj would judge the reduced text, so
//! that a bad file is an error naming `file:line:column` (tobj's own errors name no line) and
//! no file tobj accepts is rejected:
//!
//! - a `v` line needs three numbers;
//! - a face corner needs an integer position index (`f /2 ...` has none);
//! - in a face of 3 or more corners (tobj ignores faces of 1 or 2 corners, so their indices
//!   are only parsed), index 0 is invalid, a negative index `-k` counts back from the vertices
//!   defined *before its line* (so `k` may be at most their number), and a positive index `k`
//!   is resolved when the face's object or group ends (the next `o`/`g` line after a face, or
//!   the end of the file), as tobj does: it may name a vertex defined later in the file, up to
//!   that point.

use std::path::Path;

use glam::Vec3;
use regionink_core::{Context, MeshObject, Scene, StageError};

/// Parses OBJ `bytes` (the content of `path`) into a scene (not yet sanitized).
pub(crate) fn load_obj(ctx: &Context, path: &Path, bytes: &[u8]) -> Result<Scene, StageError> {
    let text = String::from_utf8_lossy(bytes);
    let reduced = reduce(&text)
        .map_err(|e| StageError::new(format!("{}:{}:{}: {}", path.display(), e.line, e.column, e.message)))?;
    ctx.check_cancelled()?;
    let models = tobj_parse(&reduced).map_err(|e| StageError::file(path, format!("invalid OBJ: {e}")))?;
    let mut objects = Vec::with_capacity(models.len());
    for (i, model) in models.into_iter().enumerate() {
        let mesh = model.mesh;
        let positions: Vec<Vec3> = mesh.positions.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])).collect();
        let triangles: Vec<[u32; 3]> = mesh.indices.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let name =
            if model.name.is_empty() || model.name == "unnamed_object" { format!("object{i}") } else { model.name };
        objects.push(MeshObject { name, positions, triangles, rest: Vec::new(), ..Default::default() });
    }
    let mut scene = Scene { objects, cameras: Vec::new(), ..Default::default() };
    if let Some(surface) = crate::obj_materials::read_surface(ctx, path, &text)? {
        if surface.apply(&mut scene.objects).is_some() {
            scene.materials = surface.materials;
            scene.textures = surface.textures;
        } else {
            ctx.warn(format!(
                "{}: the faces' materials could not be matched to the triangles; drawn with the default material",
                path.display()
            ));
        }
    }
    Ok(scene)
}

/// tobj on the reduced text, with the options loading uses (and the property test checks).
fn tobj_parse(reduced: &str) -> Result<Vec<tobj::Model>, tobj::LoadError> {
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
    let (models, _materials) = tobj::load_obj_buf(&mut reader, &options, |_| Ok((Vec::new(), Default::default())))?;
    Ok(models)
}

/// A problem in the OBJ text: 1-based line and column (in characters), and what is wrong.
#[derive(Debug, PartialEq)]
struct Located {
    line: usize,
    column: usize,
    message: String,
}

/// The whitespace-separated words of `line` with their byte offsets (as `split_whitespace`).
fn words(line: &str) -> impl Iterator<Item = (usize, &str)> {
    let base = line.as_ptr() as usize;
    line.split(char::is_whitespace).filter(|w| !w.is_empty()).map(move |w| (w.as_ptr() as usize - base, w))
}

/// A problem at byte offset `at` of `line` (0-based line number `n`).
fn located(n: usize, line: &str, at: usize, message: String) -> Located {
    Located { line: n + 1, column: line[..at].chars().count() + 1, message }
}

/// The object or group being read: where it started and the largest positive face index seen
/// in it that was beyond the vertices defined at the time (checked when it ends).
#[derive(Default)]
struct Group {
    /// 0-based line the group's lines start at.
    start: usize,
    /// A face line was seen since `start` (tobj ends a group at `o`/`g` only then).
    has_faces: bool,
    /// The largest forward positive index, if any.
    forward: Option<u64>,
}

impl Group {
    /// Ends the group at 0-based line `end` (`None`: the end of the file) with `vertices`
    /// defined: a forward index still beyond them is an error at the first face naming one.
    fn end(&self, text: &str, end: Option<(usize, &str)>, vertices: u64) -> Result<(), Located> {
        if self.forward.is_none_or(|k| k <= vertices) {
            return Ok(());
        }
        let until = end.map_or(usize::MAX, |(n, _)| n);
        for (n, line) in text.lines().enumerate().skip(self.start).take(until - self.start) {
            let mut w = words(line);
            if w.next().map(|(_, w)| w) != Some("f") {
                continue;
            }
            let corners: Vec<(usize, &str)> = w.collect();
            if corners.len() < 3 {
                continue;
            }
            for (at, corner) in corners {
                let index = corner.split('/').next().unwrap_or(corner);
                if index.parse::<isize>().is_ok_and(|k| k > 0 && k as u64 > vertices) {
                    let why = match end {
                        None => format!("the file defines only {vertices} vertices"),
                        Some((e, l)) => format!(
                            "only {vertices} vertices are defined before line {} (`{}`), which ends this face's group",
                            e + 1,
                            l.trim()
                        ),
                    };
                    return Err(located(n, line, at, format!("face index {index} is out of range: {why}")));
                }
            }
        }
        Ok(()) // not reached: `forward` came from one of these faces
    }
}

/// Keeps the lines tobj needs for geometry, with face corners cut to their position index,
/// checking each as tobj will (see the module documentation).
fn reduce(text: &str) -> Result<String, Located> {
    let mut out = String::with_capacity(text.len() / 2);
    let mut vertices = 0u64;
    let mut group = Group::default();
    let mut corners: Vec<(usize, &str, isize)> = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let mut w = words(line);
        let Some((first_at, first)) = w.next() else { continue };
        match first {
            "v" => {
                // Keep x y z only (vertex colours are not needed).
                out.push('v');
                let mut found = 0;
                for (at, x) in w.take(3) {
                    if x.parse::<f64>().is_err() {
                        return Err(located(n, line, at, format!("vertex coordinate `{x}` is not a number")));
                    }
                    out.push(' ');
                    out.push_str(x);
                    found += 1;
                }
                if found < 3 {
                    return Err(located(
                        n,
                        line,
                        first_at,
                        format!("a vertex needs 3 coordinates (x y z), this one has {found}"),
                    ));
                }
                out.push('\n');
                vertices += 1;
            }
            "f" => {
                corners.clear();
                for (at, corner) in w {
                    let index = corner.split('/').next().unwrap_or(corner);
                    if index.is_empty() {
                        return Err(located(n, line, at, format!("face corner `{corner}` has no vertex index")));
                    }
                    let k = index.parse::<isize>().map_err(|e| {
                        let what = match e.kind() {
                            std::num::IntErrorKind::PosOverflow | std::num::IntErrorKind::NegOverflow => {
                                format!("face index {index} is too large")
                            }
                            _ => format!("face index `{index}` is not an integer"),
                        };
                        located(n, line, at, what)
                    })?;
                    corners.push((at, index, k));
                }
                if corners.is_empty() {
                    return Err(located(n, line, first_at, "a face needs vertices: this `f` line has none".into()));
                }
                // tobj ignores faces of 1 or 2 corners (points, lines): their indices are not resolved.
                if corners.len() >= 3 {
                    for &(at, index, k) in &corners {
                        if k == 0 {
                            return Err(located(
                                n,
                                line,
                                at,
                                "face index 0 is invalid: OBJ indices start at 1 (negative ones count back from the last vertex)"
                                    .into(),
                            ));
                        }
                        if k < 0 && k.unsigned_abs() as u64 > vertices {
                            return Err(located(
                                n,
                                line,
                                at,
                                format!(
                                    "face index {index} is out of range: only {vertices} vertices are defined before this line"
                                ),
                            ));
                        }
                        if k > 0 && k as u64 > vertices {
                            group.forward = Some(group.forward.unwrap_or(0).max(k as u64));
                        }
                    }
                }
                group.has_faces = true;
                out.push('f');
                for &(_, index, _) in &corners {
                    out.push(' ');
                    out.push_str(index);
                }
                out.push('\n');
            }
            "o" | "g" => {
                // tobj ends the current group here only if it has a face.
                if group.has_faces {
                    group.end(text, Some((n, line)), vertices)?;
                    group = Group { start: n + 1, ..Group::default() };
                }
                out.push_str(line.trim_start());
                out.push('\n');
            }
            _ => {}
        }
    }
    group.end(text, None, vertices)?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(text: &str) -> Result<Scene, StageError> {
        let dir = tempfile::tempdir().unwrap();
        let ctx = Context::detached("t", dir.path());
        load_obj(&ctx, Path::new("m.obj"), text.as_bytes())
    }

    fn err(text: &str) -> String {
        load(text).err().unwrap_or_else(|| panic!("{text:?} should fail")).message
    }

    const TRI: &str = "v 0 0 0\nv 1 0 0\nv 0 1 0\n";

    #[test]
    fn reduce_cuts_corners_and_drops_other_lines() {
        let r = reduce(
            "# c\nmtllib a.mtl\nv 1 2 3 0.5 0.5 0.5\nv 0 0 0\n  v 1 1 1\nvt 0 0\nvn 0 0 1\nusemtl x\nf 1/1/1 2//1 3/2\nl 1 2\no box\n",
        )
        .unwrap();
        assert_eq!(r, "v 1 2 3\nv 0 0 0\nv 1 1 1\nf 1 2 3\no box\n");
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
    fn index_errors_name_the_line_and_column() {
        let cases = [
            ("f 1 2 99", "m.obj:4:7: face index 99 is out of range: the file defines only 3 vertices"),
            ("f 1 2 9", "m.obj:4:7: face index 9 is out of range: the file defines only 3 vertices"),
            ("f -5 1 2", "m.obj:4:3: face index -5 is out of range: only 3 vertices are defined before this line"),
            ("f -1 -2 -7", "m.obj:4:9: face index -7 is out of range: only 3 vertices are defined before this line"),
            (
                "f 0 1 2",
                "m.obj:4:3: face index 0 is invalid: OBJ indices start at 1 (negative ones count back from the last vertex)",
            ),
            ("f 1 2 x", "m.obj:4:7: face index `x` is not an integer"),
            ("f 1 2 1.5/1", "m.obj:4:7: face index `1.5` is not an integer"),
            ("f 1 2 99999999999999999999999", "m.obj:4:7: face index 99999999999999999999999 is too large"),
            ("\tf  1/1/1  2/2/2  9/3/3", "m.obj:4:19: face index 9 is out of range: the file defines only 3 vertices"),
            ("f /1 2 3", "m.obj:4:3: face corner `/1` has no vertex index"),
            ("f", "m.obj:4:1: a face needs vertices: this `f` line has none"),
        ];
        for (bad, want) in cases {
            assert_eq!(err(&format!("{TRI}{bad}\n")), want, "{bad}");
        }
        // Vertex lines are checked too.
        assert_eq!(err("v 0 0 0\nv 1 0\n"), "m.obj:2:1: a vertex needs 3 coordinates (x y z), this one has 2");
        assert_eq!(err("v 0 0 0\nv 1 y 0 1 1 1\n"), "m.obj:2:5: vertex coordinate `y` is not a number");
        // Columns count characters, not bytes; CRLF line ends change nothing.
        assert_eq!(
            err("# é\r\nv 0 0 0\r\nv 1 0 0\r\nv 0 1 0\r\ng é\r\nf  1 2 é\r\n"),
            "m.obj:6:8: face index `é` is not an integer"
        );
    }

    /// A positive index may name a vertex defined later, up to the end of the face's object or
    /// group (tobj resolves them there); past it, the error says where the group ended.
    #[test]
    fn forward_indices_resolve_at_the_end_of_their_group() {
        let s = load("v 0 0 0\nv 1 0 0\nf 1 2 3\nv 0 1 0\n").unwrap();
        assert_eq!(s.objects[0].triangles.len(), 1);
        let s = load("g a\nv 0 0 0\nv 1 0 0\nf 1 2 3\nv 0 1 0\ng b\nf 1 2 3\n").unwrap();
        assert_eq!(s.objects.len(), 2);
        // An `o`/`g` line with no face before it (since the last group ended) ends nothing.
        let s = load("v 0 0 0\ng a\nv 1 0 0\nf 1 2 3\nv 0 1 0\n").unwrap();
        assert_eq!(s.objects[0].triangles.len(), 1);
        assert_eq!(
            err("v 0 0 0\nv 1 0 0\nf 1 2 3\nf 1 2 3 4\ng b\nv 0 1 0\nv 1 1 0\n"),
            "m.obj:3:7: face index 3 is out of range: only 2 vertices are defined before line 5 (`g b`), which ends this face's group"
        );
        // The first offending face of the group is named, not the one with the largest index.
        assert_eq!(
            err(&format!("{TRI}f 1 2 3\nf 1 2 9\nf 1 2 99\nf 1 2 3\n")),
            "m.obj:5:7: face index 9 is out of range: the file defines only 3 vertices"
        );
    }

    /// Faces of 1 or 2 corners are ignored by tobj (points and lines): their indices are only
    /// parsed, never resolved, so a bad one is no error. Texture and normal indices are cut off.
    #[test]
    fn what_tobj_accepts_is_still_accepted() {
        let s = load(&format!("{TRI}f 1 99\nf 0\nf -9 2\nf 1/9/9 2/99 3//-7\n")).unwrap();
        assert_eq!(s.objects[0].triangles.len(), 1);
        let e = err(&format!("{TRI}f 1 x\n"));
        assert_eq!(e, "m.obj:4:5: face index `x` is not an integer");
    }

    /// The reduction as it was before the checks: tobj's verdict on it is the reference.
    fn unchecked_reduce(text: &str) -> String {
        let mut out = String::new();
        for line in text.lines() {
            let line = line.trim_start();
            let mut words = line.split_whitespace();
            match words.next() {
                Some("v") => {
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

    fn tobj_accepts(reduced: &str) -> bool {
        tobj_parse(reduced).is_ok()
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig { cases: 2000, failure_persistence: None, ..Default::default() })]
        /// The checks reject exactly what tobj rejects (a corner with an empty position index,
        /// which the reduction used to drop silently, aside), and keep the same text otherwise.
        #[test]
        fn the_checks_agree_with_tobj(lines in proptest::collection::vec(
            proptest::prop_oneof![
                3 => "v( -?[0-9]| x| nan){0,4}",
                5 => "f( (-?[0-9]|99|0|x|)(/[0-9]?(/[0-9])?)?){0,5}",
                1 => "(o|g)( [ab])?",
                1 => "(vt 0 0|vn 0 0 1|l 1 2|# c|)",
            ],
            0..12,
        )) {
            let text = lines.join("\n");
            let unchecked = unchecked_reduce(&text);
            match reduce(&text) {
                Ok(r) => {
                    proptest::prop_assert_eq!(&r, &unchecked);
                    proptest::prop_assert!(tobj_accepts(&r), "tobj rejects what the checks passed:\n{}", text);
                }
                Err(e) => proptest::prop_assert!(
                    e.message.contains("has no vertex index") || !tobj_accepts(&unchecked),
                    "rejected ({:?}) but tobj accepts:\n{}", e, text
                ),
            }
        }
    }
}

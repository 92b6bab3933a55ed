//! Chaining visible pieces into polylines.
//!
//! Pieces join only at mesh vertices (an end that is the edge's own vertex, unclipped and
//! visible up to it) where exactly two pieces of the same object and the same kind meet:
//! degree-2 vertices. A vertex where one piece ends, or three or more meet (a junction), ends
//! every chain there; so do split points (visibility changes, the frame). Chaining therefore
//! never joins different objects or kinds.
//!
//! Order is deterministic: the input pieces come sorted by (object, kind, edge); open chains are
//! started, in that order, from the first piece with a free end, walking away from it; the
//! pieces left are closed loops, each started at its first piece in its `a -> b` direction.
//! Polylines shorter than `min_length` pixels are dropped last, so a long chain of tiny edges
//! survives while an isolated speck does not.

use glam::DVec3;
use regionink_core::{LineKind, LineVertex, MeshEdge, Polyline};

use crate::segments::{End, Piece};

/// A visible piece with what it belongs to.
#[derive(Clone, Copy, Debug)]
pub struct Tagged {
    /// Object index.
    pub object: u32,
    /// Line kind.
    pub kind: LineKind,
    /// The mesh edge (welded indices).
    pub edge: MeshEdge,
    /// Geometry.
    pub piece: Piece,
}

const FREE: u32 = u32::MAX;

/// Chains `pieces` (sorted by object, kind, edge) into polylines; `depth` maps a camera depth to
/// normalized depth.
pub fn chain(pieces: &[Tagged], min_length: f64, depth: &dyn Fn(f64) -> f32) -> Vec<Polyline> {
    // link[2 i + e]: the (piece, end) joined to end e of piece i, packed as 2 q + f, or FREE.
    let mut link = vec![FREE; pieces.len() * 2];
    let mut ends: Vec<(u32, LineKind, u32, u32)> = Vec::new();
    for (i, t) in pieces.iter().enumerate() {
        for e in 0..2 {
            if let Some(v) = t.piece.ends[e].vertex {
                ends.push((t.object, t.kind, v, (2 * i + e) as u32));
            }
        }
    }
    ends.sort_unstable();
    let mut i = 0;
    while i < ends.len() {
        let mut j = i + 1;
        while j < ends.len() && ends[j].0 == ends[i].0 && ends[j].1 == ends[i].1 && ends[j].2 == ends[i].2 {
            j += 1;
        }
        if j - i == 2 {
            let (x, y) = (ends[i].3, ends[i + 1].3);
            link[x as usize] = y;
            link[y as usize] = x;
        }
        i = j;
    }
    let mut visited = vec![false; pieces.len()];
    let mut out = Vec::new();
    let vertex = |t: &Tagged, end: &End| LineVertex {
        pos: end.pos,
        point: to_f32(end.point),
        depth: depth(end.z),
        edge: t.edge,
        object: t.object,
        // Placed by `extract` once the polylines are chained.
        rest: to_f32(end.point),
    };
    let walk = |start: usize, enter: usize, visited: &mut Vec<bool>| {
        let first = &pieces[start];
        let mut vertices = vec![vertex(first, &first.piece.ends[enter])];
        let (mut cur, mut entry) = (start, enter);
        let mut closed = false;
        loop {
            visited[cur] = true;
            let exit = 1 - entry;
            let t = &pieces[cur];
            vertices.push(vertex(t, &t.piece.ends[exit]));
            let next = link[2 * cur + exit];
            if next == FREE {
                break;
            }
            let (q, f) = ((next / 2) as usize, (next % 2) as usize);
            if q == start && f == enter {
                // The closing segment ends at the first vertex: that vertex takes its edge.
                closed = true;
                if let Some(last) = vertices.pop() {
                    vertices[0].edge = last.edge;
                }
                break;
            }
            if visited[q] {
                break;
            }
            cur = q;
            entry = f;
        }
        Polyline { kind: first.kind, object: first.object, closed: closed && vertices.len() > 2, vertices }
    };
    for i in 0..pieces.len() {
        if visited[i] {
            continue;
        }
        if link[2 * i] == FREE {
            out.push(walk(i, 0, &mut visited));
        } else if link[2 * i + 1] == FREE {
            out.push(walk(i, 1, &mut visited));
        }
    }
    for i in 0..pieces.len() {
        if !visited[i] {
            out.push(walk(i, 0, &mut visited));
        }
    }
    out.retain(|p| p.vertices.len() >= 2 && p.length_px() >= min_length);
    out
}

fn to_f32(p: DVec3) -> glam::Vec3 {
    p.as_vec3()
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::DVec2;

    fn piece(object: u32, kind: LineKind, a: u32, b: u32, pa: (f64, f64), pb: (f64, f64)) -> Tagged {
        let end =
            |v: u32, p: (f64, f64)| End { pos: DVec2::new(p.0, p.1), point: DVec3::ZERO, z: 1.0, vertex: Some(v) };
        Tagged { object, kind, edge: MeshEdge { a, b }, piece: Piece { ends: [end(a, pa), end(b, pb)] } }
    }

    #[test]
    fn chains_at_degree_two_and_stops_at_junctions_kinds_and_objects() {
        let c = LineKind::Contour;
        let pieces = vec![
            piece(0, c, 0, 1, (0.0, 0.0), (1.0, 0.0)),
            piece(0, c, 1, 2, (1.0, 0.0), (2.0, 0.0)),
            // vertex 2 has degree 3: a junction
            piece(0, c, 2, 3, (2.0, 0.0), (3.0, 0.0)),
            piece(0, c, 2, 4, (2.0, 0.0), (2.0, 1.0)),
            // same vertex ids, other kind and other object: never joined
            piece(0, LineKind::Crease, 3, 9, (3.0, 0.0), (4.0, 0.0)),
            piece(1, c, 3, 9, (3.0, 0.0), (4.0, 0.0)),
        ];
        let lines = chain(&pieces, 0.0, &|_| 0.5);
        let lens: Vec<usize> = lines.iter().map(|p| p.vertices.len()).collect();
        assert_eq!(lens, vec![3, 2, 2, 2, 2], "{lines:?}");
        assert!(lines.iter().all(|p| !p.closed));
        assert_eq!(lines[0].vertices[2].edge, MeshEdge { a: 1, b: 2 });
    }

    #[test]
    fn a_loop_is_closed_and_short_lines_are_dropped() {
        let c = LineKind::Boundary;
        let pieces = vec![
            piece(0, c, 0, 1, (0.0, 0.0), (10.0, 0.0)),
            piece(0, c, 1, 2, (10.0, 0.0), (10.0, 10.0)),
            piece(0, c, 0, 2, (0.0, 0.0), (10.0, 10.0)),
            piece(0, c, 5, 6, (20.0, 0.0), (20.1, 0.0)),
        ];
        let lines = chain(&pieces, 0.5, &|_| 0.5);
        assert_eq!(lines.len(), 1);
        assert!(lines[0].closed && lines[0].vertices.len() == 3);
        assert!((lines[0].length_px() - (20.0 + 200f64.sqrt())).abs() < 1e-9);
    }
}

//! Cache keys.
//!
//! A node's **pre-key** hashes what it is before it runs: its stage name and version, its
//! canonical parameters (and the frame and fps when its stage reads the time), the graph's folder (relative paths name other files elsewhere) and, for
//! each input, the **content hash** of the output it reads (and, for a node that reads
//! keyframes, each keyframe's frame and key). The manifest stored under the
//! pre-key lists the files the node read last time; the pre-key and those files' current
//! hashes give its full **key**, under which its outputs are cached.
//!
//! Because inputs enter by content and not by their producers' keys, a node that re-runs and
//! gives byte-identical outputs leaves every key downstream as it was, so nothing downstream
//! re-runs (salsa's "backdating", the early cutoff of build systems).

use std::collections::BTreeMap;
use std::sync::Arc;

use regionink_core::{FileRecord, Hash, Keyframe, Outputs, Value};

use crate::graph::{Graph, Node};

/// A node's pre-key, given the content hash of each of its inputs (`None` while one is unknown).
pub fn prekey(
    graph: &Graph,
    node: &Node,
    keyframes: Option<&Result<Vec<Arc<Keyframe>>, String>>,
    input_hash: impl Fn(usize, &str) -> Option<Hash>,
) -> Option<Hash> {
    let mut h = blake3::Hasher::new();
    h.update(b"regionink-prekey-v2\0");
    h.update(&regionink_core::VALUE_SCHEMA.to_le_bytes());
    h.update(graph.base_dir.to_string_lossy().as_bytes());
    h.update(&[0]);
    h.update(node.stage.name().as_bytes());
    h.update(&[0]);
    h.update(&node.stage.version().to_le_bytes());
    h.update(node.params.canonical().as_bytes());
    h.update(&[0]);
    // A stage that samples an animation gives other outputs at another time.
    if node.stage.reads_time(&node.params) {
        h.update(b"time\0");
        h.update(&graph.frame.frame.to_le_bytes());
        h.update(&graph.frame.fps.to_le_bytes());
    }
    match keyframes {
        None => {}
        Some(Ok(keyframes)) => {
            for k in keyframes {
                h.update(b"keyframe\0");
                h.update(&k.frame.to_le_bytes());
                h.update(&k.key);
            }
        }
        Some(Err(why)) => {
            h.update(b"keyframe failed\0");
            h.update(why.as_bytes());
        }
    }
    for inp in &node.inputs {
        let content = input_hash(inp.source, &inp.source_port)?;
        h.update(inp.port.as_bytes());
        h.update(&[0]);
        h.update(&content);
    }
    Some(*h.finalize().as_bytes())
}

/// A node's key: its pre-key and the files it read, with their content hashes.
pub fn full_key(prekey: &Hash, reads: &[FileRecord]) -> Hash {
    let mut h = blake3::Hasher::new();
    h.update(b"regionink-key-v1\0");
    h.update(prekey);
    for r in reads {
        h.update(r.path.to_string_lossy().as_bytes());
        h.update(&[0]);
        h.update(&r.hash);
    }
    *h.finalize().as_bytes()
}

/// The content hash of each output: blake3 over the value's serialized bytes, streamed (no copy).
pub fn port_hashes(outputs: &Outputs) -> Result<BTreeMap<String, Hash>, String> {
    outputs.iter().map(|(port, value)| Ok((port.clone(), value_hash(value)?))).collect()
}

fn value_hash(value: &Value) -> Result<Hash, String> {
    let mut h = blake3::Hasher::new();
    h.update(b"regionink-value-v1\0");
    // postcard writes a few bytes at a time; the buffer hands blake3 large blocks (which it
    // hashes several times faster), and a raster's bytes in one piece (`regionink_core::pod`),
    // which it hashes on every thread.
    let mut buffered = std::io::BufWriter::with_capacity(1 << 16, ParallelHasher(&mut h));
    postcard::to_io(value, &mut buffered).map_err(|e| format!("cannot hash an output: {e}"))?;
    buffered.into_inner().map_err(|e| format!("cannot hash an output: {}", e.error()))?;
    Ok(*h.finalize().as_bytes())
}

/// A blake3 writer that hashes large writes with `update_rayon` (the same hash as `update`).
struct ParallelHasher<'a>(&'a mut blake3::Hasher);

impl std::io::Write for ParallelHasher<'_> {
    fn write(&mut self, bytes: &[u8]) -> std::io::Result<usize> {
        // Below this, splitting the work costs more than it gains (blake3's own advice: 128 KiB).
        if bytes.len() >= 1 << 17 {
            self.0.update_rayon(bytes);
        } else {
            self.0.update(bytes);
        }
        Ok(bytes.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

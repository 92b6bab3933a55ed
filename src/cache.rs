//! The node cache: in memory (for watch mode) and on disk (for repeated runs).
//!
//! Three kinds of record, each keyed by a 32-byte hash:
//! - a **manifest**, keyed by a node's *pre-key* (stage, version, parameters, input keys):
//!   the files the node read last time. Re-hashing those files gives the node's full key
//!   without running it.
//! - an entry's **meta**, keyed by the full key: the report summary, warnings, and the files a
//!   sink wrote (a cached sink is only a hit while those files are unchanged).
//! - an entry's **values**, keyed by the full key: the node's outputs.
//!
//! On disk every record is one file, framed as `magic, kind, format version, payload length,
//! blake3(kind, key, payload), payload`, written atomically (temp file + rename). A record whose frame or
//! checksum does not match is reported as [`Corrupt`], deleted by the caller and recomputed.
//! Values are postcard, compressed with LZ4.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use regionink_core::context::{sweep_stale_temp_files, write_atomic};
use regionink_core::{FileRecord, Hash, Outputs, hex};
use serde::{Deserialize, Serialize};

const MAGIC: &[u8; 8] = b"RINKCACH";
const FORMAT: u32 = 1;
const HEADER: usize = 8 + 1 + 4 + 8 + 32;

/// The files a node read, recorded under its pre-key.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Manifest {
    /// Files read and their content hashes at the time.
    pub reads: Vec<FileRecord>,
}

/// What the report needs of a cached node without loading its values.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EntryMeta {
    /// The report summary, as JSON text.
    pub summary_json: String,
    /// Warnings the run gave.
    pub warnings: Vec<String>,
    /// Files the node wrote (sinks).
    pub writes: Vec<FileRecord>,
    /// Whether the node has outputs (a values record exists).
    pub has_values: bool,
    /// Seconds the node took when it ran.
    pub seconds: f64,
}

/// A cache record whose frame or checksum is wrong.
#[derive(Debug)]
pub struct Corrupt {
    /// The record's file.
    pub path: PathBuf,
    /// What is wrong.
    pub reason: String,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Kind {
    Manifest = 1,
    Meta = 2,
    Values = 3,
}

impl Kind {
    fn dir(self) -> &'static str {
        match self {
            Kind::Manifest => "manifests",
            Kind::Meta => "meta",
            Kind::Values => "values",
        }
    }
}

/// The on-disk cache in one folder.
#[derive(Clone, Debug)]
pub struct DiskCache {
    root: PathBuf,
}

impl DiskCache {
    /// Opens (creating) a cache folder and removes temp files left by interrupted writes (old
    /// enough not to belong to a write still in progress in another process).
    pub fn open(root: &Path) -> std::io::Result<Self> {
        let root = root.join("v1");
        for kind in [Kind::Manifest, Kind::Meta, Kind::Values] {
            let dir = root.join(kind.dir());
            std::fs::create_dir_all(&dir)?;
            sweep_stale_temp_files(&dir);
        }
        Ok(Self { root })
    }

    /// The cache folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    fn path(&self, kind: Kind, key: &Hash) -> PathBuf {
        self.root.join(kind.dir()).join(hex(key))
    }

    fn write(&self, kind: Kind, key: &Hash, payload: &[u8]) -> std::io::Result<()> {
        let mut bytes = Vec::with_capacity(HEADER + payload.len());
        bytes.extend_from_slice(MAGIC);
        bytes.push(kind as u8);
        bytes.extend_from_slice(&FORMAT.to_le_bytes());
        bytes.extend_from_slice(&(payload.len() as u64).to_le_bytes());
        bytes.extend_from_slice(&record_checksum(kind, key, payload));
        bytes.extend_from_slice(payload);
        write_atomic(&self.path(kind, key), &bytes)
    }

    fn read(&self, kind: Kind, key: &Hash) -> Result<Option<Vec<u8>>, Corrupt> {
        let path = self.path(kind, key);
        let bytes = match std::fs::read(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(Corrupt { path, reason: e.to_string() }),
        };
        let bad = |reason: &str| Err(Corrupt { path: path.clone(), reason: reason.into() });
        let magic_len = bytes.len().min(MAGIC.len());
        if bytes[..magic_len] != MAGIC[..magic_len] {
            return bad("not a cache record (bad header)");
        }
        if bytes.len() < HEADER {
            return bad("truncated");
        }
        if bytes[8] != kind as u8 || bytes[9..13] != FORMAT.to_le_bytes() {
            return bad("wrong record kind or format version");
        }
        let len = u64::from_le_bytes(bytes[13..21].try_into().expect("8 bytes")) as usize;
        let payload = &bytes[HEADER..];
        if payload.len() != len {
            return bad("truncated");
        }
        if record_checksum(kind, key, payload)[..] != bytes[21..53] {
            return bad("checksum mismatch");
        }
        Ok(Some(payload.to_vec()))
    }

    /// Deletes a record (after it was found corrupt).
    pub fn discard(&self, corrupt: &Corrupt) {
        let _ = std::fs::remove_file(&corrupt.path);
    }

    /// The manifest stored under a pre-key.
    pub fn manifest(&self, prekey: &Hash) -> Result<Option<Manifest>, Corrupt> {
        decode(self, Kind::Manifest, prekey, |b| postcard::from_bytes(b).map_err(|e| e.to_string()))
    }

    /// Stores a manifest.
    pub fn put_manifest(&self, prekey: &Hash, manifest: &Manifest) -> std::io::Result<()> {
        self.write(Kind::Manifest, prekey, &postcard::to_stdvec(manifest).map_err(std::io::Error::other)?)
    }

    /// The meta of an entry.
    pub fn meta(&self, key: &Hash) -> Result<Option<EntryMeta>, Corrupt> {
        decode(self, Kind::Meta, key, |b| postcard::from_bytes(b).map_err(|e| e.to_string()))
    }

    /// Deletes an entry's values record (found not to fit its node).
    pub fn discard_values(&self, key: &Hash) {
        let _ = std::fs::remove_file(self.path(Kind::Values, key));
    }

    /// Whether the values record of an entry exists (not whether it is intact).
    pub fn has_values(&self, key: &Hash) -> bool {
        self.path(Kind::Values, key).is_file()
    }

    /// The values of an entry.
    pub fn values(&self, key: &Hash) -> Result<Option<Outputs>, Corrupt> {
        decode(self, Kind::Values, key, |b| {
            let raw = lz4_flex::decompress_size_prepended(b).map_err(|e| e.to_string())?;
            postcard::from_bytes(&raw).map_err(|e| e.to_string())
        })
    }

    /// Stores an entry: values first, then meta, so a meta never points at missing values.
    pub fn put_entry(&self, key: &Hash, meta: &EntryMeta, values: &Outputs) -> std::io::Result<()> {
        if meta.has_values {
            let raw = postcard::to_stdvec(values).map_err(std::io::Error::other)?;
            self.write(Kind::Values, key, &lz4_flex::compress_prepend_size(&raw))?;
        }
        self.write(Kind::Meta, key, &postcard::to_stdvec(meta).map_err(std::io::Error::other)?)
    }
}

/// The checksum of a record: its payload, bound to its kind and key, so a record copied or
/// renamed onto another key does not pass as that key's.
fn record_checksum(kind: Kind, key: &Hash, payload: &[u8]) -> Hash {
    let mut h = blake3::Hasher::new();
    h.update(&[kind as u8]);
    h.update(key);
    h.update(payload);
    *h.finalize().as_bytes()
}

fn decode<T>(
    cache: &DiskCache,
    kind: Kind,
    key: &Hash,
    f: impl FnOnce(&[u8]) -> Result<T, String>,
) -> Result<Option<T>, Corrupt> {
    match cache.read(kind, key)? {
        None => Ok(None),
        Some(bytes) => f(&bytes)
            .map(Some)
            .map_err(|reason| Corrupt { path: cache.path(kind, key), reason: format!("cannot decode: {reason}") }),
    }
}

/// An in-memory entry.
#[derive(Clone)]
pub struct MemEntry {
    /// Its meta.
    pub meta: EntryMeta,
    /// Its values, once computed or loaded.
    pub values: Option<std::sync::Arc<Outputs>>,
    /// The run generation that last used it.
    pub last_used: u64,
}

/// The in-memory cache that lives as long as the engine (watch mode keeps it across runs).
#[derive(Default)]
pub struct MemoryCache {
    /// Manifests by pre-key.
    pub manifests: HashMap<Hash, Manifest>,
    /// Entries by key.
    pub entries: HashMap<Hash, MemEntry>,
}

impl MemoryCache {
    /// Drops entries not used in the last `keep` generations (typst's `evict(10)`).
    pub fn evict(&mut self, generation: u64, keep: u64) {
        self.entries.retain(|_, e| e.last_used + keep >= generation);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use regionink_core::{Value, hash_bytes};

    #[test]
    fn records_round_trip_and_damage_is_detected() {
        let dir = tempfile::tempdir().unwrap();
        let cache = DiskCache::open(dir.path()).unwrap();
        let key = hash_bytes(b"k");
        let mut values = Outputs::new();
        values.insert("data".into(), Value::Data(std::sync::Arc::new(serde_json::json!({"a": [1, 2.5]}))));
        let meta = EntryMeta { summary_json: "{}".into(), has_values: true, seconds: 1.5, ..Default::default() };
        cache.put_entry(&key, &meta, &values).unwrap();
        assert_eq!(cache.meta(&key).unwrap().unwrap(), meta);
        let back = cache.values(&key).unwrap().unwrap();
        assert_eq!(back["data"].as_data().unwrap()["a"][1], 2.5);

        // A flipped byte and a truncation are both detected.
        let path = cache.path(Kind::Values, &key);
        let mut bytes = std::fs::read(&path).unwrap();
        let last = bytes.len() - 1;
        bytes[last] ^= 0x40;
        std::fs::write(&path, &bytes).unwrap();
        let err = cache.values(&key).unwrap_err();
        assert!(err.reason.contains("checksum"), "{}", err.reason);
        std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        assert!(cache.values(&key).unwrap_err().reason.contains("truncated"));
        std::fs::write(&path, b"junk").unwrap();
        assert!(cache.values(&key).is_err());
        cache.discard(&cache.values(&key).unwrap_err());
        assert!(cache.values(&key).unwrap().is_none());
    }
}

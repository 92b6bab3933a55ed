//! The disk cache: the records that let a later run reuse a node's work. (The in-memory level
//! and the policy of using both live in the engine's store, [`crate::engine`].)
//!
//! Three kinds of record, each keyed by a 32-byte hash:
//! - a **manifest**, keyed by a node's *pre-key* (stage, version, parameters, input keys):
//!   the files the node read last time. Re-hashing those files gives the node's full key
//!   without running it.
//! - an entry's **meta**, keyed by the full key: the report summary, warnings, the files a
//!   sink wrote (a cached sink is only a hit while those files are unchanged) and the content
//!   hash of each output, which the keys of the nodes reading it are made of.
//! - an entry's **values**, keyed by the full key: the node's outputs.
//!
//! On disk every record is one file, framed as `magic, kind, format version, payload length,
//! blake3(kind, key, payload), payload`, written atomically (temp file + rename). A record whose frame or
//! checksum does not match is reported as [`Corrupt`], deleted by the caller and recomputed.
//! Values are postcard, compressed with LZ4.
//!
//! A cache on a shared volume is writable by many, and a record's payload is decoded into the
//! values a node hands on. With a [`CacheKey`] (`REGIONINK_CACHE_KEY`), the checksum is
//! blake3's keyed hash instead, and the kind byte is marked keyed: a record written without the
//! key, with another key, or altered by someone without it fails the check and is recomputed.
//!
//! The disk cache has a size bound ([`DiskCache::with_limit`]): after each run the least
//! recently used entries (a record's modification time is refreshed whenever it is read) are
//! deleted until the folder fits.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use regionink_core::context::{sweep_stale_temp_files, write_atomic};
use regionink_core::{FileRecord, Hash, Outputs, hex};
use serde::{Deserialize, Serialize};

const MAGIC: &[u8; 8] = b"RINKCACH";
const FORMAT: u32 = 2;
const HEADER: usize = 8 + 1 + 4 + 8 + 32;
/// Set in the kind byte of a record whose checksum is keyed.
const KEYED: u8 = 0x80;

/// The environment variable holding the secret that authenticates cache records.
pub const CACHE_KEY_ENV: &str = "REGIONINK_CACHE_KEY";

/// The key of blake3's keyed hash over every record, derived from a shared secret.
#[derive(Clone, PartialEq, Eq)]
pub struct CacheKey([u8; 32]);

impl CacheKey {
    /// The key for a secret (any text; everyone sharing the cache uses the same one).
    pub fn from_secret(secret: &str) -> Self {
        Self(blake3::derive_key("regionink cache record authentication, version 1", secret.as_bytes()))
    }

    /// The key from [`CACHE_KEY_ENV`], if set; a set but empty variable is an error (it would
    /// look authenticated and be guessable).
    pub fn from_env() -> Result<Option<Self>, String> {
        match std::env::var(CACHE_KEY_ENV) {
            Ok(secret) if secret.trim().is_empty() => {
                Err(format!("{CACHE_KEY_ENV} is set but empty: set it to a shared secret, or unset it"))
            }
            Ok(secret) => Ok(Some(Self::from_secret(&secret))),
            Err(std::env::VarError::NotPresent) => Ok(None),
            Err(std::env::VarError::NotUnicode(_)) => Err(format!("{CACHE_KEY_ENV} is not valid UTF-8")),
        }
    }
}

impl std::fmt::Debug for CacheKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("CacheKey(..)")
    }
}

/// The files a node read, recorded under its pre-key.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Manifest {
    /// Files read and their content hashes at the time.
    pub reads: Vec<FileRecord>,
}

/// What the report and the keys downstream need of a cached node without loading its values.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EntryMeta {
    /// The report summary (stored as JSON text: postcard cannot hold free-form JSON).
    #[serde(with = "json_text")]
    pub summary: serde_json::Map<String, serde_json::Value>,
    /// Warnings the run gave.
    pub warnings: Vec<String>,
    /// Files the node wrote (sinks).
    pub writes: Vec<FileRecord>,
    /// Whether the node has outputs (a values record exists).
    pub has_values: bool,
    /// Seconds the node took when it ran.
    pub seconds: f64,
    /// The content hash of each output, by port.
    pub port_hashes: BTreeMap<String, Hash>,
}

/// A JSON map stored as its text.
mod json_text {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(map: &serde_json::Map<String, serde_json::Value>, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(&serde_json::to_string(map).map_err(serde::ser::Error::custom)?)
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(
        d: D,
    ) -> Result<serde_json::Map<String, serde_json::Value>, D::Error> {
        let text = String::deserialize(d)?;
        serde_json::from_str(&text).map_err(serde::de::Error::custom)
    }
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

/// A claim on computing one node (by pre-key) in a cache shared by many processes: while one
/// holds it, the others that need the node wait in [`DiskCache::claim`], then find its entry.
/// It is an advisory lock (`flock`) on a file under `claims/`, released when dropped, and by the
/// kernel when its process dies (even by SIGKILL), so a crashed worker never blocks the rest.
/// It saves work and nothing else: correctness rests on the records (content-keyed, written by
/// atomic rename, checksummed), so two processes that compute the same node anyway — a lost or
/// unsupported lock, a wait past [`CLAIM_WAIT`] — write the same entry twice, harmlessly.
#[derive(Debug)]
pub struct Claim {
    _file: Option<std::fs::File>,
    /// Whether another process held it first (so the entry may be there now).
    pub waited: bool,
}

/// The longest [`DiskCache::claim`] waits for another process before computing the node too.
pub const CLAIM_WAIT: std::time::Duration = std::time::Duration::from_secs(30 * 60);

/// Claim files unused this long are removed when a cache is opened.
const STALE_CLAIM_AGE: std::time::Duration = std::time::Duration::from_secs(24 * 3600);

/// The on-disk cache in one folder.
#[derive(Clone, Debug)]
pub struct DiskCache {
    root: PathBuf,
    limit: Option<u64>,
    key: Option<CacheKey>,
}

/// The default size bound of a disk cache (bytes).
pub const DEFAULT_LIMIT: u64 = 4 << 30;

/// What [`DiskCache::enforce_limit`] did.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Eviction {
    /// Bytes in the cache before.
    pub before: u64,
    /// Records deleted.
    pub removed: usize,
    /// Bytes freed.
    pub freed: u64,
}

/// Parses a size such as `500MB`, `2GiB`, `1.5G`, `4096` (bytes); units are powers of 1024.
pub fn parse_size(text: &str) -> Result<u64, String> {
    let t = text.trim();
    let split = t.find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap_or(t.len());
    let (number, unit) = t.split_at(split);
    let n: f64 = number.parse().map_err(|_| format!("`{text}` is not a size (e.g. 500MB, 2GB, 4096)"))?;
    let scale: u64 = match unit.trim().to_ascii_lowercase().as_str() {
        "" | "b" => 1,
        "k" | "kb" | "kib" => 1 << 10,
        "m" | "mb" | "mib" => 1 << 20,
        "g" | "gb" | "gib" => 1 << 30,
        "t" | "tb" | "tib" => 1 << 40,
        other => return Err(format!("`{text}`: unknown unit `{other}` (use B, KB, MB, GB or TB)")),
    };
    let bytes = n * scale as f64;
    if !bytes.is_finite() || bytes < 1.0 || bytes > u64::MAX as f64 {
        return Err(format!("`{text}` is not a usable cache size"));
    }
    Ok(bytes as u64)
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
        sweep_stale_claims(&root.join(CLAIMS));
        Ok(Self { root, limit: None, key: None })
    }

    /// Claims the computation of the node with pre-key `prekey` (see [`Claim`]), waiting while
    /// another process holds it: at most `max_wait`, and not after `cancel` is set. A claim that
    /// cannot be taken (no lock support, the folder not writable) is an empty one: the caller
    /// computes the node as if alone.
    pub fn claim(&self, prekey: &Hash, cancel: &std::sync::atomic::AtomicBool, max_wait: std::time::Duration) -> Claim {
        let empty = Claim { _file: None, waited: false };
        let dir = self.root.join(CLAIMS);
        if std::fs::create_dir_all(&dir).is_err() {
            return empty;
        }
        let Ok(file) = std::fs::File::options().create(true).truncate(false).write(true).open(dir.join(hex(prekey)))
        else {
            return empty;
        };
        let started = std::time::Instant::now();
        let mut pause = std::time::Duration::from_millis(10);
        let mut waited = false;
        loop {
            match file.try_lock() {
                Ok(()) => {
                    // Touched, so the sweep of stale claims leaves a used one alone.
                    let _ = file.set_modified(std::time::SystemTime::now());
                    return Claim { _file: Some(file), waited };
                }
                Err(std::fs::TryLockError::WouldBlock) => {}
                Err(std::fs::TryLockError::Error(_)) => return empty,
            }
            waited = true;
            if started.elapsed() >= max_wait || cancel.load(std::sync::atomic::Ordering::Relaxed) {
                return Claim { _file: None, waited };
            }
            std::thread::sleep(pause);
            pause = (pause * 2).min(std::time::Duration::from_millis(200));
        }
    }

    /// The same cache bounded to `limit` bytes (see [`DiskCache::enforce_limit`]).
    pub fn with_limit(mut self, limit: Option<u64>) -> Self {
        self.limit = limit;
        self
    }

    /// The same cache, its records authenticated with `key` (see the module docs).
    pub fn with_key(mut self, key: Option<CacheKey>) -> Self {
        self.key = key;
        self
    }

    /// The kind byte of records this cache writes and accepts.
    fn kind_byte(&self, kind: Kind) -> u8 {
        kind as u8 | if self.key.is_some() { KEYED } else { 0 }
    }

    /// Deletes least recently used entries (values and meta together, then manifests) until the
    /// cache holds at most its limit. Records of one key count as one entry, last used when the
    /// newer of them was last read or written.
    pub fn enforce_limit(&self) -> Eviction {
        let Some(limit) = self.limit else { return Eviction::default() };
        // (last used, key hex, paths, bytes); manifests are their own entries.
        let mut entries: std::collections::BTreeMap<(u8, String), (std::time::SystemTime, Vec<PathBuf>, u64)> =
            Default::default();
        for kind in [Kind::Manifest, Kind::Meta, Kind::Values] {
            let Ok(dir) = std::fs::read_dir(self.root.join(kind.dir())) else { continue };
            for item in dir.flatten() {
                let Ok(meta) = item.metadata() else { continue };
                if !meta.is_file() {
                    continue;
                }
                let name = item.file_name().to_string_lossy().into_owned();
                let group = u8::from(kind == Kind::Manifest);
                let used = meta.modified().unwrap_or(std::time::UNIX_EPOCH);
                let e = entries.entry((group, name)).or_insert((std::time::UNIX_EPOCH, Vec::new(), 0));
                e.0 = e.0.max(used);
                e.1.push(item.path());
                e.2 += meta.len();
            }
        }
        let before: u64 = entries.values().map(|e| e.2).sum();
        let mut out = Eviction { before, ..Eviction::default() };
        if before <= limit {
            return out;
        }
        let mut order: Vec<_> = entries.into_iter().collect();
        // Oldest first; entries before manifests at the same age (a manifest is cheap to keep).
        order.sort_by(|a, b| a.1.0.cmp(&b.1.0).then(b.0.0.cmp(&a.0.0)).then(a.0.1.cmp(&b.0.1)));
        let mut total = before;
        for (_, (_, paths, bytes)) in order {
            if total <= limit {
                break;
            }
            // Values before meta: a meta never points at values that are gone for long.
            let mut paths = paths;
            paths.sort_by_key(|p| !p.parent().is_some_and(|d| d.ends_with(Kind::Values.dir())));
            for path in paths {
                if std::fs::remove_file(&path).is_ok() {
                    out.removed += 1;
                }
            }
            total = total.saturating_sub(bytes);
            out.freed += bytes;
        }
        out
    }

    /// Every record file (and leftover temp file) of the cache, with its size.
    fn record_files(&self) -> Vec<(PathBuf, u64)> {
        let mut out = Vec::new();
        for kind in [Kind::Manifest, Kind::Meta, Kind::Values] {
            let Ok(dir) = std::fs::read_dir(self.root.join(kind.dir())) else { continue };
            for item in dir.flatten() {
                let name = item.file_name().to_string_lossy().into_owned();
                let ours = (name.len() == 64 && name.bytes().all(|b| b.is_ascii_hexdigit()))
                    || name.starts_with(regionink_core::context::TEMP_PREFIX);
                if let Ok(meta) = item.metadata()
                    && meta.is_file()
                    && ours
                {
                    out.push((item.path(), meta.len()));
                }
            }
        }
        out
    }

    /// How many records the cache holds and their bytes.
    pub fn usage(&self) -> (usize, u64) {
        let files = self.record_files();
        (files.len(), files.iter().map(|(_, n)| n).sum())
    }

    /// Deletes every record (nothing else in the folder); returns how many and their bytes.
    pub fn clear(&self) -> (usize, u64) {
        let mut removed = (0, 0);
        for (path, bytes) in self.record_files() {
            if std::fs::remove_file(&path).is_ok() {
                removed.0 += 1;
                removed.1 += bytes;
            }
        }
        removed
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
        bytes.push(self.kind_byte(kind));
        bytes.extend_from_slice(&FORMAT.to_le_bytes());
        bytes.extend_from_slice(&(payload.len() as u64).to_le_bytes());
        bytes.extend_from_slice(record_checksum(kind, key, payload, self.key.as_ref()).as_bytes());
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
        if bytes[8] & !KEYED != kind as u8 || bytes[9..13] != FORMAT.to_le_bytes() {
            return bad("wrong record kind or format version");
        }
        match (bytes[8] & KEYED != 0, self.key.is_some()) {
            (false, true) => return bad(&format!("not authenticated: written without {CACHE_KEY_ENV}")),
            (true, false) => return bad(&format!("written with a {CACHE_KEY_ENV}, which this run does not have")),
            _ => {}
        }
        let len = u64::from_le_bytes(bytes[13..21].try_into().expect("8 bytes")) as usize;
        let payload = &bytes[HEADER..];
        if payload.len() != len {
            return bad("truncated");
        }
        let stored = blake3::Hash::from_bytes(bytes[21..53].try_into().expect("32 bytes"));
        // blake3::Hash compares in constant time.
        if record_checksum(kind, key, payload, self.key.as_ref()) != stored {
            return bad(if self.key.is_some() {
                "its tag does not match REGIONINK_CACHE_KEY (another key, or altered)"
            } else {
                "checksum mismatch"
            });
        }
        // Recently used, for the size bound's eviction order.
        if self.limit.is_some()
            && let Ok(f) = std::fs::File::options().write(true).open(&path)
        {
            let _ = f.set_modified(std::time::SystemTime::now());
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

/// The folder of claim files, beside the records.
const CLAIMS: &str = "claims";

/// Removes claim files not used for [`STALE_CLAIM_AGE`] (a removed one a process still holds
/// costs at most a node computed twice: see [`Claim`]).
fn sweep_stale_claims(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for entry in entries.flatten() {
        let old = entry.metadata().and_then(|m| m.modified()).ok().and_then(|t| t.elapsed().ok());
        if old.is_some_and(|age| age > STALE_CLAIM_AGE) {
            let _ = std::fs::remove_file(entry.path());
        }
    }
}

/// The checksum of a record: its payload, bound to its kind and key, so a record copied or
/// renamed onto another key does not pass as that key's; keyed with `auth` when there is one.
fn record_checksum(kind: Kind, key: &Hash, payload: &[u8], auth: Option<&CacheKey>) -> blake3::Hash {
    let mut h = match auth {
        Some(k) => blake3::Hasher::new_keyed(&k.0),
        None => blake3::Hasher::new(),
    };
    h.update(&[kind as u8]);
    h.update(key);
    h.update(payload);
    h.finalize()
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_held_claim_makes_the_next_wait_until_it_is_released() {
        use std::sync::atomic::{AtomicBool, Ordering};
        use std::time::Duration;
        let dir = tempfile::tempdir().unwrap();
        let cache = DiskCache::open(dir.path()).unwrap();
        let (key, cancel) = ([7u8; 32], AtomicBool::new(false));
        let first = cache.claim(&key, &cancel, CLAIM_WAIT);
        assert!(!first.waited && first._file.is_some());
        let released = AtomicBool::new(false);
        let second = std::thread::scope(|s| {
            s.spawn(|| {
                std::thread::sleep(Duration::from_millis(200));
                released.store(true, Ordering::SeqCst);
                drop(first);
            });
            cache.claim(&key, &cancel, CLAIM_WAIT)
        });
        assert!(second.waited && released.load(Ordering::SeqCst), "the second claim waited for the first");
        // Another key is not held; a bounded wait gives up (and the caller computes anyway).
        assert!(!cache.claim(&[8u8; 32], &cancel, CLAIM_WAIT).waited);
        let third = cache.claim(&key, &cancel, Duration::from_millis(50));
        assert!(third.waited && third._file.is_none());
        cancel.store(true, Ordering::SeqCst);
        assert!(cache.claim(&key, &cancel, CLAIM_WAIT)._file.is_none(), "a cancelled wait ends");
    }
    use regionink_core::{Value, hash_bytes};

    #[test]
    fn records_round_trip_and_damage_is_detected() {
        let dir = tempfile::tempdir().unwrap();
        let cache = DiskCache::open(dir.path()).unwrap();
        let key = hash_bytes(b"k");
        let mut values = Outputs::new();
        values.insert("data".into(), Value::Data(std::sync::Arc::new(serde_json::json!({"a": [1, 2.5]}))));
        let mut summary = serde_json::Map::new();
        summary.insert("width".into(), serde_json::json!(64));
        let meta = EntryMeta { summary, has_values: true, seconds: 1.5, ..Default::default() };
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

    #[test]
    fn with_a_key_only_records_tagged_with_that_key_are_used() {
        let dir = tempfile::tempdir().unwrap();
        let key = hash_bytes(b"node");
        let mut values = Outputs::new();
        values.insert("data".into(), Value::Data(std::sync::Arc::new(serde_json::json!({"paint": "red"}))));
        let meta = EntryMeta { has_values: true, ..Default::default() };
        let plain = DiskCache::open(dir.path()).unwrap();
        let farm = plain.clone().with_key(Some(CacheKey::from_secret("farm secret")));
        let other = plain.clone().with_key(Some(CacheKey::from_secret("another secret")));

        // Written without the key: ignored by a keyed reader, whatever its checksum says.
        plain.put_entry(&key, &meta, &values).unwrap();
        let e = farm.meta(&key).unwrap_err();
        assert!(e.reason.contains("written without REGIONINK_CACHE_KEY"), "{}", e.reason);
        assert!(farm.values(&key).is_err());

        // Written with the key: used by the same key only.
        farm.put_entry(&key, &meta, &values).unwrap();
        assert_eq!(farm.meta(&key).unwrap().unwrap(), meta);
        assert_eq!(farm.values(&key).unwrap().unwrap()["data"].as_data().unwrap()["paint"], "red");
        assert!(other.meta(&key).unwrap_err().reason.contains("does not match"));
        assert!(plain.meta(&key).unwrap_err().reason.contains("which this run does not have"));

        // Someone without the key alters the payload and recomputes an unkeyed checksum over
        // it, marking the record keyed: the keyed tag check still refuses it.
        let path = farm.path(Kind::Values, &key);
        let bytes = std::fs::read(&path).unwrap();
        let forged_values = {
            let mut v = Outputs::new();
            v.insert("data".into(), Value::Data(std::sync::Arc::new(serde_json::json!({"paint": "evil"}))));
            lz4_flex::compress_prepend_size(&postcard::to_stdvec(&v).unwrap())
        };
        let mut forged = bytes[..HEADER].to_vec();
        forged[13..21].copy_from_slice(&(forged_values.len() as u64).to_le_bytes());
        forged[21..53].copy_from_slice(record_checksum(Kind::Values, &key, &forged_values, None).as_bytes());
        forged.extend_from_slice(&forged_values);
        std::fs::write(&path, &forged).unwrap();
        assert!(farm.values(&key).unwrap_err().reason.contains("does not match"));

        assert!(format!("{:?}", CacheKey::from_secret("farm secret")) == "CacheKey(..)", "the key is never printed");
    }

    #[test]
    fn sizes_parse_with_units_and_bad_ones_are_explained() {
        assert_eq!(parse_size("4096").unwrap(), 4096);
        assert_eq!(parse_size("500MB").unwrap(), 500 << 20);
        assert_eq!(parse_size("2 GiB").unwrap(), 2 << 30);
        assert_eq!(parse_size("1.5g").unwrap(), 3 << 29);
        assert!(parse_size("lots").unwrap_err().contains("not a size"));
        assert!(parse_size("3 parsecs").unwrap_err().contains("unknown unit"));
        assert!(parse_size("0").is_err());
    }

    #[test]
    fn the_size_bound_evicts_the_least_recently_used_entries() {
        let dir = tempfile::tempdir().unwrap();
        let entry = |i: u8| {
            let mut values = Outputs::new();
            // Incompressible, so each entry is about 20 kB on disk.
            let noise: Vec<u8> = (0..20_000u32)
                .map(|k| (k.wrapping_mul(2_654_435_761).wrapping_add(u32::from(i)) >> 13) as u8)
                .collect();
            values.insert("data".into(), Value::Data(std::sync::Arc::new(serde_json::json!({ "bytes": noise }))));
            (hash_bytes(&[i]), EntryMeta { has_values: true, ..Default::default() }, values)
        };
        let cache = DiskCache::open(dir.path()).unwrap();
        let keys: Vec<Hash> = (0..5u8)
            .map(|i| {
                let (key, meta, values) = entry(i);
                cache.put_entry(&key, &meta, &values).unwrap();
                // Distinct ages: entry 0 the oldest.
                let age = std::time::SystemTime::now() - std::time::Duration::from_secs(100 - u64::from(i));
                for kind in [Kind::Values, Kind::Meta] {
                    std::fs::File::options()
                        .write(true)
                        .open(cache.path(kind, &key))
                        .unwrap()
                        .set_modified(age)
                        .unwrap();
                }
                key
            })
            .collect();
        let size = |k: &Hash| {
            [Kind::Values, Kind::Meta]
                .iter()
                .map(|&kind| std::fs::metadata(cache.path(kind, k)).map_or(0, |m| m.len()))
                .sum::<u64>()
        };
        let total: u64 = keys.iter().map(size).sum();
        // Room for three entries; entry 0 is read (so recently used), entries 1 and 2 must go.
        let bounded = cache.clone().with_limit(Some(total - size(&keys[0]) - size(&keys[1]) + 100));
        assert!(bounded.values(&keys[0]).unwrap().is_some());
        let ev = bounded.enforce_limit();
        assert_eq!((ev.before, ev.removed), (total, 4), "{ev:?}");
        let kept: Vec<bool> =
            keys.iter().map(|k| bounded.meta(k).unwrap().is_some() && bounded.has_values(k)).collect();
        assert_eq!(kept, [true, false, false, true, true]);
        // Without a bound nothing is evicted.
        assert_eq!(cache.enforce_limit(), Eviction::default());
    }
}

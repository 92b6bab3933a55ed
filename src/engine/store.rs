//! The cache front: the one place that knows there are two levels. It owns the in-memory level
//! (entries and manifests that live as long as the engine, so watch mode reuses them across
//! runs) and the optional [`DiskCache`], reads through memory first, writes both, and turns a
//! damaged record into a warning and a miss (the record is discarded, the node recomputed).

use std::collections::{HashMap, HashSet};
use std::sync::atomic::AtomicBool;
use std::sync::{Arc, Mutex, MutexGuard};

use regionink_core::context::read_regular_file;
use regionink_core::{FileRecord, Hash, Outputs, hash_bytes, hex};

use crate::cache::{CLAIM_WAIT, Claim, Corrupt, DiskCache, EntryMeta, Manifest};

/// An entry held in memory.
#[derive(Clone)]
struct MemEntry {
    meta: EntryMeta,
    /// Its values, once computed or loaded.
    values: Option<Arc<Outputs>>,
    /// The run generation that last used it.
    last_used: u64,
}

#[derive(Default)]
struct Memory {
    manifests: HashMap<Hash, Manifest>,
    entries: HashMap<Hash, MemEntry>,
    /// Entries kept whatever their age (a keyframe's results until the range reaches its frame).
    pinned: HashSet<Hash>,
}

/// In-memory entries not used in this many runs are dropped (typst's `evict(10)`).
const KEEP_GENERATIONS: u64 = 10;

/// Both cache levels.
pub struct Store {
    memory: Mutex<Memory>,
    disk: Option<DiskCache>,
    /// Runs an unused memory entry survives.
    keep_generations: u64,
}

/// A record lookup: the record or none, and a warning when a damaged one was discarded.
pub type Lookup<T> = (Option<T>, Option<String>);

impl Store {
    pub fn new(disk: Option<DiskCache>) -> Self {
        Self { memory: Mutex::default(), disk, keep_generations: KEEP_GENERATIONS }
    }

    fn memory(&self) -> MutexGuard<'_, Memory> {
        self.memory.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// A damaged record: deleted, and described for the run's warnings.
    fn discard(&self, corrupt: &Corrupt) -> String {
        if let Some(disk) = &self.disk {
            disk.discard(corrupt);
        }
        format!("cache record {} is corrupt ({}); discarded", corrupt.path.display(), corrupt.reason)
    }

    fn read_disk<T>(&self, read: impl FnOnce(&DiskCache) -> Result<Option<T>, Corrupt>) -> Lookup<T> {
        match self.disk.as_ref().map(read) {
            None | Some(Ok(None)) => (None, None),
            Some(Ok(Some(record))) => (Some(record), None),
            Some(Err(corrupt)) => (None, Some(self.discard(&corrupt))),
        }
    }

    /// The manifest stored under a pre-key.
    pub fn manifest(&self, prekey: &Hash) -> Lookup<Manifest> {
        if let Some(m) = self.memory().manifests.get(prekey) {
            return (Some(m.clone()), None);
        }
        self.read_disk(|d| d.manifest(prekey))
    }

    /// The meta of an entry, marked used in run `generation`.
    pub fn meta(&self, key: &Hash, generation: u64) -> Lookup<EntryMeta> {
        if let Some(e) = self.memory().entries.get_mut(key) {
            e.last_used = generation;
            return (Some(e.meta.clone()), None);
        }
        self.read_disk(|d| d.meta(key))
    }

    /// Whether the values of an entry are at hand (in memory, or a record on disk).
    pub fn has_values(&self, key: &Hash) -> bool {
        self.memory().entries.get(key).is_some_and(|e| e.values.is_some())
            || self.disk.as_ref().is_some_and(|d| d.has_values(key))
    }

    /// The values of an entry; `Err` says why they cannot be had (the node is then recomputed).
    pub fn values(&self, key: &Hash) -> Result<Arc<Outputs>, String> {
        if let Some(v) = self.memory().entries.get(key).and_then(|e| e.values.clone()) {
            return Ok(v);
        }
        let Some(disk) = &self.disk else {
            return Err(format!("cache entry {} vanished; recomputing", hex(key)));
        };
        match disk.values(key) {
            Ok(Some(v)) => {
                let v = Arc::new(v);
                if let Some(e) = self.memory().entries.get_mut(key) {
                    e.values = Some(v.clone());
                }
                Ok(v)
            }
            Ok(None) => Err(format!("cache entry {} vanished; recomputing", hex(key))),
            Err(corrupt) => Err(format!("{} and recomputed", self.discard(&corrupt))),
        }
    }

    /// Drops the values of an entry found not to fit its node.
    pub fn forget_values(&self, key: &Hash) {
        if let Some(disk) = &self.disk {
            disk.discard_values(key);
        }
        if let Some(e) = self.memory().entries.get_mut(key) {
            e.values = None;
        }
    }

    /// Stores what a node's run produced: its manifest under `prekey`, its entry under `key`.
    /// `Err` is a warning: the disk could not take it (memory did).
    pub fn put(
        &self,
        prekey: Hash,
        manifest: Manifest,
        key: Hash,
        meta: EntryMeta,
        values: Arc<Outputs>,
        generation: u64,
    ) -> Result<(), String> {
        let disk = self.disk.as_ref().map(|d| {
            d.put_entry(&key, &meta, &values)
                .and_then(|_| d.put_manifest(&prekey, &manifest))
                .map_err(|e| format!("could not write the disk cache in {}: {e}", d.root().display()))
        });
        let mut memory = self.memory();
        memory.manifests.insert(prekey, manifest);
        memory.entries.insert(key, MemEntry { meta, values: Some(values), last_used: generation });
        disk.unwrap_or(Ok(()))
    }

    /// Claims the computation of the node with pre-key `prekey` among the processes sharing the
    /// disk cache (see [`crate::cache::Claim`]): waits while another one computes it. `None`
    /// without a disk cache.
    pub fn claim(&self, prekey: &Hash, cancel: &AtomicBool) -> Option<Claim> {
        Some(self.disk.as_ref()?.claim(prekey, cancel, CLAIM_WAIT))
    }

    /// The entry another process stored for pre-key `prekey` since this run planned (found on
    /// disk, every file it read still as it was, every file it wrote too): its key, meta,
    /// values and reads, now in memory as well. `None` when there is none usable.
    pub fn computed_elsewhere(
        &self,
        prekey: &Hash,
        generation: u64,
    ) -> Option<(Hash, EntryMeta, Arc<Outputs>, Vec<FileRecord>)> {
        let disk = self.disk.as_ref()?;
        let manifest = disk.manifest(prekey).ok()??;
        let hash_of = |path: &std::path::Path| read_regular_file(path).ok().map(|b| hash_bytes(&b));
        let reads = manifest
            .reads
            .iter()
            .map(|r| Some(FileRecord { path: r.path.clone(), hash: hash_of(&r.path)? }))
            .collect::<Option<Vec<_>>>()?;
        let key = super::keys::full_key(prekey, &reads);
        let meta = disk.meta(&key).ok()??;
        if meta.writes.iter().any(|w| hash_of(&w.path) != Some(w.hash)) {
            return None;
        }
        let values = if meta.has_values { Arc::new(disk.values(&key).ok()??) } else { Arc::new(Outputs::new()) };
        let mut memory = self.memory();
        memory.manifests.insert(*prekey, manifest);
        memory
            .entries
            .insert(key, MemEntry { meta: meta.clone(), values: Some(values.clone()), last_used: generation });
        Some((key, meta, values, reads))
    }

    /// How many runs an unused memory entry survives (a frame range keeps fewer: each frame is a
    /// run, and the frames' own results are not used again).
    pub fn set_keep_generations(&mut self, runs: u64) {
        self.keep_generations = runs;
    }

    /// The default of [`Store::set_keep_generations`].
    pub fn default_keep_generations() -> u64 {
        KEEP_GENERATIONS
    }

    /// Keeps the memory entries of `keys` however long they go unused, until [`Store::unpin`].
    pub fn pin(&self, keys: &[Hash]) {
        self.memory().pinned.extend(keys.iter().copied());
    }

    /// Pins the entries of `keys` not pinned yet, and returns those (for [`Store::unpin`] to let
    /// them, and only them, age again).
    pub fn pin_new(&self, keys: &[Hash]) -> Vec<Hash> {
        let mut memory = self.memory();
        keys.iter().copied().filter(|k| memory.pinned.insert(*k)).collect()
    }

    /// Lets the entries of `keys` age again.
    pub fn unpin(&self, keys: &[Hash]) {
        let mut memory = self.memory();
        for k in keys {
            memory.pinned.remove(k);
        }
    }

    /// After run `generation`: drops memory entries unused for a while (unless pinned), and
    /// bounds the disk.
    pub fn finish_run(&self, generation: u64) {
        let keep = self.keep_generations;
        let memory = &mut *self.memory();
        let pinned = &memory.pinned;
        memory.entries.retain(|k, e| e.last_used + keep >= generation || pinned.contains(k));
        if let Some(disk) = &self.disk {
            disk.enforce_limit();
        }
    }
}

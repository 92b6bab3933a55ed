//! The fuzz targets' proptest runner (shared by `tests/fuzz_graph.rs`,
//! `nodes/scene/tests/fuzz_load.rs` and `nodes/planar/tests/fuzz_segments.rs`, which include
//! this file): `REGIONINK_FUZZ_CASES` cases (else `default_cases`), a fixed seed
//! (`REGIONINK_FUZZ_SEED`, else 0) salted per target, no failure files; and [`Tally`], the Ok / Err
//! counts they print.
#![allow(dead_code)]

use std::sync::atomic::{AtomicUsize, Ordering};

use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

/// A target's Ok / Err counts, printed at the end (`--nocapture`).
#[derive(Default)]
pub struct Tally {
    pub ok: AtomicUsize,
    pub err: AtomicUsize,
}

impl Tally {
    /// Counts one case.
    pub fn count<T, E>(&self, r: &Result<T, E>) {
        let counter = if r.is_ok() { &self.ok } else { &self.err };
        counter.fetch_add(1, Ordering::Relaxed);
    }

    /// Prints `name: N cases in S s: A ok, B err` and `more`.
    pub fn report(&self, name: &str, cases: u32, start: std::time::Instant, more: &str) {
        eprintln!(
            "{name}: {cases} cases in {:.1} s: {} ok, {} err{more}",
            start.elapsed().as_secs_f64(),
            self.ok.load(Ordering::Relaxed),
            self.err.load(Ordering::Relaxed)
        );
    }
}

pub fn runner(default_cases: u32, salt: u8) -> TestRunner {
    let cases = std::env::var("REGIONINK_FUZZ_CASES").ok().and_then(|v| v.parse().ok()).unwrap_or(default_cases);
    let seed: u64 = std::env::var("REGIONINK_FUZZ_SEED").ok().and_then(|v| v.parse().ok()).unwrap_or(0);
    let mut bytes = [salt; 32];
    bytes[..8].copy_from_slice(&seed.to_le_bytes());
    let config = Config { cases, failure_persistence: None, max_shrink_iters: 4096, ..Config::default() };
    TestRunner::new_with_rng(config, TestRng::from_seed(RngAlgorithm::ChaCha, &bytes))
}

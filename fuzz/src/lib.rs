//! A fuzzer for every decoder the network reaches, on stable Rust (docs/design.md §9).
//!
//! Each [`Target`] is one decoder: every CDR message type of [`arena_protocol::msg`], the agents'
//! telemetry JSON and the watchers' ground-truth JSON. A campaign ([`fuzz`]) feeds a target
//! inputs made by [`mutate`]: mutations of real messages (rosbags' golden fixtures, encodings of
//! typical values) stacked one to four deep, structure-aware where it pays (CDR lengths and
//! counts, float bit patterns, JSON tokens), plus one input in sixteen of random bytes. Every
//! input must end in `Ok` or a typed error: a panic fails the campaign (the input is kept), and
//! so does a decode whose allocations rise above [`alloc_bound`] (with [`CountingAlloc`] as the
//! global allocator, as the `arena-fuzz` binary and the tests install it). A CDR message that
//! decodes must re-encode and decode to itself.
//!
//! Built by `scripts/fuzz.sh` (rustc's SanitizerCoverage pass with inline 8-bit counters,
//! stable codegen options), the campaign is coverage-guided ([`cov`]): an input that reaches a
//! new edge, or an edge a new number of times (AFL's buckets), joins the target's corpus and is
//! mutated in turn. Built plainly (`cargo test`, `cargo run`), it is the same loop without
//! guidance.

pub mod alloc;
pub mod cov;
pub mod mutate;
pub mod targets;

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::Mutex;
use std::time::Instant;

pub use alloc::CountingAlloc;
pub use mutate::Rng;
pub use targets::{Target, TARGETS};

/// Inputs are cut to this length: far above any message Arena sends (an observation of 32
/// robots is about 5 kB), far below what a decoder's own limits refuse.
pub const MAX_INPUT_BYTES: usize = 1 << 17;

/// Inputs a target's corpus keeps at most (the seeds, then what brought new coverage).
pub const MAX_CORPUS: usize = 4096;

/// The most a decode may allocate above what was live before it, for an input of `len` bytes:
/// a decoder may copy its input a few times over (the message, its re-encoding for the
/// round-trip check, a JSON parser's scratch), never what a declared length asks for.
pub fn alloc_bound(len: usize) -> usize {
    64 * 1024 + 32 * len
}

/// What a campaign found.
#[derive(Debug, Default)]
pub struct Report {
    /// The target's name.
    pub target: &'static str,
    /// Inputs run.
    pub inputs: u64,
    /// Inputs the decoder accepted (a valid message).
    pub accepted: u64,
    /// Inputs it refused with a typed error.
    pub refused: u64,
    /// Inputs that panicked (or failed the round trip), with the panic's message.
    pub panics: Vec<(Vec<u8>, String)>,
    /// Inputs whose decode allocated above [`alloc_bound`], with the bytes allocated.
    pub over_alloc: Vec<(Vec<u8>, usize)>,
    /// The largest allocation (bytes above what was live before) of any decode.
    pub peak_alloc_bytes: usize,
    /// Inputs in the corpus at the end (seeds included).
    pub corpus: usize,
    /// Coverage features seen (edge × hit-count bucket); 0 when not instrumented.
    pub features: usize,
    /// Wall time of the campaign, seconds.
    pub secs: f64,
}

impl Report {
    /// Whether the target passed: no panic, no allocation above the bound.
    pub fn passed(&self) -> bool {
        self.panics.is_empty() && self.over_alloc.is_empty()
    }
}

/// The message of the last panic (the campaign's hook keeps it instead of printing it).
static LAST_PANIC: Mutex<String> = Mutex::new(String::new());

/// Runs `inputs` inputs through `target`, from the RNG seed `seed`. Failing inputs are kept in
/// the report (the first 16 of each kind).
pub fn fuzz(target: &Target, inputs: u64, seed: u64) -> Report {
    let started = Instant::now();
    let mut rng = Rng::new(seed ^ fnv1a(target.name.as_bytes()));
    let mut corpus: Vec<Vec<u8>> = (target.seeds)();
    let mut features = cov::Features::new();
    let previous_hook = std::panic::take_hook();
    std::panic::set_hook(Box::new(|info| {
        if let Ok(mut last) = LAST_PANIC.lock() {
            *last = info.to_string();
        }
    }));
    let mut report = Report {
        target: target.name,
        ..Report::default()
    };
    let seeds = corpus.len();
    // The seeds run first, so that only what they do not reach counts as new coverage.
    for n in 0..usize::try_from(inputs).unwrap_or(usize::MAX) {
        let input = if n < seeds {
            corpus[n].clone()
        } else if rng.below(16) == 0 {
            let len = rng.below(1025) as usize;
            (0..len).map(|_| rng.byte()).collect()
        } else {
            let base = &corpus[rng.below(corpus.len() as u64) as usize];
            let other = &corpus[rng.below(corpus.len() as u64) as usize];
            mutate::mutate(&mut rng, base, other, target.json)
        };
        cov::reset();
        let mark = alloc::mark();
        let outcome = catch_unwind(AssertUnwindSafe(|| (target.run)(&input)));
        let allocated = alloc::peak_since(mark);
        let new = features.observe();
        report.inputs += 1;
        report.peak_alloc_bytes = report.peak_alloc_bytes.max(allocated);
        match outcome {
            Ok(true) => report.accepted += 1,
            Ok(false) => report.refused += 1,
            Err(_) => {
                let message = LAST_PANIC.lock().map(|m| m.clone()).unwrap_or_default();
                if report.panics.len() < 16 {
                    report.panics.push((input.clone(), message));
                }
            }
        }
        if allocated > alloc_bound(input.len()) && report.over_alloc.len() < 16 {
            report.over_alloc.push((input.clone(), allocated));
        }
        if new && n >= seeds && corpus.len() < MAX_CORPUS {
            corpus.push(input);
        }
    }
    std::panic::set_hook(previous_hook);
    report.corpus = corpus.len();
    report.features = features.count();
    report.secs = started.elapsed().as_secs_f64();
    report
}

/// FNV-1a of `bytes`: a target's name folded into the campaign's seed.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
    })
}

//! Coverage from rustc's SanitizerCoverage pass, on stable Rust: built with
//! `-C passes=sancov-module -C llvm-args=-sanitizer-coverage-level=3
//! -C llvm-args=-sanitizer-coverage-inline-8bit-counters` (what `scripts/fuzz.sh` sets), every
//! instrumented module registers its array of 8-bit edge counters at start-up through
//! [`__sanitizer_cov_8bit_counters_init`], and every edge taken increments its counter inline
//! (no call: nothing here is re-entered). Built without those flags, nothing registers and
//! [`Features::observe`] never reports anything new.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

/// The counter arrays registered so far, as (start, end) addresses.
static REGIONS: Mutex<Vec<(usize, usize)>> = Mutex::new(Vec::new());
/// Counters registered, in all.
static COUNTERS: AtomicUsize = AtomicUsize::new(0);

/// Called by each instrumented module's constructor with its counters (the SanitizerCoverage
/// interface).
///
/// # Safety
/// `start..stop` must be a counter array that lives as long as the process (the compiler's).
#[no_mangle]
pub unsafe extern "C" fn __sanitizer_cov_8bit_counters_init(start: *mut u8, stop: *mut u8) {
    let (start, stop) = (start as usize, stop as usize);
    if start >= stop {
        return;
    }
    if let Ok(mut regions) = REGIONS.lock() {
        if !regions.contains(&(start, stop)) {
            regions.push((start, stop));
            COUNTERS.fetch_add(stop - start, Ordering::Relaxed);
        }
    }
}

/// Edge counters registered (0: the build is not instrumented).
pub fn counters() -> usize {
    COUNTERS.load(Ordering::Relaxed)
}

fn each_region(mut f: impl FnMut(&mut [u8])) {
    let regions = REGIONS.lock().map(|r| r.clone()).unwrap_or_default();
    for (start, stop) in regions {
        // SAFETY: the compiler's counter arrays, registered by their modules, live for the
        // whole process; they are only ever incremented inline by instrumented code of this
        // (single) fuzzing thread.
        let counters = unsafe { std::slice::from_raw_parts_mut(start as *mut u8, stop - start) };
        f(counters);
    }
}

/// Zeroes every counter (before each input).
pub fn reset() {
    each_region(|c| c.fill(0));
}

/// AFL's hit-count buckets: 1, 2, 3, 4–7, 8–15, 16–31, 32–127, 128+.
fn bucket(hits: u8) -> u8 {
    match hits {
        0 => 0,
        1 => 1,
        2 => 2,
        3 => 4,
        4..=7 => 8,
        8..=15 => 16,
        16..=31 => 32,
        32..=127 => 64,
        _ => 128,
    }
}

/// The (edge, bucket) pairs seen by a campaign.
pub struct Features {
    seen: Vec<u8>,
    count: usize,
}

impl Features {
    /// None seen yet.
    pub fn new() -> Features {
        Features {
            seen: vec![0; counters()],
            count: 0,
        }
    }

    /// Notes the counters of the input just run; whether it reached a feature not seen before.
    pub fn observe(&mut self) -> bool {
        let mut new = false;
        let mut at = 0;
        let (seen, count) = (&mut self.seen, &mut self.count);
        each_region(|counters| {
            for (i, &hits) in counters.iter().enumerate() {
                let b = bucket(hits);
                if b != 0 {
                    if let Some(slot) = seen.get_mut(at + i) {
                        if *slot & b == 0 {
                            *slot |= b;
                            *count += 1;
                            new = true;
                        }
                    }
                }
            }
            at += counters.len();
        });
        new
    }

    /// Features seen so far.
    pub fn count(&self) -> usize {
        self.count
    }
}

impl Default for Features {
    fn default() -> Self {
        Features::new()
    }
}

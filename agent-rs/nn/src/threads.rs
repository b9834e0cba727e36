//! Keeping candle single-threaded.
//!
//! candle's CPU matmul asks `gemm` for `RAYON_NUM_THREADS` threads (default: one per physical
//! core). At this crate's sizes (batch 32, width 50–200) extra threads buy nothing measurable
//! (benches: same medians with 1 and 2 threads on the 2-core machine), they compete with the
//! other agent processes and the simulator for cores, and a single thread makes the results
//! independent of the machine's core count. So every model constructor in this crate calls
//! [`ensure_single_threaded`], which sets `RAYON_NUM_THREADS=1` when the variable is unset (an
//! explicit value set by the user is kept). Nothing else in candle's CPU paths used here spawns
//! threads.
//!
//! Setting an environment variable is only sound while no other thread reads the environment
//! through C's `getenv`; programs that start threads early (e.g. an async runtime) should call
//! [`ensure_single_threaded`] first thing in `main`, or run with `RAYON_NUM_THREADS=1` exported.
//! Results are bit-for-bit reproducible on one machine; gemm picks its kernels by CPU features
//! (AVX2/FMA, AVX-512), so another CPU may round differently.

use std::sync::Once;

static INIT: Once = Once::new();

/// Sets `RAYON_NUM_THREADS=1` if it is unset, once per process. Called by every model constructor.
pub fn ensure_single_threaded() {
    INIT.call_once(|| {
        if std::env::var_os("RAYON_NUM_THREADS").is_none() {
            std::env::set_var("RAYON_NUM_THREADS", "1");
        }
    });
}

/// The number of threads candle's CPU matmul will use (1 after [`ensure_single_threaded`] unless
/// the user asked for more).
pub fn candle_threads() -> usize {
    candle_core::utils::get_num_threads()
}

//! The campaign can fail: a decoder that panics on some inputs, or that allocates what a
//! declared length asks for, is caught. (Its own test binary: the allocation figures count every
//! thread, so it must not run beside `short.rs`'s campaign.)

use arena_fuzz::{alloc_bound, fuzz, CountingAlloc};

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

#[test]
fn a_panicking_or_greedy_decoder_fails_the_campaign() {
    let panicky = arena_fuzz::Target {
        name: "panicky",
        seeds: || vec![vec![1, 2, 3, 4]],
        run: |bytes| {
            assert!(bytes.first() != Some(&0), "a zero byte");
            true
        },
        json: false,
    };
    let report = fuzz(&panicky, 5_000, 1);
    assert!(!report.panics.is_empty(), "{report:?}");
    assert!(
        report.panics[0].1.contains("a zero byte"),
        "{:?}",
        report.panics[0].1
    );
    let greedy = arena_fuzz::Target {
        name: "greedy",
        seeds: || vec![vec![0xff; 8]],
        run: |bytes| {
            let declared = bytes.first().copied().unwrap_or(0) as usize * 100_000;
            let v = vec![1u8; declared];
            std::hint::black_box(&v);
            true
        },
        json: false,
    };
    let report = fuzz(&greedy, 2_000, 1);
    assert!(!report.over_alloc.is_empty(), "{report:?}");
    assert!(report.over_alloc[0].1 > alloc_bound(8));
}

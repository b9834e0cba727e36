//! A short campaign on every target, part of the test suite: the full one (10⁶ inputs per
//! target, coverage-guided) is `scripts/fuzz.sh`.

use arena_fuzz::{fuzz, CountingAlloc, TARGETS};

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

// One #[test]: the allocation figures count every thread's allocations.
#[test]
fn every_decoder_survives_a_short_campaign_within_its_allocation_bound() {
    for target in TARGETS {
        let report = fuzz(target, 10_000, 7);
        assert!(
            report.passed(),
            "{}: {:?} {:?}",
            target.name,
            report.panics,
            report.over_alloc
        );
        assert_eq!(report.inputs, 10_000);
        // Mutations of valid messages: some still decode, most are refused.
        assert!(report.accepted > 0 && report.refused > 0, "{report:?}");
        assert!(
            report.peak_alloc_bytes > 0,
            "the counting allocator is installed"
        );
    }
}

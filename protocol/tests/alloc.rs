//! A bogus huge declared length must be rejected before anything big is allocated.
//! (Own test binary: it installs a counting global allocator.)

use arena_protocol::cdr::DecodeError;
use arena_protocol::msg::{LaserScan, PoseArray};
use arena_protocol::CdrMessage;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;

static LARGEST: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LARGEST.fetch_max(layout.size(), Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        LARGEST.fetch_max(new_size, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Largest single allocation made while running `f`.
fn largest_alloc<T>(f: impl FnOnce() -> T) -> (T, usize) {
    LARGEST.store(0, Ordering::SeqCst);
    let out = f();
    (out, LARGEST.load(Ordering::SeqCst))
}

// One #[test] only, so no other test thread allocates meanwhile.
#[test]
fn huge_declared_lengths_do_not_allocate() {
    let mut scan = LaserScan::default().encode();
    let at = scan.len() - 8; // ranges count, then intensities count
    for (count, too_long) in [
        (u32::MAX, true),
        (65_537, true),
        (65_536, false),
        (1 << 15, false),
    ] {
        scan[at..at + 4].copy_from_slice(&count.to_le_bytes());
        let (r, largest) = largest_alloc(|| LaserScan::decode(&scan));
        match r {
            Err(DecodeError::TooLong { .. }) => assert!(too_long, "{count}"),
            Err(DecodeError::Truncated { .. }) => assert!(!too_long, "{count}"),
            other => panic!("{count}: {other:?}"),
        }
        assert!(largest < 1024, "{count}: allocated {largest} bytes");
    }

    let mut poses = PoseArray::default().encode();
    let at = poses.len() - 4;
    for count in [u32::MAX, 4_096] {
        poses[at..].copy_from_slice(&count.to_le_bytes());
        let (r, largest) = largest_alloc(|| PoseArray::decode(&poses));
        assert!(r.is_err());
        assert!(largest < 1024, "{count}: allocated {largest} bytes");
    }
}

//! Allocations of the lockstep tick in the steady state, counted by a global allocator of this
//! test binary's own: only those made on the thread that runs the server's loop (the records'
//! and `run.mcap`'s writer threads, Zenoh's threads and the agents' are not the tick's).
//!
//! Two real runs (real Zenoh over loopback, two agents as threads) of different lengths: the
//! difference of their counts over the difference of their ticks is what one more tick costs,
//! start-up and shutdown cancelling out. From it are taken what the tick thread allocates in
//! what the server only calls, measured here too: `World::step` (rapier's own buffers), each
//! Zenoh `put`, and per robot the owned copy of the observation handed to `put` and the
//! decoded command's `frame_id`. What is left is the server's own tick (observations,
//! encodings, `ticks.csv` rows, `run.mcap` batches and `/tf`, metrics, the tick's vectors,
//! the periodic flush's hand-over), bounded by [`OWN_BOUND_PER_TICK`].

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use arena_protocol::cdr::CdrMessage;
use arena_protocol::msg::TwistStamped;
use arena_server::config::ServerConfig;
use arena_sim::{Command, World};
use arena_transport::{bound_endpoint, declare_publisher, ConnectArgs, Role, LOOPBACK_ANY_PORT};
use zenoh::Wait;

/// The system allocator, counting the allocations of the threads that ask it to.
struct Counting;

static ALLOCATIONS: AtomicU64 = AtomicU64::new(0);

thread_local! {
    static COUNTED: Cell<bool> = const { Cell::new(false) };
}

fn count() {
    if COUNTED.try_with(Cell::get).unwrap_or(false) {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
    }
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

mod support {
    pub mod straight_run;
}
use support::straight_run;

const ROBOTS: usize = 2;

/// The agents' one command: lockstep is deterministic, so the world of the run is the one
/// [`physics_allocations`] steps.
const SPEED_MPS: f64 = 0.25;

/// Allocations on the loop's thread over a lockstep run of `ticks` (`run.mcap` on, truth off:
/// its publications follow the wall clock; statuses only at the start and the end).
fn allocations_of_run(ticks: u64) -> u64 {
    let mut config = ServerConfig::default();
    config.run.ticks = ticks;
    config.run.publish_truth = false;
    config.run.status_period_secs = 3_600.0;
    config.run.flush_every_ticks = 500;
    config.sim.robot_count = ROBOTS;
    let mut counted = 0;
    let outcome = straight_run::straight_run(config, SPEED_MPS, |listening| {
        let before = ALLOCATIONS.load(Ordering::Relaxed);
        COUNTED.with(|c| c.set(true));
        let outcome = listening.run();
        COUNTED.with(|c| c.set(false));
        counted = ALLOCATIONS.load(Ordering::Relaxed) - before;
        outcome
    });
    assert_eq!(outcome.summary.ticks_completed, ticks);
    counted
}

/// Allocations `f` makes on this thread.
fn counted(f: impl FnOnce()) -> u64 {
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    COUNTED.with(|c| c.set(true));
    f();
    COUNTED.with(|c| c.set(false));
    ALLOCATIONS.load(Ordering::Relaxed) - before
}

/// Allocations of `World::step` over ticks `from..to` of the run's world.
fn physics_allocations(from: u64, to: u64) -> u64 {
    let mut world = World::new(ServerConfig::default().sim).unwrap();
    let commands = [Command {
        linear_mps: SPEED_MPS,
        angular_radps: 0.0,
    }; ROBOTS];
    for _ in 0..from {
        world.step(&commands).unwrap();
    }
    counted(|| {
        for _ in from..to {
            world.step(&commands).unwrap();
        }
    })
}

/// Allocations on the calling thread of one Zenoh `put` of an observation-sized payload to a
/// subscriber of another session over loopback (the payload made beforehand).
fn put_allocations() -> f64 {
    const PUTS: usize = 1_000;
    let server = ConnectArgs::loopback(Role::Server, LOOPBACK_ANY_PORT)
        .open(Role::Server)
        .unwrap();
    let endpoint = bound_endpoint(&server, LOOPBACK_ANY_PORT).unwrap();
    let agent = ConnectArgs::loopback(Role::Agent, &endpoint)
        .open(Role::Agent)
        .unwrap();
    let (tx, rx) = std::sync::mpsc::channel::<()>();
    let _sub = agent
        .declare_subscriber("alloc/obs")
        .callback(move |_| {
            let _ = tx.send(());
        })
        .wait()
        .unwrap();
    let publisher = declare_publisher(&server, "alloc/obs".to_string()).unwrap();
    // Until the route is there (bounded), then a warm-up.
    for _ in 0..100 {
        publisher.put(vec![0u8; 2428]).wait().unwrap();
        if rx.recv_timeout(Duration::from_millis(100)).is_ok() {
            break;
        }
    }
    let mut payloads: Vec<Vec<u8>> = (0..PUTS).map(|_| vec![0u8; 2428]).collect();
    let count = counted(|| {
        for payload in payloads.drain(..) {
            publisher.put(payload).wait().unwrap();
            let _ = rx.recv_timeout(Duration::from_secs(5));
        }
    });
    count as f64 / PUTS as f64
}

/// The most the server's own tick may allocate on its thread, per tick, in the steady state:
/// its buffers are reused, what remains is the periodic flush's hand-over (a copy of the
/// summary every `run.flush_every_ticks`) and noise of the measurement.
const OWN_BOUND_PER_TICK: f64 = 1.0;

#[test]
fn a_steady_lockstep_tick_allocates_nothing_of_its_own() {
    const SHORT: u64 = 1_000;
    const LONG: u64 = 3_000;
    // Ticks differ by a multiple of the flush period: the difference has whole flushes.
    let short = allocations_of_run(SHORT);
    let long = allocations_of_run(LONG);
    let ticks = (LONG - SHORT) as f64;
    let per_tick = long.saturating_sub(short) as f64 / ticks;
    let physics = physics_allocations(SHORT, LONG) as f64 / ticks;
    let put = put_allocations();
    let command = TwistStamped {
        header: arena_protocol::msg::Header::new(arena_protocol::msg::Time::default(), "robot_0"),
        ..TwistStamped::default()
    }
    .encode();
    let decode = counted(|| drop(TwistStamped::decode(&command).unwrap())) as f64;
    // Per robot: the put, the owned copy handed to it, the decoded command.
    let link = ROBOTS as f64 * (put + 1.0 + decode);
    let own = per_tick - physics - link;
    println!(
        "allocations on the tick thread per tick: {per_tick:.2} ({short} over {SHORT} ticks, \
         {long} over {LONG}) = World::step {physics:.2} + link {link:.2} ({ROBOTS} × (put \
         {put:.2} + copy 1 + command decode {decode:.0})) + the server's own {own:.2}"
    );
    assert!(
        own <= OWN_BOUND_PER_TICK,
        "the server's own tick allocates {own:.2} times per tick, more than \
         {OWN_BOUND_PER_TICK}"
    );
}

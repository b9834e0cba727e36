//! Lockstep throughput: the full server (world + records + Zenoh) with two zero-compute agents,
//! beside a bare Zenoh lockstep loop with the same message sizes, in the same run.
//!
//! Every process role is a thread with its own Zenoh session over TCP loopback, so both loops
//! pay the same transport costs. Rounds alternate (bare, full, bare, full, …) and medians are
//! printed with their ratio, and with where the full arena's ticks went: the server's
//! per-tick breakdown (`Listening::profile_ticks`), each phase's median over the round's ticks,
//! then the median over the rounds of each phase's median. Beside the rates' ratio (the mean
//! ticks'), the ratio of the median ticks, bare / full: on a loaded machine the mean is the
//! preempted ticks', the median the loop's own.
//!
//! `cargo bench --workspace --bench lockstep [-- TICKS ROUNDS]`

use std::sync::atomic::AtomicBool;
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

use arena_bag::observe;
use arena_protocol::cdr::CdrMessage;
use arena_protocol::keys;
use arena_server::config::ServerConfig;
use arena_server::net::TickBreakdown;
use arena_sim::World;
use arena_transport::LOOPBACK_ANY_PORT;
use arena_transport::{bound_endpoint, declare_publisher, ConnectArgs, Role};
use zenoh::Wait;

const ROBOTS: usize = 2;

#[path = "../tests/support/straight_run.rs"]
mod straight_run;

/// One full lockstep run of `ticks`; returns ticks per second as measured by the server, and
/// where the ticks' time went.
fn full_run(ticks: u64) -> (f64, TickBreakdown) {
    let mut config = ServerConfig::default();
    config.run.ticks = ticks;
    config.sim.robot_count = ROBOTS;
    let outcome = straight_run::straight_run(config, 0.25, |mut listening| {
        listening.profile_ticks();
        listening.run()
    });
    // Attaching takes a few hundred milliseconds: time the loop from the first completed tick.
    (
        outcome.summary.steady_ticks_per_sec,
        outcome.breakdown.expect("profiled"),
    )
}

/// The same exchange with nothing but Zenoh: publish one observation-sized message per robot,
/// wait for one command-sized reply from each, repeat. Returns ticks per second and the median
/// tick, µs.
fn bare_run(ticks: u64, obs_len: usize, cmd_len: usize) -> (f64, f64) {
    let server = ConnectArgs::loopback(Role::Server, LOOPBACK_ANY_PORT)
        .open(Role::Server)
        .unwrap();
    let endpoint = bound_endpoint(&server, LOOPBACK_ANY_PORT).unwrap();
    let (tx, rx) = mpsc::channel::<usize>();
    let mut subs = Vec::new();
    for robot in 0..ROBOTS {
        let tx = tx.clone();
        subs.push(
            server
                .declare_subscriber(keys::cmd_vel("bare", robot))
                .callback(move |_| {
                    let _ = tx.send(robot);
                })
                .wait()
                .unwrap(),
        );
    }
    let pubs: Vec<_> = (0..ROBOTS)
        .map(|robot| declare_publisher(&server, keys::obs("bare", robot)).unwrap())
        .collect();
    let stop = Arc::new(AtomicBool::new(false));
    let mut agents = Vec::new();
    for robot in 0..ROBOTS {
        let stop = stop.clone();
        let endpoint = endpoint.clone();
        let (ready_tx, ready_rx) = mpsc::channel::<()>();
        agents.push(std::thread::spawn(move || {
            let session = ConnectArgs::loopback(Role::Agent, &endpoint)
                .open(Role::Agent)
                .unwrap();
            let reply = declare_publisher(&session, keys::cmd_vel("bare", robot)).unwrap();
            let (otx, orx) = mpsc::channel::<()>();
            let _sub = session
                .declare_subscriber(keys::obs("bare", robot))
                .callback(move |_| {
                    let _ = otx.send(());
                })
                .wait()
                .unwrap();
            ready_tx.send(()).unwrap();
            while !stop.load(std::sync::atomic::Ordering::Relaxed) {
                if orx.recv_timeout(Duration::from_millis(100)).is_ok() {
                    reply.put(vec![0u8; cmd_len]).wait().unwrap();
                }
            }
        }));
        ready_rx.recv().unwrap();
    }
    std::thread::sleep(Duration::from_millis(300));
    let tick = |timeout: Duration| -> bool {
        for p in &pubs {
            p.put(vec![0u8; obs_len]).wait().unwrap();
        }
        (0..ROBOTS).all(|_| rx.recv_timeout(timeout).is_ok())
    };
    // Warm-up, also waiting for the routes to settle.
    let mut warm = 0;
    while warm < 200 {
        if tick(Duration::from_millis(200)) {
            warm += 1;
        }
        while rx.try_recv().is_ok() {}
    }
    let mut tick_us = Vec::with_capacity(ticks as usize);
    let start = Instant::now();
    for _ in 0..ticks {
        let began = Instant::now();
        assert!(tick(Duration::from_secs(5)), "bare loop stalled");
        tick_us.push(began.elapsed().as_secs_f64() * 1e6);
    }
    let rate = ticks as f64 / start.elapsed().as_secs_f64();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    for a in agents {
        a.join().unwrap();
    }
    (rate, median(&mut tick_us))
}

fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    values[values.len() / 2]
}

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with("--"))
        .collect();
    let ticks: u64 = args.first().and_then(|s| s.parse().ok()).unwrap_or(20_000);
    let rounds: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(3);
    let world = World::new(ServerConfig::default().sim).unwrap();
    let obs_len = observe::observation(&world, 0, 0, false).encode().len();
    let cmd_len = 76; // an encoded TwistStamped with frame_id "robot_0"
    println!("lockstep bench: {ROBOTS} robots, {ticks} ticks per round, {rounds} rounds");
    println!("message sizes: observation {obs_len} B, command {cmd_len} B");
    let (mut bare, mut full, mut ratios) = (Vec::new(), Vec::new(), Vec::new());
    let (mut bare_ticks, mut median_ratios) = (Vec::new(), Vec::new());
    let mut breakdowns = Vec::new();
    for round in 0..rounds {
        let (b, bare_tick) = bare_run(ticks, obs_len, cmd_len);
        let (f, breakdown) = full_run(ticks);
        println!(
            "round {round}: bare zenoh loop {b:8.0} ticks/s   full arena {f:8.0} ticks/s   \
             full/bare {:.2}   median ticks: bare {bare_tick:.1} µs, full {:.1} µs, \
             bare/full {:.2}",
            f / b,
            breakdown.total_us,
            bare_tick / breakdown.total_us
        );
        println!("  full arena per tick (µs): {breakdown}");
        bare.push(b);
        full.push(f);
        ratios.push(f / b);
        bare_ticks.push(bare_tick);
        median_ratios.push(bare_tick / breakdown.total_us);
        breakdowns.push(breakdown);
    }
    let (b, f) = (median(&mut bare), median(&mut full));
    println!(
        "median: bare {b:.0} ticks/s ({:.1} µs/tick), full {f:.0} ticks/s ({:.1} µs/tick), \
         full/bare = {:.2}; median of the rounds' full/bare = {:.2}",
        1e6 / b,
        1e6 / f,
        f / b,
        median(&mut ratios)
    );
    println!(
        "median tick: bare {:.1} µs; median of the rounds' (median bare tick / median full \
         tick) = {:.2} (the rates' ratio is the means', which a loaded machine's rare long \
         waits dominate; the medians' is not)",
        median(&mut bare_ticks),
        median(&mut median_ratios)
    );
    println!(
        "full arena per tick, median over the rounds of each phase's median (and of its mean), µs:"
    );
    let of = |pick: &dyn Fn(&TickBreakdown) -> f64| {
        median(&mut breakdowns.iter().map(pick).collect::<Vec<_>>())
    };
    for (i, (name, _)) in breakdowns[0].phases_us.iter().enumerate() {
        println!(
            "  {name:>14} {:7.1} ({:7.1})",
            of(&|t| t.phases_us[i].1),
            of(&|t| t.means_us[i])
        );
    }
    println!(
        "  {:>14} {:7.1}\n  {:>14} {:7.1}",
        "work",
        of(&|t| t.work_us),
        "tick",
        of(&|t| t.total_us),
    );
}

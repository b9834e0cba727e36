//! Lockstep throughput: the full server (world + records + Zenoh) with two zero-compute agents,
//! beside a bare Zenoh lockstep loop with the same message sizes, in the same run.
//!
//! Every process role is a thread with its own Zenoh session over TCP loopback, so both loops
//! pay the same transport costs. Rounds alternate (bare, full, bare, full, …) and medians are
//! printed with their ratio, and with where the full arena's ticks went: the server's
//! per-tick breakdown (`Listening::profile_ticks`), each phase's median over the round's ticks,
//! then the median over the rounds of each phase's median.
//!
//! `cargo bench -p arena-server --bench lockstep [-- TICKS ROUNDS]`

use std::sync::atomic::{AtomicBool, AtomicU64};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

use arena_agent_rs::link::{self, LinkOptions};
use arena_agent_rs::policy::Straight;
use arena_bag::observe;
use arena_protocol::cdr::CdrMessage;
use arena_protocol::keys;
use arena_server::config::ServerConfig;
use arena_server::net::{self, ServeOptions, TickBreakdown};
use arena_sim::World;
use arena_transport::LOOPBACK_ANY_PORT;
use arena_transport::{bound_endpoint, declare_publisher, ConnectArgs, Role};
use zenoh::Wait;

const ROBOTS: usize = 2;

/// One full lockstep run of `ticks`; returns ticks per second as measured by the server, and
/// where the ticks' time went.
fn full_run(ticks: u64) -> (f64, TickBreakdown) {
    let mut config = ServerConfig::default();
    config.run.ticks = ticks;
    config.sim.robot_count = ROBOTS;
    let dir = tempfile::tempdir().unwrap();
    let mut listening = net::listen(ServeOptions {
        config,
        connect: ConnectArgs::loopback(Role::Server, LOOPBACK_ANY_PORT),
        out_dir: dir.path().join("run"),
        progress: Arc::new(AtomicU64::new(0)),
        cancel: Arc::new(AtomicBool::new(false)),
        ros2: None,
        foxglove: None,
    })
    .unwrap();
    listening.profile_ticks();
    let endpoint = listening.endpoint(LOOPBACK_ANY_PORT).unwrap();
    let agents: Vec<_> = (0..ROBOTS)
        .map(|robot| {
            let opts = LinkOptions {
                robot,
                connect: ConnectArgs::loopback(Role::Agent, &endpoint),
                wait_server: Duration::from_secs(30),
            };
            std::thread::spawn(move || {
                link::run(&opts, &mut Straight { linear_mps: 0.25 }).unwrap();
            })
        })
        .collect();
    let outcome = listening.run().unwrap();
    for a in agents {
        a.join().unwrap();
    }
    // Attaching takes a few hundred milliseconds: time the loop from the first completed tick.
    (
        outcome.summary.steady_ticks_per_sec,
        outcome.breakdown.expect("profiled"),
    )
}

/// The same exchange with nothing but Zenoh: publish one observation-sized message per robot,
/// wait for one command-sized reply from each, repeat.
fn bare_run(ticks: u64, obs_len: usize, cmd_len: usize) -> f64 {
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
    let start = Instant::now();
    for _ in 0..ticks {
        assert!(tick(Duration::from_secs(5)), "bare loop stalled");
    }
    let rate = ticks as f64 / start.elapsed().as_secs_f64();
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    for a in agents {
        a.join().unwrap();
    }
    rate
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
    let mut breakdowns = Vec::new();
    for round in 0..rounds {
        let b = bare_run(ticks, obs_len, cmd_len);
        let (f, breakdown) = full_run(ticks);
        println!(
            "round {round}: bare zenoh loop {b:8.0} ticks/s   full arena {f:8.0} ticks/s   \
             full/bare {:.2}",
            f / b
        );
        println!("  full arena per tick (µs): {breakdown}");
        bare.push(b);
        full.push(f);
        ratios.push(f / b);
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
        "  {:>14} {:7.1}\n  {:>14} {:7.1}   (bare loop: {:.1} µs/tick)",
        "work",
        of(&|t| t.work_us),
        "tick",
        of(&|t| t.total_us),
        1e6 / b
    );
}

//! `arena`: serve a simulated arena over Zenoh, or run a whole experiment in one command.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;

use anyhow::{Context, Result};
use arena_server::config::{ClockMode, ServerConfig};
use arena_server::net::{self, ServeOptions};
use arena_server::{overrides, run};
use arena_transport::ConnectArgs;
use clap::{Args, Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "arena",
    version,
    about = "Multi-robot RL arena server (rapier2d + Zenoh)"
)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Serve the arena: publish observations, wait for commands, write records.
    Serve(ServeArgs),
    /// Run one experiment: the server plus one `arena-agent` process per robot.
    Run(RunArgs),
    /// Reproduce the paper: tests 1–4 per seed (DQN, LSTMs, anticipation), then DIR/report.md
    /// (the study file studies/paper.toml).
    Paper(PaperArgs),
    /// Run a study file: its baselines and variants per seed, then DIR/report.md.
    Study(StudyArgs),
    /// Watch a run in the browser: live over Zenoh, or replayed from RUN_DIR's records.
    View(ViewArgs),
    /// Recompute DIR/report.md and its figures from the records of a study directory.
    Report {
        /// The `arena study` / `arena paper` output directory.
        dir: PathBuf,
    },
    /// Make the secure profile's credentials in DIR: a certificate authority, the server's
    /// certificate, and per user (robot_<k>, viewer) a random password, a client certificate and
    /// a Zenoh configuration file (DIR/<user>.json5) for `--zenoh-config`.
    Certs(CertsArgs),
}

#[derive(Args)]
struct CertsArgs {
    /// The directory (created, private; files of the same names are replaced).
    #[arg(value_name = "DIR")]
    dir: PathBuf,
    /// Number of robots.
    #[arg(long, default_value_t = 2)]
    robots: usize,
    /// A name (IP address or DNS name) agents reach the server by (repeatable; default
    /// 127.0.0.1 and localhost): the server's certificate is valid for these only.
    #[arg(long = "name", value_name = "HOST")]
    names: Vec<String>,
}

#[derive(Args)]
struct PaperArgs {
    /// Number of seeds (0 … N−1); each changes spawn poses, lidar noise and agents' draws.
    #[arg(long, default_value_t = 1)]
    seeds: u64,
    /// Turn rate of the agents' turning actions in rad/s: [-turn, 0, +turn] (default the
    /// paper's 0.15; at 0.25 m/s that is a 1.67 m turning radius in a 2.5 m arena).
    #[arg(long, default_value_t = arena_core::TURN_RADPS)]
    turn_radps: f64,
    /// Agents' language: rust, python, or mixed.
    #[arg(long, value_enum, default_value = "rust")]
    agents: run::AgentKind,
    #[command(flatten)]
    common: StudyFlags,
}

#[derive(Args)]
struct StudyArgs {
    /// The study file (TOML: a baseline and variants; see studies/ and docs/design.md §7.5).
    #[arg(value_name = "FILE")]
    file: PathBuf,
    /// Number of seeds (0 … N−1; default the study file's).
    #[arg(long)]
    seeds: Option<u64>,
    /// Turn rate in rad/s of every variant that does not set its own (default the file's).
    #[arg(long)]
    turn_radps: Option<f64>,
    /// Agents' language of every variant that does not set its own: rust, python, or mixed.
    #[arg(long, value_enum)]
    agents: Option<run::AgentKind>,
    #[command(flatten)]
    common: StudyFlags,
}

/// The flags of `arena paper` and `arena study` alike.
#[derive(Args)]
struct StudyFlags {
    /// Ticks per run (default the study file's: 100 000, the paper's; 20 000 with --quick).
    #[arg(long)]
    ticks: Option<u64>,
    /// The study file's small version (20 000 ticks, 5 LSTM epochs unless it says otherwise):
    /// minutes, not the paper's length.
    #[arg(long)]
    quick: bool,
    /// LSTM epochs (default 50, the paper's; 5 with --quick).
    #[arg(long)]
    epochs: Option<usize>,
    /// Output directory (default runs/<study>-<id>); run again with the same one to resume.
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Stages at once (default: the number of cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// TOML configuration file for the world (`[sim]`); lengths and seeds are set per stage.
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Any world parameter, as SECTION.KEY=VALUE (repeatable).
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    set: Vec<String>,
    /// The `arena-agent` executable (default: next to `arena`).
    #[arg(long, value_name = "FILE")]
    agent_bin: Option<PathBuf>,
    /// Python interpreter with `arena_agent` installed (default: the `python` beside `arena`, as
    /// in the virtual environment the wheel installed it in, else <repo>/.venv/bin/python).
    #[arg(long, value_name = "FILE")]
    python: Option<PathBuf>,
    /// Write each run's run.mcap (the run as a ROS 2 bag): off by default in a study, where
    /// 100 000-tick runs would take hundreds of MB each.
    #[arg(long)]
    mcap: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Every run under the secure profile, with credentials made per run (see `arena run
    /// --secure`).
    #[arg(long)]
    secure: bool,
}

#[derive(Args)]
struct ViewArgs {
    /// A run directory to replay (its records, and the scans of its run.mcap), or a bare
    /// run.mcap file; without it, watch the arena live.
    #[arg(value_name = "RUN_DIR|FILE.mcap")]
    run_dir: Option<PathBuf>,
    /// Address of the page (never all interfaces); port 0 picks a free port.
    #[arg(long, value_name = "HOST:PORT", default_value = arena_server::view::DEFAULT_HTTP)]
    http: String,
    /// How the live viewer reaches the arena (it connects to tcp/127.0.0.1:7447 unless told
    /// otherwise); under the secure profile, in client mode with the `viewer` user's
    /// credentials.
    #[command(flatten)]
    connect: ConnectArgs,
}

/// `--view` and `--http` of `serve` and `run`.
#[derive(Args)]
struct ViewFlags {
    /// Serve a live viewer of this run in the browser (the URL is printed).
    #[arg(long)]
    view: bool,
    /// Address of the viewer's page with --view (never all interfaces).
    #[arg(long, value_name = "HOST:PORT", default_value = arena_server::view::DEFAULT_HTTP)]
    http: String,
}

impl ViewFlags {
    fn address(&self) -> Option<String> {
        self.view.then(|| self.http.clone())
    }
}

/// Configuration flags shared by `serve` and `run`; each overrides the config file.
#[derive(Args)]
struct ConfigArgs {
    /// TOML configuration file (`[run]` and `[sim]` tables; see `--print-config`).
    #[arg(long, value_name = "FILE")]
    config: Option<PathBuf>,
    /// Ticks (decisions per robot) in the run.
    #[arg(long)]
    ticks: Option<u64>,
    /// Seed of every random draw of the world (and of the agents, in `arena run`).
    #[arg(long)]
    seed: Option<u64>,
    /// Fixed-length episodes of N ticks (the last one each episode's final, truncated
    /// observation; every episode's seed derived from --seed); default 0: one continuing
    /// episode, the paper's protocol (`run.episode_ticks`).
    #[arg(long, value_name = "N")]
    episode_ticks: Option<u64>,
    /// Number of robots.
    #[arg(long)]
    robots: Option<usize>,
    /// Tick on the wall clock instead of lockstep.
    #[arg(long)]
    realtime: bool,
    /// Ticks per wall-clock second with --realtime.
    #[arg(long, value_name = "HZ")]
    rate: Option<f64>,
    /// Seconds lockstep waits for a missing agent before the run fails.
    #[arg(long, value_name = "SECS")]
    agent_timeout_secs: Option<f64>,
    /// Standard deviation of the lidar noise in metres (0 = noiseless).
    #[arg(long, value_name = "M")]
    lidar_noise_std_m: Option<f64>,
    /// Any other parameter, as SECTION.KEY=VALUE (repeatable), e.g. `sim.physics_hz=60`.
    #[arg(long = "set", value_name = "SECTION.KEY=VALUE")]
    set: Vec<String>,
    /// Run directory (default: runs/<id>).
    #[arg(long, value_name = "DIR")]
    out: Option<PathBuf>,
    /// Do not write run.mcap (the run as a ROS 2 bag; `run.mcap = false`).
    #[arg(long)]
    no_mcap: bool,
    /// Print the resolved configuration as TOML and exit.
    #[arg(long)]
    print_config: bool,
}

impl ConfigArgs {
    fn resolve(&self) -> Result<ServerConfig> {
        let base = match &self.config {
            Some(path) => ServerConfig::from_file(path)?,
            None => ServerConfig::default(),
        };
        let mut config = overrides::apply(&base, &self.set)?;
        if let Some(ticks) = self.ticks {
            config.run.ticks = ticks;
        }
        if let Some(seed) = self.seed {
            config.sim.seed = seed;
        }
        if let Some(n) = self.episode_ticks {
            config.run.episode_ticks = n;
        }
        if let Some(robots) = self.robots {
            config.sim.robot_count = robots;
        }
        if self.realtime {
            config.run.clock = ClockMode::Realtime;
        }
        if let Some(rate) = self.rate {
            config.run.rate_hz = rate;
        }
        if let Some(secs) = self.agent_timeout_secs {
            config.run.agent_timeout_secs = secs;
        }
        if let Some(sigma) = self.lidar_noise_std_m {
            config.sim.lidar_noise_std_m = sigma;
        }
        if self.no_mcap {
            config.run.mcap = false;
        }
        config.validate()?;
        Ok(config)
    }
}

#[derive(Args)]
struct ServeArgs {
    #[command(flatten)]
    config: ConfigArgs,
    #[command(flatten)]
    connect: ConnectArgs,
    /// The secure profile: be the experiment's Zenoh router over TLS (needs --tls), require a
    /// user and password (`user:password` lines of FILE, one `robot_<k>` per robot) and let
    /// agent k touch only its own keys. Agents then connect in client mode with
    /// `--zenoh-config DIR/robot_<k>.json5` (as made by `arena certs DIR`).
    #[arg(long, value_name = "FILE")]
    secure: Option<PathBuf>,
    /// With --secure: the TLS directory (ca.pem, server.pem, server.key: `arena certs DIR` or
    /// scripts/make-certs.sh). The server listens on tls/… endpoints only (default
    /// tls/127.0.0.1:7447).
    #[arg(long, value_name = "DIR", requires = "secure")]
    tls: Option<PathBuf>,
    /// With --secure: mutual TLS. Every client shows a certificate signed by DIR/ca.pem whose
    /// common name is its user (robot_<k>, viewer), checked by the access-control list.
    #[arg(long, requires = "tls")]
    mtls: bool,
    #[command(flatten)]
    view: ViewFlags,
}

#[derive(Args)]
struct RunArgs {
    #[command(flatten)]
    config: ConfigArgs,
    /// Listen endpoint of the server (default: a free port on 127.0.0.1); agents connect to it.
    #[command(flatten)]
    connect: ConnectArgs,
    /// Policy of every agent: dqn, random, straight or avoid (a reactive baseline).
    #[arg(long, default_value = "random")]
    policy: String,
    /// Anticipation of the DQN agents: none or lstm (needs --model).
    #[arg(long, default_value = "none")]
    anticipation: String,
    /// LSTM model of each agent; `{robot}` is replaced by the robot index,
    /// e.g. `runs/base/robot_{robot}/lstm.safetensors`.
    #[arg(long, value_name = "FILE")]
    model: Option<String>,
    /// Distance of the anticipation term: euclidean, manhattan, squared_euclidean.
    #[arg(long)]
    metric: Option<String>,
    /// Weight k of the anticipation term.
    #[arg(long)]
    k: Option<f64>,
    /// Do not record each DQN agent's history (robot_<k>/history.csv in the run directory).
    #[arg(long)]
    no_history: bool,
    /// The `arena-agent` executable (default: next to `arena`).
    #[arg(long, value_name = "FILE")]
    agent_bin: Option<PathBuf>,
    /// Agents' language: rust, python, or mixed (robot 0 Rust, robot 1 Python, …).
    #[arg(long, value_enum, default_value = "rust")]
    agents: run::AgentKind,
    /// Python interpreter with `arena_agent` installed (default: the `python` beside `arena`, as
    /// in the virtual environment the wheel installed it in, else <repo>/.venv/bin/python).
    #[arg(long, value_name = "FILE")]
    python: Option<PathBuf>,
    /// Extra argument passed to every agent (repeatable), e.g. `--agent-arg=--speed-mps=0.2`.
    #[arg(long = "agent-arg", value_name = "ARG", allow_hyphen_values = true)]
    agent_args: Vec<String>,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    #[command(flatten)]
    view: ViewFlags,
    /// The secure profile with credentials made for this run (mutual TLS, a random password
    /// per robot, the access-control list), in a private temporary directory removed at the
    /// end: none of them goes into the run directory.
    #[arg(long)]
    secure: bool,
}

fn main() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info,zenoh=warn"));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_writer(std::io::stderr)
        .init();
    if let Err(e) = real_main() {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn cancel_on_ctrl_c() -> Arc<AtomicBool> {
    let cancel = Arc::new(AtomicBool::new(false));
    let flag = cancel.clone();
    if let Err(e) = ctrlc::set_handler(move || flag.store(true, Ordering::Relaxed)) {
        tracing::warn!("cannot install the Ctrl-C handler: {e}");
    }
    cancel
}

fn real_main() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Cmd::Serve(mut args) => {
            let config = args.config.resolve()?;
            if args.config.print_config {
                print!("{}", config.to_toml());
                return Ok(());
            }
            let mut viewer_cfg = Vec::new();
            if let Some(credentials) = &args.secure {
                let tls = arena_server::secure::Tls {
                    dir: args.tls.clone().context(
                        "--secure needs --tls DIR (the server's certificate and key and the \
                         authority's certificate: `arena certs DIR` makes them)",
                    )?,
                    mutual: args.mtls,
                };
                if args.connect.listen.is_empty() {
                    args.connect.listen =
                        vec![arena_transport::DEFAULT_ENDPOINT.replacen("tcp/", "tls/", 1)];
                }
                arena_server::secure::check_tls_listen(&args.connect.listen)?;
                // Appended after the user's --cfg items: nothing can loosen the profile.
                let cfg = arena_server::secure::server_cfg(
                    credentials,
                    &args.connect.prefix,
                    config.sim.robot_count,
                    &tls,
                )?;
                args.connect.cfg.extend(cfg);
                if args.view.view {
                    viewer_cfg = arena_server::secure::viewer_cfg(credentials, &tls)?;
                }
                tracing::info!(
                    "secure profile: router over TLS{}, user/password authentication and per-robot access control",
                    if tls.mutual { " (mutual)" } else { "" }
                );
            }
            let out_dir = args
                .config
                .out
                .clone()
                .unwrap_or_else(|| PathBuf::from("runs").join(run::run_id(config.sim.seed)));
            let listening = net::listen(ServeOptions {
                config,
                connect: args.connect.clone(),
                out_dir,
                progress: Arc::new(AtomicU64::new(0)),
                cancel: cancel_on_ctrl_c(),
            })?;
            let viewer = match args.view.address() {
                Some(http) => {
                    let requested = args
                        .connect
                        .listen
                        .first()
                        .map_or(arena_transport::DEFAULT_ENDPOINT, String::as_str);
                    let endpoint = listening.endpoint(requested)?;
                    Some(arena_server::view::beside(
                        &endpoint,
                        &args.connect,
                        &viewer_cfg,
                        &http,
                    )?)
                }
                None => None,
            };
            let outcome = listening.run();
            if let Some(viewer) = viewer {
                viewer.close();
            }
            report(&outcome?);
        }
        Cmd::Run(args) => {
            let config = args.config.resolve()?;
            if args.config.print_config {
                print!("{}", config.to_toml());
                return Ok(());
            }
            let agents = run::AgentLaunch::resolve(args.agents, args.agent_bin, args.python)?;
            let mut agent_args = vec!["--policy".to_string(), args.policy.clone()];
            if args.policy == "dqn" {
                agent_args.extend(["--anticipation".into(), args.anticipation.clone()]);
                if let Some(model) = &args.model {
                    agent_args.extend(["--model".into(), model.clone()]);
                }
                if let Some(metric) = &args.metric {
                    agent_args.extend(["--metric".into(), metric.clone()]);
                }
                if let Some(k) = args.k {
                    agent_args.extend(["--k".into(), k.to_string()]);
                }
                if !args.no_history {
                    agent_args
                        .extend(["--record".into(), "{run}/robot_{robot}/history.csv".into()]);
                }
            } else if args.anticipation != "none" || args.model.is_some() {
                anyhow::bail!("--anticipation and --model need --policy dqn");
            }
            agent_args.extend(args.agent_args.iter().cloned());
            let outcome = run::run(
                run::RunOptions {
                    config,
                    connect: args.connect,
                    out_dir: args.config.out.clone(),
                    agents,
                    agent_args,
                    progress_bar: !args.quiet,
                    progress: None,
                    view: args.view.address(),
                    secure: args.secure,
                },
                cancel_on_ctrl_c(),
            )
            .context("the run failed")?;
            report(&outcome);
        }
        Cmd::Paper(args) => {
            let study = arena_server::study::StudyFile::parse(arena_server::study::PAPER_STUDY)?;
            run_study(
                study,
                arena_server::study::PAPER_STUDY.to_string(),
                Some(args.seeds),
                Some(args.turn_radps),
                Some(args.agents),
                args.common,
            )?;
        }
        Cmd::Study(args) => {
            let (study, text) = arena_server::study::StudyFile::read(&args.file)?;
            run_study(
                study,
                text,
                args.seeds,
                args.turn_radps,
                args.agents,
                args.common,
            )?;
        }
        Cmd::View(args) => view(args)?,
        Cmd::Report { dir } => {
            let report = arena_server::report::write(&dir)?;
            println!("report: {}", report.display());
        }
        Cmd::Certs(args) => {
            let names: Vec<&str> = if args.names.is_empty() {
                arena_server::certs::LOOPBACK_NAMES.to_vec()
            } else {
                args.names.iter().map(String::as_str).collect()
            };
            arena_server::certs::generate(&args.dir, args.robots, &names)?;
            println!(
                "credentials for {} robots and the viewer in {} (server certificate for {})",
                args.robots,
                args.dir.display(),
                names.join(", ")
            );
        }
    }
    Ok(())
}

/// `arena view`: serves the page until Ctrl-C.
fn view(args: ViewArgs) -> Result<()> {
    use arena_server::view::{live::Live, replay::Replay, Source, Viewer};
    let source = match &args.run_dir {
        Some(dir) => Source::Replay(Replay::load(dir)?),
        None => Source::Live(Live::open(&args.connect)?),
    };
    let viewer = Viewer::start(source, &args.http)?;
    match &args.run_dir {
        Some(dir) => println!("replay of {}: {}", dir.display(), viewer.url()),
        None => println!("live viewer: {}", viewer.url()),
    }
    println!("(Ctrl-C to stop)");
    let cancel = cancel_on_ctrl_c();
    while !cancel.load(Ordering::Relaxed) {
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    viewer.close();
    Ok(())
}

/// `arena paper` and `arena study`: checks the flags, runs (or resumes) the study, prints where
/// the report is.
fn run_study(
    study: arena_server::study::StudyFile,
    study_text: String,
    seeds: Option<u64>,
    turn_radps: Option<f64>,
    agents_kind: Option<run::AgentKind>,
    args: StudyFlags,
) -> Result<()> {
    if turn_radps.is_some_and(|t| !(t.is_finite() && t >= 0.0)) {
        anyhow::bail!("--turn-radps must be a finite rate >= 0");
    }
    let mut base = match &args.config {
        Some(path) => ServerConfig::from_file(path)?,
        None => ServerConfig::default(),
    };
    // A study's runs write no run.mcap unless asked (`--mcap`, or `--set run.mcap=true`).
    base.run.mcap = args.mcap;
    let config = overrides::apply(&base, &args.set)?;
    config.validate()?;
    // The launch's kind is only a default: each variant's language is in the plan.
    let agents = run::AgentLaunch::resolve(
        agents_kind.unwrap_or(run::AgentKind::Rust),
        args.agent_bin,
        args.python,
    )?;
    let out = args.out.unwrap_or_else(|| {
        PathBuf::from("runs").join(format!(
            "{}-{}",
            study.name,
            run::run_id(0).trim_end_matches("-seed0")
        ))
    });
    let jobs = args.jobs.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    if args.quick {
        eprintln!("--quick: the study's small version, NOT the paper's length");
    }
    let started = std::time::Instant::now();
    let report = arena_server::study::study(
        arena_server::study::StudyOptions {
            study,
            study_text,
            seeds,
            ticks: args.ticks,
            quick: args.quick,
            epochs: args.epochs,
            turn_radps,
            agents_kind: agents_kind.map(|k| k.as_str().to_string()),
            out,
            jobs,
            agents,
            config,
            progress_bar: !args.quiet,
            secure: args.secure,
        },
        cancel_on_ctrl_c(),
    )?;
    println!(
        "done in {:.1} s; report: {}",
        started.elapsed().as_secs_f64(),
        report.display()
    );
    Ok(())
}

fn report(outcome: &net::Outcome) {
    let s = &outcome.summary;
    println!(
        "{}: {} ticks in {:.1} s ({:.0} ticks/s); collisions (robot-caused reflex triggers): {}, \
         wall triggers: {}, contacts robot-robot/robot-wall: {}/{}, rejected commands: {}",
        s.status,
        s.ticks_completed,
        s.wall_secs,
        s.ticks_per_sec,
        s.events.reflex_triggers_robot,
        s.events.reflex_triggers_wall,
        s.events.contacts_robot_robot,
        s.events.contacts_robot_wall,
        s.rejected_total
    );
    if let Some(m) = &s.metrics {
        let fmt = |v: Option<f64>| v.map(|x| format!("{x:+.3}")).unwrap_or_else(|| "-".into());
        println!("segment  ticks            collisions  per robot: collisions / reward mean ± std (agent's)");
        for seg in &m.segments {
            let robots: Vec<String> = seg
                .robots
                .iter()
                .map(|r| {
                    let (mean, std, _) = r.reward();
                    format!(
                        "{} / {} ± {}",
                        r.collisions,
                        fmt(mean),
                        fmt(std).trim_start_matches('+')
                    )
                })
                .collect();
            println!(
                "{:>7}{} {:>6}..{:<8} {:>10}  {}",
                seg.segment,
                if m.optimum_segment == Some(seg.segment) {
                    "*"
                } else {
                    " "
                },
                seg.start_tick,
                seg.end_tick,
                seg.collisions,
                robots.join("   ")
            );
        }
        match m.window.collisions {
            Some(c) => println!(
                "collisions from tick {} to {}: {c}  (* = optimum segment)",
                m.window.start_tick, m.window.end_tick
            ),
            None => println!(
                "collisions from tick {}: none recorded (the run ended at tick {})  (* = optimum segment)",
                m.window.start_tick, m.window.end_tick
            ),
        }
    }
    let ids: Vec<String> = s
        .self_identification
        .iter()
        .enumerate()
        .filter(|(_, id)| id.scored > 0)
        .map(|(k, id)| {
            format!(
                "robot {k} {:.2} %",
                100.0 * id.correct as f64 / id.scored as f64
            )
        })
        .collect();
    if !ids.is_empty() {
        println!("self-identification accuracy: {}", ids.join(", "));
    }
    println!("records: {}", outcome.dir.display());
}

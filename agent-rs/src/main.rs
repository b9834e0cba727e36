//! `arena-agent`: drive robot K of an arena with a policy, or train an LSTM predictor.

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::{bail, Context, Result};
use arena_agent::agent_record::{agent_record, write_agent_record};
use arena_agent::learner::{Learner, LearnerConfig};
use arena_agent::link::{self, LinkOptions};
use arena_agent::policy::{Avoid, Orca, Policy, RandomTurns, Straight, PAPER_LINEAR_MPS};
use arena_agent::train::{train_lstm, TrainLstmOptions};
use arena_core::{AnticipationConfig, CrCredit, CrSource, LstmInputs, Metric, PoseOrder};
use arena_nn::TrainConfig;
use arena_transport::ConnectArgs;
use clap::{Args, Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "arena-agent",
    version,
    about = "Arena robot agent (Rust): scripted policies or the paper's DQN + LSTM anticipation",
    args_conflicts_with_subcommands = true
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Cmd>,
    #[command(flatten)]
    run: RunArgs,
}

#[derive(Subcommand)]
enum Cmd {
    /// Train the LSTM predictor on recorded histories (`--record` files).
    TrainLstm(TrainArgs),
    /// Decide recorded observations instead of a live arena's, printing one JSON line per tick
    /// (see `arena_agent::twin`; for the tests that compare the Rust and the Python agent).
    #[command(hide = true)]
    Twin(Box<TwinArgs>),
}

#[derive(Args)]
struct TwinArgs {
    /// Observations of one robot, in tick order (`[u32 LE length][CDR]` records).
    #[arg(long, value_name = "FILE")]
    observations: PathBuf,
    #[command(flatten)]
    run: RunArgs,
}

/// The options of a run. Serialised (by their long names, underscores) into `agent.json`'s
/// `options`, with the connection flags added by [`options`].
#[derive(Args, serde::Serialize)]
struct RunArgs {
    /// Robot index to drive.
    #[arg(long)]
    robot: Option<usize>,
    /// Policy: `dqn` (the paper's agent), `straight`, `random` (uniform over the paper's
    /// three turn rates), `avoid` (a reactive baseline: turn towards the open side) or `orca`
    /// (optimal reciprocal collision avoidance, mapped to the nearest of the three actions).
    #[arg(long, default_value = "random")]
    policy: String,
    /// Seed of every random draw of the agent: the weights and the policy's draws with the
    /// replay sampling each use a seed derived from it (arena_core::derive_seed).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Forward speed in m/s.
    #[arg(long, default_value_t = PAPER_LINEAR_MPS)]
    speed_mps: f64,
    /// Turn rate of the turning actions in rad/s: the actions are [-turn, 0, +turn] (the
    /// paper's 0.15 by default).
    #[arg(long, default_value_t = arena_agent::core::TURN_RADPS)]
    turn_radps: f64,
    /// Anticipation: `none`, `lstm` (Cr from the LSTM's prediction; needs --model), or a
    /// control without a model: `hindsight` (the positions actually observed at the predicted
    /// tick), `present` (the present positions: distance shaping, no prediction) or
    /// `constant_velocity` (each position extrapolated from the last two ticks).
    #[arg(long, default_value = "none")]
    anticipation: String,
    /// Which transition Cr is credited to: `previous_action` (the paper as implemented: a
    /// prediction made before a_t is chosen, credited to a_{t-1}) or `chosen_action`
    /// (action-aware: Cr about the action about to be applied, credited to it; with lstm it
    /// needs a model trained with `train-lstm --inputs action`). Ignored with none.
    #[arg(long, default_value = "previous_action")]
    cr_credit: CrCredit,
    /// LSTM predictor (safetensors, from `train-lstm` or the Python agent).
    #[arg(long, value_name = "FILE")]
    model: Option<PathBuf>,
    /// Distance of the anticipation term: euclidean, manhattan, squared_euclidean.
    #[arg(long, default_value = "euclidean")]
    metric: Metric,
    /// Weight k of the anticipation term Cr in the Bellman target.
    #[arg(long, default_value_t = 1.0)]
    k: f64,
    /// Cr is --danger-cr below this separation (m; m² for squared_euclidean).
    #[arg(long, default_value_t = 0.225)]
    danger_threshold: f64,
    /// Cr is --caution-cr below this separation (and not below --danger-threshold).
    #[arg(long, default_value_t = 0.45)]
    caution_threshold: f64,
    /// Cr when the robots are predicted to collide.
    #[arg(long, default_value_t = -0.2, allow_negative_numbers = true)]
    danger_cr: f64,
    /// Cr when they are predicted close.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    caution_cr: f64,
    /// Cr when they are predicted apart.
    #[arg(long, default_value_t = 0.2, allow_negative_numbers = true)]
    clear_cr: f64,
    /// Order of the two poses in the state: self_first (default) or received.
    #[arg(long, default_value = "self_first")]
    pose_order: PoseOrder,
    /// Record the 8 LSTM features per tick to this CSV.
    #[arg(long, value_name = "FILE")]
    record: Option<PathBuf>,
    /// Save the DQN here when the run ends (safetensors).
    #[arg(long, value_name = "FILE")]
    save_model: Option<PathBuf>,
    /// Start from this DQN instead of fresh weights.
    #[arg(long, value_name = "FILE")]
    load_model: Option<PathBuf>,
    /// Transitions stored before training starts.
    #[arg(long, default_value_t = 1000)]
    warmup_steps: usize,
    /// Sync the target network every N train steps (0: no target network).
    #[arg(long, default_value_t = 1000)]
    target_sync_steps: u64,
    /// Replay buffer capacity.
    #[arg(long, default_value_t = 10_000)]
    buffer_capacity: usize,
    /// Seconds to wait for the server before giving up: at the start, and again whenever its
    /// token goes before the run is over (a lost link; the agent then re-attaches).
    #[arg(long, default_value_t = 30.0)]
    wait_server_secs: f64,
    /// Describe this agent (robot, version, commit, options, hyper-parameters) in this JSON
    /// file when it starts, before it looks for the server.
    #[arg(long, value_name = "FILE")]
    agent_record: Option<PathBuf>,
    #[command(flatten)]
    #[serde(skip)]
    connect: ConnectArgs,
}

#[derive(Args)]
struct TrainArgs {
    /// History CSV files (tick order), e.g. runs/<id>/robot_0/history.csv.
    #[arg(long, required = true, num_args = 1..)]
    data: Vec<PathBuf>,
    /// Model file to write.
    #[arg(long, value_name = "MODEL.safetensors")]
    out: PathBuf,
    /// Per-epoch losses CSV (default: <out>.losses.csv).
    #[arg(long, value_name = "FILE")]
    losses_csv: Option<PathBuf>,
    /// Epochs (the paper's 50).
    #[arg(long, default_value_t = 50)]
    epochs: usize,
    /// Minibatch size.
    #[arg(long, default_value_t = 32)]
    batch_size: usize,
    /// Adam learning rate.
    #[arg(long, default_value_t = 5e-4)]
    lr: f64,
    /// L2 weight decay (PyTorch Adam semantics).
    #[arg(long, default_value_t = 1e-5)]
    weight_decay: f64,
    /// Fraction of the data, from its end, used for validation (chronological split).
    #[arg(long, default_value_t = 0.2)]
    val_fraction: f64,
    /// Stop after N epochs without validation improvement (off by default, as in the paper).
    #[arg(long, value_name = "N")]
    early_stopping: Option<usize>,
    /// Seed of the training: the initialisation and the batch order with the dropout masks
    /// each use a seed derived from it (arena_core::derive_seed).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// What the (v, ω) inputs are: `observed` (each row's measured velocity, the paper) or
    /// `action` (each row's velocity replaced by the next row's: the velocity after the
    /// row's action; for agents with --cr-credit chosen_action). Recorded in the model file.
    #[arg(long, default_value = "observed")]
    inputs: LstmInputs,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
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

fn real_main() -> Result<()> {
    let cli = Cli::parse();
    match cli.command {
        Some(Cmd::TrainLstm(args)) => train(args),
        Some(Cmd::Twin(args)) => twin(*args),
        None => run(cli.run),
    }
}

/// Every option of `cli` by its long name (underscores) with the value used.
fn options(cli: &RunArgs) -> Result<BTreeMap<String, serde_json::Value>> {
    let serde_json::Value::Object(fields) = serde_json::to_value(cli)? else {
        bail!("the options do not serialise to an object");
    };
    let mut options: BTreeMap<_, _> = fields.into_iter().collect();
    let c = &cli.connect;
    let connect = [
        ("mode", c.mode.map(|m| m.as_str()).into()),
        ("listen", c.listen.clone().into()),
        ("connect", c.connect.clone().into()),
        (
            "zenoh_config",
            c.zenoh_config
                .as_ref()
                .map(|p| p.display().to_string())
                .into(),
        ),
        ("cfg", c.cfg.clone().into()),
        ("prefix", c.prefix.clone().into()),
    ];
    options.extend(connect.map(|(k, v)| (k.to_string(), v)));
    Ok(options)
}

/// Writes `--agent-record`, if asked for.
fn record_agent(cli: &RunArgs, robot: usize, policy: &dyn Policy) -> Result<()> {
    if let Some(path) = &cli.agent_record {
        let record = agent_record(robot, options(cli)?, policy.hyperparameters());
        write_agent_record(path, &record)
            .with_context(|| format!("--agent-record {}", path.display()))?;
    }
    Ok(())
}

fn run(cli: RunArgs) -> Result<()> {
    let Some(robot) = cli.robot else {
        bail!("--robot K is required (or use the train-lstm subcommand)");
    };
    let mut policy = build_policy(&cli)?;
    record_agent(&cli, robot, policy.as_ref())?;
    let opts = LinkOptions {
        robot,
        connect: cli.connect,
        wait_server: Duration::from_secs_f64(cli.wait_server_secs),
    };
    link::run(&opts, policy.as_mut())?;
    Ok(())
}

fn twin(args: TwinArgs) -> Result<()> {
    let cli = args.run;
    let Some(robot) = cli.robot else {
        bail!("--robot K is required");
    };
    let observations = arena_agent::twin::read_observations(&args.observations)?;
    let mut policy = build_policy(&cli)?;
    record_agent(&cli, robot, policy.as_ref())?;
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    arena_agent::twin::run(policy.as_mut(), &observations, &mut out)
}

/// Checks the options and builds the policy they ask for.
fn build_policy(cli: &RunArgs) -> Result<Box<dyn Policy>> {
    if !(cli.wait_server_secs.is_finite() && cli.wait_server_secs > 0.0) {
        bail!("--wait-server-secs must be positive");
    }
    if !(cli.turn_radps.is_finite() && cli.turn_radps >= 0.0) {
        bail!("--turn-radps must be a finite rate >= 0");
    }
    let (source, model) = match cli.anticipation.as_str() {
        "none" => (CrSource::Lstm, None),
        "lstm" => match &cli.model {
            Some(path) => (CrSource::Lstm, Some(path.clone())),
            None => bail!("--anticipation lstm needs --model FILE (train one with train-lstm)"),
        },
        other => match other.parse::<CrSource>() {
            Ok(source) => (source, None),
            Err(_) => bail!(
                "unknown --anticipation {other:?}: expected one of {}",
                CrSource::CLI_CHOICES.join(", ")
            ),
        },
    };
    let anticipation = AnticipationConfig {
        source,
        credit: cli.cr_credit,
        metric: cli.metric,
        danger_threshold: cli.danger_threshold,
        caution_threshold: cli.caution_threshold,
        danger_cr: cli.danger_cr,
        caution_cr: cli.caution_cr,
        clear_cr: cli.clear_cr,
        k: cli.k,
    };
    if let Err(e) = anticipation.validate() {
        bail!(
            "bad anticipation flags (--danger-threshold, --caution-threshold, --danger-cr, \
             --caution-cr, --clear-cr, --k): {e}"
        );
    }
    let policy: Box<dyn Policy> = match cli.policy.as_str() {
        "straight" => Box::new(Straight {
            linear_mps: cli.speed_mps,
        }),
        "random" => Box::new(RandomTurns::with_turn(
            cli.speed_mps,
            cli.turn_radps,
            cli.seed,
        )),
        "avoid" => Box::new(Avoid {
            linear_mps: cli.speed_mps,
            turn_radps: cli.turn_radps,
            ..Avoid::default()
        }),
        "orca" => Box::new(Orca::with_speeds(cli.speed_mps, cli.turn_radps)?),
        "dqn" => {
            let mut config = LearnerConfig {
                seed: cli.seed,
                warmup_steps: cli.warmup_steps,
                buffer_capacity: cli.buffer_capacity,
                linear_mps: cli.speed_mps,
                turn_radps: cli.turn_radps,
                model,
                load_model: cli.load_model.clone(),
                save_model: cli.save_model.clone(),
                record: cli.record.clone(),
                ..LearnerConfig::default()
            };
            config.dqn.target_sync_steps = cli.target_sync_steps;
            config.state.order = cli.pose_order;
            config.anticipation = anticipation;
            Box::new(Learner::new(config)?)
        }
        other => {
            bail!("unknown --policy {other:?}: expected dqn, straight, random, avoid or orca")
        }
    };
    if cli.policy != "dqn" && (cli.record.is_some() || cli.model.is_some()) {
        bail!("--record and --model need --policy dqn");
    }
    Ok(policy)
}

fn train(args: TrainArgs) -> Result<()> {
    let opts = TrainLstmOptions {
        data: args.data,
        out: args.out,
        losses_csv: args.losses_csv,
        train: TrainConfig {
            epochs: args.epochs,
            batch_size: args.batch_size,
            lr: args.lr,
            weight_decay: args.weight_decay,
            val_fraction: args.val_fraction,
            early_stopping_patience: args.early_stopping,
            seed: 0,
        },
        seed: args.seed,
        inputs: args.inputs,
    };
    let bar = if args.quiet {
        indicatif::ProgressBar::hidden()
    } else {
        indicatif::ProgressBar::new(opts.train.epochs as u64)
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} epoch {pos}/{len}  {msg}",
        )
        .expect("valid template"),
    );
    let outcome = train_lstm(&opts, |epoch| {
        bar.set_position(epoch.epoch as u64);
        bar.set_message(format!(
            "train {:.4}  val {}",
            epoch.train_loss,
            epoch
                .val_loss
                .map(|v| format!("{v:.4}"))
                .unwrap_or_else(|| "-".into())
        ));
    })?;
    bar.finish_and_clear();
    let r = &outcome.report;
    println!(
        "trained on {} windows ({} train / {} validation), {} epochs{}",
        outcome.samples,
        r.n_train,
        r.n_val,
        r.epochs.len(),
        if r.stopped_early {
            " (stopped early)"
        } else {
            ""
        }
    );
    match (r.final_val_rmse, outcome.baseline_rmse_m) {
        (Some(rmse), Some(base)) => {
            println!("test RMSE {rmse:.4} m (constant-velocity baseline {base:.4} m)")
        }
        (Some(rmse), None) => println!("test RMSE {rmse:.4} m"),
        _ => println!("no validation split: no test RMSE"),
    }
    println!("model: {}", opts.out.display());
    println!("losses: {}", outcome.losses_csv.display());
    println!("outcome: {}", outcome.outcome_json.display());
    Ok(())
}

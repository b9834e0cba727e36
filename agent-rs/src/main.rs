//! `arena-agent`: drive robot K of an arena with a policy (or several robots, one thread each:
//! `--robots`), or train an LSTM predictor.

use std::time::Duration;

use anyhow::{bail, Context, Result};
use arena_agent_rs::agent_record::{agent_record, write_agent_record};
use arena_agent_rs::learner::{Learner, LearnerConfig};
use arena_agent_rs::link::{self, LinkOptions};
use arena_agent_rs::options::{self, Cli, Cmd, RunArgs, TrainArgs, TwinArgs};
use arena_agent_rs::policy::{Avoid, Orca, Policy, RandomTurns, Straight};
use arena_agent_rs::train::{train_lstm, TrainLstmOptions};
use arena_core::{agent_seed, AnticipationConfig, CrSource};
use arena_nn::TrainConfig;
use clap::Parser;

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

/// Writes `--agent-record`, if asked for.
fn record_agent(cli: &RunArgs, robot: usize, policy: &dyn Policy) -> Result<()> {
    if let Some(path) = &cli.agent_record {
        let options = cli.options().context("the options do not serialise")?;
        let record = agent_record(robot, options, policy.hyperparameters());
        write_agent_record(path, record)
            .with_context(|| format!("--agent-record {}", path.display()))?;
    }
    Ok(())
}

fn run(cli: RunArgs) -> Result<()> {
    if let Some(list) = &cli.robots {
        let run_seed = cli.run_seed.context("--robots needs --run-seed")?;
        return run_many(list, run_seed);
    }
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

/// `--robots LIST`: every robot of the list on a thread of its own, each run from the command
/// line it would have as its own process ([`options::robot_command_line`]): its own Zenoh
/// session, policy, random streams and records; the threads share nothing mutable. Returns when
/// every robot's run has ended; fails with the first robot's error.
fn run_many(list: &str, run_seed: u64) -> Result<()> {
    let robots = options::parse_robot_list(list).map_err(anyhow::Error::msg)?;
    let args: Vec<String> = std::env::args().collect();
    let runs = robots
        .iter()
        .map(|&robot| {
            let line = options::robot_command_line(&args, robot, agent_seed(run_seed, robot));
            Cli::try_parse_from(line)
                .map(|cli| cli.run)
                .with_context(|| format!("robot {robot}'s command line"))
        })
        .collect::<Result<Vec<_>>>()?;
    std::thread::scope(|scope| {
        let threads: Vec<_> = robots
            .iter()
            .zip(runs)
            .map(|(&robot, cli)| {
                let thread = std::thread::Builder::new().name(format!("robot_{robot}"));
                thread
                    .spawn_scoped(scope, move || run(cli))
                    .with_context(|| format!("cannot start robot {robot}'s thread"))
            })
            .collect::<Result<_>>()?;
        let mut first_error = None;
        for (robot, thread) in robots.iter().zip(threads) {
            let result = match thread.join() {
                Ok(result) => result.with_context(|| format!("robot {robot}")),
                Err(_) => Err(anyhow::anyhow!("robot {robot}: its thread panicked")),
            };
            if let Err(e) = result {
                eprintln!("error: {e:#}");
                first_error.get_or_insert(e);
            }
        }
        first_error.map_or(Ok(()), Err)
    })
}

fn twin(args: TwinArgs) -> Result<()> {
    let cli = args.run;
    let Some(robot) = cli.robot else {
        bail!("--robot K is required");
    };
    let observations = arena_agent_rs::twin::read_observations(&args.observations)?;
    let mut policy = build_policy(&cli)?;
    record_agent(&cli, robot, policy.as_ref())?;
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    arena_agent_rs::twin::run(policy.as_mut(), &observations, &mut out)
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

//! The agent's options, declared once: `arena-agent`'s command line (clap) is this module's
//! [`Cli`]; the Python agent builds its `argparse` parsers from [`schema`] (through its native
//! module); `arena run` takes a few of them itself ([`run_args`]) and hands them on; `agent.json`
//! records them by their long names ([`RunArgs::options`]). A test in each language checks that
//! both command lines accept the same flags with the same defaults and describe themselves the
//! same way (`agent-py/tests/test_cli.py`).

use std::any::TypeId;
use std::collections::BTreeMap;
use std::path::PathBuf;

use arena_core::{CrCredit, CrSource, LstmInputs, Metric, PoseOrder};
use arena_transport::ConnectArgs;
use clap::builder::{PossibleValuesParser, TypedValueParser};
use clap::{ArgAction, Args, CommandFactory, Parser, Subcommand};
use serde::Serialize;

use crate::policy::PAPER_LINEAR_MPS;

/// The policies an agent runs: the learning agent and the scripted ones.
pub const POLICIES: [&str; 5] = ["dqn", "straight", "random", "avoid", "orca"];

/// A value among `names`, parsed into `T` (clap lists the names in the help and the schema).
fn choice<T>(names: impl IntoIterator<Item = &'static str>) -> impl TypedValueParser<Value = T>
where
    T: std::str::FromStr + Clone + Send + Sync + 'static,
    T::Err: std::fmt::Debug,
{
    PossibleValuesParser::new(names).map(|s| s.parse::<T>().expect("every possible value parses"))
}

/// `arena-agent`'s command line: the declaration of every option of the agent, in either
/// language.
#[derive(Parser)]
#[command(
    name = "arena-agent",
    version,
    about = "Arena robot agent (Rust): scripted policies or the paper's DQN + LSTM anticipation",
    args_conflicts_with_subcommands = true
)]
pub struct Cli {
    /// A subcommand; none: drive a robot (`run`).
    #[command(subcommand)]
    pub command: Option<Cmd>,
    /// The options of a run.
    #[command(flatten)]
    pub run: RunArgs,
}

/// The subcommands besides running.
#[derive(Subcommand)]
pub enum Cmd {
    /// Train the LSTM predictor on recorded histories (`--record` files).
    TrainLstm(TrainArgs),
    /// Decide recorded observations instead of a live arena's, printing one JSON line per tick
    /// (see `arena_agent_rs::twin`; for the tests that compare the Rust and the Python agent).
    #[command(hide = true)]
    Twin(Box<TwinArgs>),
}

/// `twin`: a run's options and the recorded observations to decide.
#[derive(Args)]
pub struct TwinArgs {
    /// Observations of one robot, in tick order (`[u32 LE length][CDR]` records).
    #[arg(long, value_name = "FILE")]
    pub observations: PathBuf,
    /// The options of the run.
    #[command(flatten)]
    pub run: RunArgs,
}

/// The options of a run. Serialised (by their long names, underscores) into `agent.json`'s
/// `options` ([`RunArgs::options`]), the connection flags with them.
#[derive(Args, serde::Serialize)]
pub struct RunArgs {
    /// Robot index to drive.
    #[arg(long)]
    pub robot: Option<usize>,
    /// Drive several robots from this one process (`0-15`, `0,2,5`, `0-3,8`): each on its own
    /// thread with its own Zenoh session, policy and random streams, exactly as if each were its
    /// own process given `--robot K --seed <agent seed of K>` with `{robot}` in every argument
    /// replaced by K (nothing is shared between them). Needs --run-seed. Rust agent only.
    #[arg(long, value_name = "LIST", conflicts_with_all = ["robot", "seed"], requires = "run_seed")]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub robots: Option<String>,
    /// With --robots: the run's seed; robot K's --seed is derived from it as `arena run`
    /// derives it (arena_core::agent_seed).
    #[arg(long, requires = "robots")]
    #[serde(skip_serializing_if = "Option::is_none")]
    pub run_seed: Option<u64>,
    /// Policy: `dqn` (the paper's agent), `straight`, `random` (uniform over the paper's
    /// three turn rates), `avoid` (a reactive baseline: turn towards the open side) or `orca`
    /// (optimal reciprocal collision avoidance, mapped to the nearest of the three actions).
    #[arg(long, default_value = "random", value_parser = PossibleValuesParser::new(POLICIES))]
    pub policy: String,
    /// Seed of every random draw of the agent: the weights and the policy's draws with the
    /// replay sampling each use a seed derived from it (arena_core::derive_seed).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Forward speed in m/s.
    #[arg(long, default_value_t = PAPER_LINEAR_MPS)]
    pub speed_mps: f64,
    /// Turn rate of the turning actions in rad/s: the actions are [-turn, 0, +turn] (the
    /// paper's 0.15 by default).
    #[arg(long, default_value_t = arena_core::TURN_RADPS)]
    pub turn_radps: f64,
    /// Anticipation: `none`, `lstm` (Cr from the LSTM's prediction; needs --model), or a
    /// control without a model: `hindsight` (the positions actually observed at the predicted
    /// tick), `present` (the present positions: distance shaping, no prediction) or
    /// `constant_velocity` (each position extrapolated from the last two ticks).
    #[arg(long, default_value = "none", value_parser = PossibleValuesParser::new(CrSource::CLI_CHOICES))]
    pub anticipation: String,
    /// Which transition Cr is credited to: `previous_action` (the paper as implemented: a
    /// prediction made before a_t is chosen, credited to a_{t-1}) or `chosen_action`
    /// (action-aware: Cr about the action about to be applied, credited to it; with lstm it
    /// needs a model trained with `train-lstm --inputs action`). Ignored with none.
    #[arg(long, default_value = "previous_action", value_parser = choice::<CrCredit>(CrCredit::ALL.map(CrCredit::as_str)))]
    pub cr_credit: CrCredit,
    /// LSTM predictor (safetensors, from `train-lstm` or the Python agent).
    #[arg(long, value_name = "FILE")]
    pub model: Option<PathBuf>,
    /// Distance of the anticipation term: euclidean, manhattan, squared_euclidean.
    #[arg(long, default_value = "euclidean", value_parser = choice::<Metric>(Metric::ALL.map(Metric::as_str)))]
    pub metric: Metric,
    /// Weight k of the anticipation term Cr in the Bellman target.
    #[arg(long, default_value_t = 1.0)]
    pub k: f64,
    /// Cr is --danger-cr below this separation (m; m² for squared_euclidean).
    #[arg(long, default_value_t = 0.225)]
    pub danger_threshold: f64,
    /// Cr is --caution-cr below this separation (and not below --danger-threshold).
    #[arg(long, default_value_t = 0.45)]
    pub caution_threshold: f64,
    /// Cr when the robots are predicted to collide.
    #[arg(long, default_value_t = -0.2, allow_negative_numbers = true)]
    pub danger_cr: f64,
    /// Cr when they are predicted close.
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub caution_cr: f64,
    /// Cr when they are predicted apart.
    #[arg(long, default_value_t = 0.2, allow_negative_numbers = true)]
    pub clear_cr: f64,
    /// Order of the two poses in the state: self_first (default) or received.
    #[arg(long, default_value = "self_first", value_parser = choice::<PoseOrder>(PoseOrder::ALL.map(PoseOrder::as_str)))]
    pub pose_order: PoseOrder,
    /// Record the 8 LSTM features per tick to this CSV.
    #[arg(long, value_name = "FILE")]
    pub record: Option<PathBuf>,
    /// Save the DQN here when the run ends (safetensors).
    #[arg(long, value_name = "FILE")]
    pub save_model: Option<PathBuf>,
    /// Start from this DQN instead of fresh weights.
    #[arg(long, value_name = "FILE")]
    pub load_model: Option<PathBuf>,
    /// Transitions stored before training starts.
    #[arg(long, default_value_t = 1000)]
    pub warmup_steps: usize,
    /// Sync the target network every N train steps (0: no target network).
    #[arg(long, default_value_t = 1000)]
    pub target_sync_steps: u64,
    /// Replay buffer capacity.
    #[arg(long, default_value_t = 10_000)]
    pub buffer_capacity: usize,
    /// Seconds to wait for the server before giving up: at the start, and again whenever its
    /// token goes before the run is over (a lost link; the agent then re-attaches).
    #[arg(long, default_value_t = 30.0)]
    pub wait_server_secs: f64,
    /// Describe this agent (robot, version, commit, options, hyper-parameters) in this JSON
    /// file when it starts, before it looks for the server.
    #[arg(long, value_name = "FILE")]
    pub agent_record: Option<PathBuf>,
    /// The connection flags.
    #[command(flatten)]
    #[serde(flatten)]
    pub connect: ConnectArgs,
}

/// `train-lstm`'s options.
#[derive(Args)]
pub struct TrainArgs {
    /// History CSV files (tick order), e.g. runs/<id>/robot_0/history.csv.
    #[arg(long, required = true, num_args = 1..)]
    pub data: Vec<PathBuf>,
    /// Model file to write.
    #[arg(long, value_name = "MODEL.safetensors")]
    pub out: PathBuf,
    /// Per-epoch losses CSV (default: <out>.losses.csv).
    #[arg(long, value_name = "FILE")]
    pub losses_csv: Option<PathBuf>,
    /// Epochs (the paper's 50).
    #[arg(long, default_value_t = 50)]
    pub epochs: usize,
    /// Minibatch size.
    #[arg(long, default_value_t = 32)]
    pub batch_size: usize,
    /// Adam learning rate.
    #[arg(long, default_value_t = 5e-4)]
    pub lr: f64,
    /// L2 weight decay (PyTorch Adam semantics).
    #[arg(long, default_value_t = 1e-5)]
    pub weight_decay: f64,
    /// Fraction of the data, from its end, used for validation (chronological split).
    #[arg(long, default_value_t = 0.2)]
    pub val_fraction: f64,
    /// Stop after N epochs without validation improvement (off by default, as in the paper).
    #[arg(long, value_name = "N")]
    pub early_stopping: Option<usize>,
    /// Seed of the training: the initialisation and the batch order with the dropout masks
    /// each use a seed derived from it (arena_core::derive_seed).
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// What the (v, ω) inputs are: `observed` (each row's measured velocity, the paper) or
    /// `action` (each row's velocity replaced by the next row's: the velocity after the
    /// row's action; for agents with --cr-credit chosen_action). Recorded in the model file.
    #[arg(long, default_value = "observed", value_parser = choice::<LstmInputs>(LstmInputs::ALL.map(LstmInputs::as_str)))]
    pub inputs: LstmInputs,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

impl RunArgs {
    /// Every option by its long name (underscores) with the value used, the connection flags
    /// included: `agent.json`'s `options`.
    pub fn options(&self) -> serde_json::Result<BTreeMap<String, serde_json::Value>> {
        serde_json::from_value(serde_json::to_value(self)?)
    }
}

/// The robots of a `--robots` list (`0-15`, `0,2,5`, `0-3,8`): ascending, each once.
pub fn parse_robot_list(list: &str) -> Result<Vec<usize>, String> {
    let mut robots = std::collections::BTreeSet::new();
    for part in list.split(',').map(str::trim) {
        let index = |s: &str| {
            s.trim()
                .parse::<usize>()
                .map_err(|_| format!("--robots {list:?}: {s:?} is not a robot index"))
        };
        let (first, last) = match part.split_once('-') {
            Some((a, b)) => (index(a)?, index(b)?),
            None => (index(part)?, index(part)?),
        };
        if first > last {
            return Err(format!("--robots {list:?}: the range {part:?} is empty"));
        }
        robots.extend(first..=last);
    }
    Ok(robots.into_iter().collect())
}

/// The command line of robot `robot` of a `--robots` process, as one process of its own would
/// be started: `args` (the whole command line, program first) without `--robots`/`--run-seed`,
/// `{robot}` replaced by the index in every argument, and `--robot K --seed SEED` added.
pub fn robot_command_line(args: &[String], robot: usize, seed: u64) -> Vec<String> {
    let mut out = Vec::with_capacity(args.len() + 4);
    let mut skip_value = false;
    for (i, arg) in args.iter().enumerate() {
        if skip_value {
            skip_value = false;
            continue;
        }
        if i > 0 && (arg == "--robots" || arg == "--run-seed") {
            skip_value = true;
            continue;
        }
        if i > 0 && (arg.starts_with("--robots=") || arg.starts_with("--run-seed=")) {
            continue;
        }
        out.push(arg.replace("{robot}", &robot.to_string()));
    }
    out.extend([
        "--robot".to_string(),
        robot.to_string(),
        "--seed".to_string(),
        seed.to_string(),
    ]);
    out
}

/// The run options named `ids` (their long names with underscores), as `arena-agent` declares
/// them: for a command that takes them itself and hands them to its agents (`arena run`).
///
/// # Panics
///
/// If an id names no option of a run (a programming error, caught by the tests).
pub fn run_args(ids: &[&str]) -> Vec<clap::Arg> {
    let command = Cli::command();
    ids.iter()
        .map(|id| {
            command
                .get_arguments()
                .find(|a| a.get_id() == *id)
                .unwrap_or_else(|| panic!("the agent has no option {id:?}"))
                .clone()
        })
        .collect()
}

/// Whether `id` (a long name with underscores) is an option of a run.
pub fn is_run_option(id: &str) -> bool {
    Cli::command().get_arguments().any(|a| a.get_id() == id)
}

/// One option of the schema: what a parser in another language needs to accept it as
/// `arena-agent` does.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct OptionSpec {
    /// The long name with underscores (`agent.json`'s key, argparse's `dest`).
    pub name: String,
    /// The flag, e.g. `--speed-mps`.
    pub flag: String,
    /// What the value is: `int`, `float`, `str`, `path`, or `flag` (no value: present or not).
    pub kind: &'static str,
    /// The allowed values, if only some are.
    pub choices: Option<Vec<String>>,
    /// The default, as written on the command line (none: no value unless given).
    pub default: Option<String>,
    /// Given once or more, all kept (`--connect A --connect B`).
    pub repeatable: bool,
    /// Takes one value or more after the flag (`--data a.csv b.csv`).
    pub many: bool,
    /// Must be given.
    pub required: bool,
    /// The value's name in the help.
    pub value_name: Option<String>,
    /// The help text.
    pub help: String,
}

/// A (sub)command of the agent and its options.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CommandSpec {
    /// `run`, `train-lstm` or `twin`.
    pub name: String,
    /// What it does.
    pub about: String,
    /// Its options, in declaration order.
    pub options: Vec<OptionSpec>,
}

/// Every command of the agent with its options, from [`Cli`]: what the Python agent builds its
/// parsers from.
pub fn schema() -> Vec<CommandSpec> {
    let cli = Cli::command();
    let mut commands = vec![command_spec("run", &cli)];
    commands.extend(cli.get_subcommands().map(|c| command_spec(c.get_name(), c)));
    commands
}

/// [`schema`] as JSON.
pub fn schema_json() -> String {
    serde_json::to_string(&schema()).expect("the schema serialises")
}

fn command_spec(name: &str, command: &clap::Command) -> CommandSpec {
    CommandSpec {
        name: name.to_string(),
        about: command
            .get_about()
            .map(|a| a.to_string())
            .unwrap_or_default(),
        options: command
            .get_arguments()
            .filter(|a| {
                a.get_long().is_some() && !matches!(a.get_id().as_str(), "help" | "version")
            })
            .map(option_spec)
            .collect(),
    }
}

fn option_spec(arg: &clap::Arg) -> OptionSpec {
    let flag = format!("--{}", arg.get_long().expect("long options only"));
    let choices: Vec<String> = arg
        .get_possible_values()
        .iter()
        .filter(|v| !v.is_hide_set())
        .map(|v| v.get_name().to_string())
        .collect();
    let is_flag = matches!(arg.get_action(), ArgAction::SetTrue);
    let type_id = arg.get_value_parser().type_id();
    let kind = if is_flag {
        "flag"
    } else if !choices.is_empty() {
        "str"
    } else if [
        TypeId::of::<u64>(),
        TypeId::of::<usize>(),
        TypeId::of::<u32>(),
    ]
    .iter()
    .any(|t| type_id == *t)
    {
        "int"
    } else if type_id == TypeId::of::<f64>() {
        "float"
    } else if type_id == TypeId::of::<PathBuf>() {
        "path"
    } else if type_id == TypeId::of::<String>() {
        "str"
    } else {
        panic!("option {flag}: a value type the schema does not know")
    };
    let many = arg.get_num_args().is_some_and(|n| n.max_values() > 1);
    OptionSpec {
        name: arg.get_id().to_string(),
        flag,
        kind,
        choices: (!is_flag && !choices.is_empty()).then_some(choices),
        default: (!is_flag)
            .then(|| arg.get_default_values().first())
            .flatten()
            .map(|v| v.to_string_lossy().into_owned()),
        repeatable: matches!(arg.get_action(), ArgAction::Append) && !many,
        many,
        required: arg.is_required_set(),
        value_name: arg
            .get_value_names()
            .and_then(|n| n.first())
            .map(|n| n.to_string()),
        help: arg.get_help().map(|h| h.to_string()).unwrap_or_default(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn robot_lists_parse_and_bad_ones_are_refused() {
        assert_eq!(parse_robot_list("0-3").unwrap(), vec![0, 1, 2, 3]);
        assert_eq!(parse_robot_list("5, 0-1,1").unwrap(), vec![0, 1, 5]);
        assert!(parse_robot_list("3-1").unwrap_err().contains("empty"));
        assert!(parse_robot_list("a")
            .unwrap_err()
            .contains("not a robot index"));
        assert!(parse_robot_list("").is_err());
    }

    #[test]
    fn each_robot_of_a_robots_process_gets_the_command_line_of_its_own_process() {
        let args: Vec<String> = [
            "arena-agent",
            "--robots",
            "0-1",
            "--run-seed=7",
            "--policy",
            "dqn",
            "--agent-record",
            "out/robot_{robot}/agent.json",
        ]
        .map(String::from)
        .to_vec();
        let one = robot_command_line(&args, 1, 42);
        assert_eq!(
            one,
            [
                "arena-agent",
                "--policy",
                "dqn",
                "--agent-record",
                "out/robot_1/agent.json",
                "--robot",
                "1",
                "--seed",
                "42"
            ]
        );
        let parsed = Cli::try_parse_from(&one).unwrap().run;
        assert_eq!(
            (parsed.robot, parsed.seed, parsed.robots),
            (Some(1), 42, None)
        );
        // --robots needs --run-seed, and excludes --robot and --seed.
        for bad in [
            &["arena-agent", "--robots", "0-1"][..],
            &[
                "arena-agent",
                "--robots",
                "0-1",
                "--run-seed",
                "1",
                "--robot",
                "0",
            ],
            &[
                "arena-agent",
                "--robots",
                "0-1",
                "--run-seed",
                "1",
                "--seed",
                "3",
            ],
            &["arena-agent", "--run-seed", "1"],
        ] {
            assert!(Cli::try_parse_from(bad).is_err(), "{bad:?}");
        }
    }

    #[test]
    fn the_command_line_is_well_formed() {
        Cli::command().debug_assert();
    }

    #[test]
    fn the_schema_has_every_option_with_its_type_and_default() {
        let schema = schema();
        let names: Vec<_> = schema.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["run", "train-lstm", "twin"]);
        let run = &schema[0];
        let get = |name: &str| run.options.iter().find(|o| o.name == name).unwrap();
        assert_eq!(get("k").kind, "float");
        assert_eq!(get("k").default.as_deref(), Some("1"));
        assert_eq!(get("robot").kind, "int");
        assert_eq!(get("robot").default, None);
        assert_eq!(get("model").kind, "path");
        assert_eq!(
            get("metric").choices.as_deref(),
            Some(
                &[
                    "euclidean".to_string(),
                    "manhattan".into(),
                    "squared_euclidean".into()
                ][..]
            )
        );
        assert_eq!(
            get("policy").choices.as_ref().unwrap().len(),
            POLICIES.len()
        );
        assert!(get("connect").repeatable && !get("connect").many);
        assert_eq!(
            get("mode").choices.as_ref().unwrap(),
            &["peer", "client", "router"]
        );
        assert_eq!(get("prefix").default.as_deref(), Some("arena"));
        let train = &schema[1];
        let data = train.options.iter().find(|o| o.name == "data").unwrap();
        assert!(data.many && data.required && !data.repeatable);
        let quiet = train.options.iter().find(|o| o.name == "quiet").unwrap();
        assert_eq!((quiet.kind, quiet.default.as_deref()), ("flag", None));
        // Every option of a run is in twin too, and agent.json has a key for each.
        let twin = &schema[2];
        for o in &run.options {
            assert!(twin.options.contains(o), "{}", o.name);
        }
        // (--robots and --run-seed only when given: a robot's record is that of its own
        // process.)
        let cli = Cli::try_parse_from(["arena-agent"]).unwrap();
        let recorded: Vec<_> = cli.run.options().unwrap().into_keys().collect();
        let mut declared: Vec<_> = run.options.iter().map(|o| o.name.clone()).collect();
        declared.retain(|name| name != "robots" && name != "run_seed");
        declared.sort();
        assert_eq!(recorded, declared);
        let cli = Cli::try_parse_from(["arena-agent", "--robots", "0-1", "--run-seed", "3"]);
        let recorded = cli.unwrap().run.options().unwrap();
        assert_eq!(recorded["robots"], "0-1");
        assert_eq!(recorded["run_seed"], 3);
    }

    #[test]
    fn run_args_are_the_declared_ones() {
        let args = run_args(&["metric", "k"]);
        assert_eq!(args[0].get_long(), Some("metric"));
        assert!(is_run_option("danger_cr") && !is_run_option("ticks"));
    }
}

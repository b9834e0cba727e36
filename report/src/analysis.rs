//! The numbers of the report, computed from the records: Table 1 per seed and over seeds, the
//! collision comparisons against the baseline with their significance tests, the LSTM results,
//! the stage timings, and what is missing. [`Report`] is also what `report.json` holds.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Result;
use serde::Serialize;

use crate::records::{
    self, LstmOutcome, PaperPlan, RunStatus, RunSummary, Segment, StageRecord, StageStatus,
    TestPlan,
};
use crate::stats::{self, Estimate, TTest};

/// Every run's `summary.json`, by (seed, test).
pub type Summaries = BTreeMap<(u64, String), RunSummary>;

/// Significance level of the collision comparisons (two-sided).
pub const ALPHA: f64 = 0.05;

/// A row of the paper's Table 1.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PaperRow {
    /// The optimum segment, as printed.
    pub segment: String,
    /// Average reward of R1 and R2 on the optimum segment.
    pub reward_mean: Vec<f64>,
    /// Standard deviation of the reward of R1 and R2 on the optimum segment.
    pub reward_std: Vec<f64>,
    /// Collisions R1 + R2 on the optimum segment.
    pub segment_collisions: f64,
    /// Total collisions from 40k to 100k.
    pub window_collisions: f64,
}

/// The paper's published Table 1 row of a test (`test1` … `test4`).
pub fn paper_row(test: &str) -> Option<PaperRow> {
    let row = |segment: &str, r: [f64; 2], s: [f64; 2], seg: f64, win: f64| PaperRow {
        segment: segment.into(),
        reward_mean: r.to_vec(),
        reward_std: s.to_vec(),
        segment_collisions: seg,
        window_collisions: win,
    };
    match test {
        "test1" => Some(row("70k–80k", [0.90, 0.95], [0.07, 0.05], 25.0, 204.0)),
        "test2" => Some(row("90k–100k", [0.91, 0.94], [0.08, 0.05], 17.0, 167.0)),
        "test3" => Some(row("60k–70k", [0.93, 0.95], [0.04, 0.03], 11.0, 91.0)),
        "test4" => Some(row("70k–80k", [0.98, 0.98], [0.01, 0.02], 5.0, 85.0)),
        _ => None,
    }
}

/// The paper's relative change of the 40k–100k collisions of `test` against test 1.
pub fn paper_relative_change(test: &str) -> Option<f64> {
    let base = paper_row("test1")?.window_collisions;
    stats::relative_change(base, paper_row(test)?.window_collisions)
}

/// One seed's Table 1 values for one test, and its ground-truth extras.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SeedResult {
    /// The seed.
    pub seed: u64,
    /// `completed`, `running`, `failed`, …
    pub status: String,
    /// Ticks recorded.
    pub ticks_completed: u64,
    /// Index of the optimum segment (recomputed from the segments).
    pub segment: Option<u64>,
    /// Its first tick.
    pub segment_start_tick: Option<u64>,
    /// One past its last tick.
    pub segment_end_tick: Option<u64>,
    /// Mean reward per robot on the optimum segment.
    pub reward_mean: Vec<Option<f64>>,
    /// Reward standard deviation per robot on the optimum segment.
    pub reward_std: Vec<Option<f64>>,
    /// Whether the rewards are the agent-reported ones (else the ground truth's).
    pub agent_reward: bool,
    /// Collisions R1 + R2 on the optimum segment.
    pub segment_collisions: Option<u64>,
    /// First tick of the collision window.
    pub window_start_tick: u64,
    /// One past the last tick of the window.
    pub window_end_tick: u64,
    /// Collisions in the window (`None` if the run ended before it).
    pub window_collisions: Option<u64>,
    /// All collisions of the run.
    pub collisions: u64,
    /// Reflex triggers caused by a wall.
    pub wall_triggers: u64,
    /// Physical contact onsets (robot–robot and robot–wall).
    pub contacts: u64,
    /// Smallest distance between robot centres over the run.
    pub min_robot_distance_m: Option<f64>,
    /// Self-identification accuracy per robot.
    pub self_id_accuracy: Vec<Option<f64>>,
    /// Ticks per second.
    pub ticks_per_sec: f64,
    /// Wall time of the run.
    pub wall_secs: f64,
}

/// A test's values over seeds: mean ± 95 % CI.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TestSummary {
    /// Seeds that count (completed runs).
    pub n: usize,
    /// Label of the most frequent optimum segment (earliest on ties).
    pub segment_mode: Option<String>,
    /// Seeds with that optimum segment.
    pub segment_mode_count: usize,
    /// Mean reward per robot.
    pub reward_mean: Vec<Option<Estimate>>,
    /// Reward standard deviation per robot.
    pub reward_std: Vec<Option<Estimate>>,
    /// Collisions on the optimum segment.
    pub segment_collisions: Option<Estimate>,
    /// Collisions in the window.
    pub window_collisions: Option<Estimate>,
    /// Wall triggers of the run.
    pub wall_triggers: Option<Estimate>,
    /// Physical contacts of the run.
    pub contacts: Option<Estimate>,
    /// Ticks per second.
    pub ticks_per_sec: Option<Estimate>,
    /// Self-identification accuracy per robot, over all seeds' scored ticks.
    pub self_id_accuracy: Vec<Option<f64>>,
    /// Whether every seed's rewards are agent-reported.
    pub agent_reward: bool,
}

/// Everything about one test.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TestReport {
    /// The test as listed in `paper.json`.
    pub spec: TestPlan,
    /// Each seed with a completed run.
    pub seeds: Vec<SeedResult>,
    /// Seeds whose run is missing or not completed, with why.
    pub incomplete: Vec<String>,
    /// Over seeds (`None` without any completed run).
    pub summary: Option<TestSummary>,
    /// The paper's published row.
    pub paper: Option<PaperRow>,
}

/// Outcome of a comparison against the baseline.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Significant reduction (p < 0.05), as in the paper.
    Reproduced,
    /// No significant reduction.
    NotReproduced,
    /// Fewer than two paired seeds: no test possible.
    CannotTest,
}

/// Window collisions of a test against the baseline.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Comparison {
    /// The test.
    pub test: String,
    /// The baseline test.
    pub baseline: String,
    /// Whether the test has the baseline's draws (`TestPlan::draws`): then the runs of a seed
    /// share their spawn poses, the world's noise and the agents' seeds (common random numbers)
    /// and the pairing by seed is real; else it is by seed index only.
    pub common_draws: bool,
    /// Seeds where both runs are complete.
    pub seeds: Vec<u64>,
    /// Baseline window collisions per seed.
    pub baseline_collisions: Vec<f64>,
    /// Test window collisions per seed.
    pub test_collisions: Vec<f64>,
    /// Per-seed relative change (None where the baseline had none).
    pub relative_change: Vec<Option<f64>>,
    /// Mean of the per-seed relative changes.
    pub mean_relative_change: Option<f64>,
    /// mean(test) / mean(baseline) − 1.
    pub ratio_of_means_change: Option<f64>,
    /// Paired t-test over seeds (the verdict's test).
    pub paired: Option<TTest>,
    /// Welch's t-test over seeds (for reference).
    pub welch: Option<TTest>,
    /// The paper's relative change.
    pub paper_relative_change: Option<f64>,
    /// The verdict.
    pub verdict: Verdict,
}

/// One robot's LSTM of one seed.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LstmRobot {
    /// Seed.
    pub seed: u64,
    /// Robot.
    pub robot: usize,
    /// `robot_<k>.json`.
    pub result: Option<LstmOutcome>,
    /// Epochs recorded in the losses file.
    pub epochs: usize,
    /// Last training loss.
    pub final_train_loss: Option<f64>,
    /// Last validation loss.
    pub final_val_loss: Option<f64>,
    /// Last validation RMSE.
    pub final_val_rmse_m: Option<f64>,
}

/// Sum of a stage's wall times over seeds.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StageTotal {
    /// Stage name.
    pub stage: String,
    /// Seeds with a recorded wall time.
    pub count: usize,
    /// Sum of their wall times.
    pub wall_secs: f64,
}

/// A figure of the report.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Figure {
    /// Path relative to the report directory.
    pub path: String,
    /// Caption.
    pub caption: String,
}

/// The paper's turn rate of the agents' turning actions, in rad/s.
pub const PAPER_TURN_RADPS: f64 = 0.15;

/// Every number of the report (`report.json`).
#[derive(Clone, Debug, Serialize)]
pub struct Report {
    /// When the report was written (UTC).
    pub generated_at: String,
    /// The command that ran the protocol (recorded or reconstructed).
    pub command: String,
    /// Whether this is a `--quick` run.
    pub quick: bool,
    /// `paper.json` as read (defaults if missing).
    pub config: PaperPlan,
    /// Seeds.
    pub seeds: Vec<u64>,
    /// Robots per run.
    pub robots: usize,
    /// Name of the baseline test.
    pub baseline: Option<String>,
    /// Per test.
    pub tests: Vec<TestReport>,
    /// Tests against the baseline.
    pub comparisons: Vec<Comparison>,
    /// LSTM per seed and robot.
    pub lstm: Vec<LstmRobot>,
    /// `stages.json`.
    pub stages: Vec<StageRecord>,
    /// Wall time per stage, summed over seeds.
    pub stage_totals: Vec<StageTotal>,
    /// Sum of every stage's wall time.
    pub total_stage_secs: f64,
    /// What is missing or incomplete.
    pub missing: Vec<String>,
    /// Other observations about the records.
    pub notes: Vec<String>,
    /// Figures written.
    pub figures: Vec<Figure>,
}

/// Label of a segment like the paper's ("70k–80k").
pub fn segment_label(start: u64, end: u64) -> String {
    format!("{}–{}", tick_label(start), tick_label(end))
}

/// A tick count in thousands when round ("70k", "1.5k"), else as is.
pub fn tick_label(t: u64) -> String {
    if t == 0 {
        "0".into()
    } else if t.is_multiple_of(1000) {
        format!("{}k", t / 1000)
    } else if t >= 1000 && t.is_multiple_of(100) {
        format!("{:.1}k", t as f64 / 1000.0)
    } else {
        t.to_string()
    }
}

fn seed_result(seed: u64, s: &RunSummary, robots: usize) -> SeedResult {
    let metrics = s.metrics.clone().unwrap_or_default();
    let opt = arena_records::optimum_segment(&metrics.segments);
    let seg: Option<&Segment> = opt.map(|i| &metrics.segments[i]);
    let mut reward_mean = vec![None; robots];
    let mut reward_std = vec![None; robots];
    let mut agent_reward = true;
    if let Some(seg) = seg {
        for (k, r) in seg.robots.iter().enumerate().take(robots) {
            let (m, sd, agent) = r.reward();
            reward_mean[k] = m;
            reward_std[k] = sd;
            agent_reward &= agent;
        }
    }
    let index = seg.map(|s| s.segment);
    SeedResult {
        seed,
        status: s.status.to_string(),
        ticks_completed: s.ticks_completed,
        segment: index,
        segment_start_tick: seg.map(|s| s.start_tick),
        segment_end_tick: seg.map(|s| s.end_tick),
        reward_mean,
        reward_std,
        agent_reward,
        segment_collisions: seg.map(|s| s.collisions),
        window_start_tick: metrics.window.start_tick,
        window_end_tick: metrics.window.end_tick,
        window_collisions: metrics.window.collisions,
        collisions: s.events.reflex_triggers_robot,
        wall_triggers: s.events.reflex_triggers_wall,
        contacts: s.events.contacts_robot_robot + s.events.contacts_robot_wall,
        min_robot_distance_m: s.events.min_robot_distance_m,
        self_id_accuracy: (0..robots)
            .map(|k| {
                s.self_identification
                    .get(k)
                    .filter(|id| id.scored > 0)
                    .map(|id| id.correct as f64 / id.scored as f64)
            })
            .collect(),
        ticks_per_sec: s.ticks_per_sec,
        wall_secs: s.wall_secs,
    }
}

fn estimate_of<F: Fn(&SeedResult) -> Option<f64>>(seeds: &[SeedResult], f: F) -> Option<Estimate> {
    let values: Vec<f64> = seeds.iter().filter_map(f).collect();
    stats::estimate(&values)
}

fn summarize(seeds: &[SeedResult], summaries: &[&RunSummary], robots: usize) -> TestSummary {
    let labels: Vec<String> = seeds
        .iter()
        .filter_map(|s| Some(segment_label(s.segment_start_tick?, s.segment_end_tick?)))
        .collect();
    let (segment_mode, segment_mode_count) = match stats::mode(&labels) {
        Some((l, c)) => (Some(l), c),
        None => (None, 0),
    };
    let self_id_accuracy = (0..robots)
        .map(|k| {
            let (scored, correct) = summaries
                .iter()
                .filter_map(|s| s.self_identification.get(k))
                .fold((0, 0), |(a, b), id| (a + id.scored, b + id.correct));
            (scored > 0).then(|| correct as f64 / scored as f64)
        })
        .collect();
    TestSummary {
        n: seeds.len(),
        segment_mode,
        segment_mode_count,
        reward_mean: (0..robots)
            .map(|k| estimate_of(seeds, |s| s.reward_mean[k]))
            .collect(),
        reward_std: (0..robots)
            .map(|k| estimate_of(seeds, |s| s.reward_std[k]))
            .collect(),
        segment_collisions: estimate_of(seeds, |s| s.segment_collisions.map(|c| c as f64)),
        window_collisions: estimate_of(seeds, |s| s.window_collisions.map(|c| c as f64)),
        wall_triggers: estimate_of(seeds, |s| Some(s.wall_triggers as f64)),
        contacts: estimate_of(seeds, |s| Some(s.contacts as f64)),
        ticks_per_sec: estimate_of(seeds, |s| Some(s.ticks_per_sec)),
        self_id_accuracy,
        agent_reward: seeds.iter().all(|s| s.agent_reward),
    }
}

/// Compares `test`'s window collisions with the baseline's, over the seeds both completed.
pub fn compare(baseline: &TestReport, test: &TestReport) -> Comparison {
    let base: BTreeMap<u64, u64> = baseline
        .seeds
        .iter()
        .filter_map(|s| Some((s.seed, s.window_collisions?)))
        .collect();
    let mut seeds = Vec::new();
    let (mut a, mut b) = (Vec::new(), Vec::new());
    for s in &test.seeds {
        if let (Some(&c0), Some(c)) = (base.get(&s.seed), s.window_collisions) {
            seeds.push(s.seed);
            a.push(c0 as f64);
            b.push(c as f64);
        }
    }
    let relative_change: Vec<Option<f64>> = a
        .iter()
        .zip(&b)
        .map(|(x, y)| stats::relative_change(*x, *y))
        .collect();
    let defined: Vec<f64> = relative_change.iter().flatten().copied().collect();
    let ratio_of_means_change = match (stats::mean(&a), stats::mean(&b)) {
        (Some(x), Some(y)) => stats::relative_change(x, y),
        _ => None,
    };
    let paired = stats::paired_t_test(&a, &b);
    let verdict = match &paired {
        None => Verdict::CannotTest,
        Some(t) if t.p < ALPHA && t.mean_difference < 0.0 => Verdict::Reproduced,
        Some(_) => Verdict::NotReproduced,
    };
    Comparison {
        test: test.spec.name.clone(),
        baseline: baseline.spec.name.clone(),
        common_draws: baseline.spec.draws == test.spec.draws,
        seeds,
        welch: stats::welch_t_test(&a, &b),
        baseline_collisions: a,
        test_collisions: b,
        relative_change,
        mean_relative_change: stats::mean(&defined),
        ratio_of_means_change,
        paired,
        paper_relative_change: paper_relative_change(&test.spec.name),
        verdict,
    }
}

/// The current UTC time as `YYYY-MM-DD HH:MM UTC`.
pub fn utc_now() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    utc_string(secs)
}

/// Seconds since the Unix epoch as `YYYY-MM-DD HH:MM UTC` (proleptic Gregorian calendar).
pub fn utc_string(secs: u64) -> String {
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    // Howard Hinnant's civil_from_days.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02} {:02}:{:02} UTC",
        rem / 3600,
        (rem % 3600) / 60
    )
}

/// Reads the records of `dir` and computes every number of the report (figures excepted).
pub fn analyze(dir: &Path) -> Result<(Report, Summaries)> {
    let mut missing = Vec::new();
    let mut notes = Vec::new();
    let paper = records::read_paper(dir)?;
    let on_disk = records::seeds_on_disk(dir);
    let config = paper;
    let mut seeds = config.seeds.clone();
    for s in &on_disk {
        if !seeds.contains(s) {
            notes.push(format!(
                "`seed_{s}` is on disk but not in `paper.json`; it is included"
            ));
            seeds.push(*s);
        }
    }
    let specs = config.tests.clone();

    // Every run summary.
    let mut summaries = Summaries::new();
    for &seed in &seeds {
        for spec in &specs {
            if let Some(s) = records::read_summary(&records::run_dir(dir, seed, &spec.name))? {
                summaries.insert((seed, spec.name.clone()), s);
            }
        }
    }
    let robots = summaries
        .values()
        .map(|s| s.robot_count)
        .max()
        .filter(|&n| n > 0)
        .unwrap_or(2);

    let mut tests = Vec::new();
    for spec in &specs {
        let mut results = Vec::new();
        let mut used = Vec::new();
        let mut incomplete = Vec::new();
        for &seed in &seeds {
            let run = format!("`seed_{seed}/{}`", spec.name);
            match summaries.get(&(seed, spec.name.clone())) {
                None => incomplete.push(format!("{run}: missing (no `summary.json`)")),
                Some(s) if s.status != RunStatus::Completed => incomplete.push(format!(
                    "{run}: status `{}` at tick {} of {}{}",
                    s.status,
                    s.ticks_completed,
                    s.ticks_requested,
                    s.error
                        .as_ref()
                        .map(|e| format!(" ({e})"))
                        .unwrap_or_default()
                )),
                Some(s) if s.metrics.is_none() => {
                    incomplete.push(format!("{run}: `summary.json` has no metrics"))
                }
                Some(s) => {
                    {
                        let t = config.ticks;
                        if s.ticks_completed != t {
                            notes.push(format!(
                                "{run} ran {} ticks, `paper.json` says {t}",
                                s.ticks_completed
                            ));
                        }
                    }
                    let r = seed_result(seed, s, robots);
                    results.push(r);
                    used.push(s);
                }
            }
        }
        missing.extend(incomplete.iter().cloned());
        let summary = (!results.is_empty()).then(|| summarize(&results, &used, robots));
        tests.push(TestReport {
            paper: paper_row(&spec.name),
            spec: spec.clone(),
            seeds: results,
            incomplete,
            summary,
        });
    }

    // Runs that are bit-identical to another test's (e.g. tests 3 and 4 with the same seed).
    for (i, a) in specs.iter().enumerate() {
        for b in &specs[i + 1..] {
            let common: Vec<u64> = seeds
                .iter()
                .copied()
                .filter(|&s| {
                    summaries.contains_key(&(s, a.name.clone()))
                        && summaries.contains_key(&(s, b.name.clone()))
                })
                .collect();
            let same = !common.is_empty()
                && common.iter().all(|&s| {
                    let (x, y) = (
                        &summaries[&(s, a.name.clone())],
                        &summaries[&(s, b.name.clone())],
                    );
                    x.metrics.is_some() && x.metrics == y.metrics && x.events == y.events
                });
            if same {
                notes.push(format!(
                    "{} and {} have identical metrics on every seed ({} seed(s)): same seed, \
                     same configuration, deterministic simulation, so their agreement says \
                     nothing about repeatability",
                    a.name,
                    b.name,
                    common.len()
                ));
            }
        }
    }

    let baseline = specs
        .iter()
        .position(|s| !s.anticipation)
        .or((!specs.is_empty()).then_some(0));
    let comparisons = match baseline {
        Some(b) => tests
            .iter()
            .enumerate()
            .filter(|(i, _)| *i != b)
            .map(|(_, t)| compare(&tests[b], t))
            .collect(),
        None => Vec::new(),
    };

    // LSTM.
    let mut lstm = Vec::new();
    if specs.iter().any(|s| s.anticipation) {
        for &seed in &seeds {
            let ldir = records::lstm_dir(dir, seed);
            for robot in 0..robots {
                let model = ldir.join(format!("robot_{robot}.safetensors"));
                if !model.exists() {
                    missing.push(format!(
                        "`seed_{seed}/lstm/robot_{robot}.safetensors`: missing"
                    ));
                }
                let losses = records::read_losses(&ldir, robot)?;
                if losses.is_none() {
                    missing.push(format!(
                        "`seed_{seed}/lstm/robot_{robot}.safetensors.losses.csv`: missing"
                    ));
                }
                let result = records::read_lstm_outcome(&ldir, robot)?;
                if result.is_none() && model.exists() {
                    missing.push(format!("`seed_{seed}/lstm/robot_{robot}.json`: missing"));
                }
                let losses = losses.unwrap_or_default();
                let last = losses.last();
                if result.is_some() || !losses.is_empty() {
                    lstm.push(LstmRobot {
                        seed,
                        robot,
                        result,
                        epochs: losses.len(),
                        final_train_loss: last.map(|l| l.train_loss),
                        final_val_loss: last.and_then(|l| l.val_loss),
                        final_val_rmse_m: last.and_then(|l| l.val_rmse_m),
                    });
                }
            }
        }
    }

    // Stages.
    let stages = match records::read_stages(dir)? {
        Some(s) => s,
        None => {
            missing.push("`stages.json` is missing: no stage timings".into());
            Vec::new()
        }
    };
    for s in &stages {
        if s.status != StageStatus::Done {
            missing.push(format!(
                "stage `{}` of seed {}: `{}`{}",
                s.stage,
                s.seed,
                s.status,
                s.error
                    .as_ref()
                    .map(|e| format!(" ({e})"))
                    .unwrap_or_default()
            ));
        }
    }
    let mut stage_totals: Vec<StageTotal> = Vec::new();
    for s in &stages {
        let w = s.wall_secs;
        match stage_totals.iter_mut().find(|t| t.stage == s.stage) {
            Some(t) => {
                t.count += 1;
                t.wall_secs += w;
            }
            None => stage_totals.push(StageTotal {
                stage: s.stage.clone(),
                count: 1,
                wall_secs: w,
            }),
        }
    }
    let total_stage_secs = stage_totals.iter().map(|t| t.wall_secs).sum();

    let command = config.command.clone();
    let report = Report {
        generated_at: utc_now(),
        command,
        quick: config.quick,
        seeds,
        robots,
        baseline: baseline.map(|b| specs[b].name.clone()),
        tests,
        comparisons,
        lstm,
        stages,
        stage_totals,
        total_stage_secs,
        missing,
        notes,
        figures: Vec::new(),
        config,
    };
    Ok((report, summaries))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels() {
        assert_eq!(segment_label(70_000, 80_000), "70k–80k");
        assert_eq!(segment_label(1200, 1500), "1.2k–1.5k");
        assert_eq!(segment_label(0, 300), "0–300");
        assert_eq!(utc_string(0), "1970-01-01 00:00 UTC");
        assert_eq!(utc_string(1_700_000_000), "2023-11-14 22:13 UTC");
        assert_eq!(utc_string(951_782_400), "2000-02-29 00:00 UTC");
    }

    #[test]
    fn paper_changes() {
        let p = |t| paper_relative_change(t).unwrap();
        assert_eq!((p("test2") * 100.0).round(), -18.0);
        assert_eq!((p("test3") * 100.0).round(), -55.0);
        assert_eq!((p("test4") * 100.0).round(), -58.0);
        assert_eq!(paper_relative_change("test1"), Some(0.0));
    }
}

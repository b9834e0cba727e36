//! The numbers of the report, computed from the records: Table 1 per seed and over seeds, every
//! variant against its baseline (paired differences over seeds with their confidence
//! intervals, the relative change with its interval, paired t, exact sign-flip and Wilcoxon
//! signed-rank tests Holm-corrected within the study's family of primary comparisons (or of all
//! comparisons when none is declared primary) and within the secondary ones, the unpaired Welch
//! t-test beside them, the correlation the pairing achieved, and the smallest effect detectable
//! at 80 % power), A/A checks, how often each Cr value occurred, the LSTM results (and which are
//! no better than constant velocity), the stage timings, and what is missing. [`Report`] is
//! also what `report.json` holds.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Result;
use serde::Serialize;

use crate::records::{
    self, LstmOutcome, RobotTelemetry, RunStatus, RunSummary, Segment, StageRecord, StageStatus,
    StudyPlan, VariantPlan,
};
use crate::stats::{self, BootstrapInterval, Estimate, Interval, SignFlip, TTest, Wilcoxon};

/// Every run's `summary.json`, by (seed, test).
pub type Summaries = BTreeMap<(u64, String), RunSummary>;

/// Significance level of the comparisons (two-sided, after Holm's correction).
pub const ALPHA: f64 = 0.05;

/// Power at which the smallest detectable effect is given.
pub const POWER: f64 = 0.8;

/// Rolling-mean window of the rewards (the paper's 100 ticks).
pub const ROLLING_TICKS: usize = 100;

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
    /// Every reflex trigger (robot- and wall-caused).
    pub reflex_triggers: u64,
    /// Mean agent-reported reward over every robot and tick of the run.
    pub mean_reward: Option<f64>,
    /// Per robot, the population standard deviation of the 100-tick rolling mean of the
    /// agent-reported reward on the optimum segment (full windows inside the segment only).
    pub reward_rolling_std: Vec<Option<f64>>,
    /// How many times each Cr value was reported, over every robot (sorted by value).
    pub cr_counts: Vec<CrCount>,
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

/// How many ticks an agent reported one Cr value.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CrCount {
    /// The Cr value.
    pub value: f64,
    /// Reports of it.
    pub ticks: u64,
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
    /// Standard deviation of the 100-tick rolling mean of the reward per robot.
    pub reward_rolling_std: Vec<Option<Estimate>>,
    /// Collisions on the optimum segment.
    pub segment_collisions: Option<Estimate>,
    /// Collisions in the window.
    pub window_collisions: Option<Estimate>,
    /// Wall triggers of the run.
    pub wall_triggers: Option<Estimate>,
    /// Robot-caused collisions (reflex triggers) of the whole run.
    pub collisions: Option<Estimate>,
    /// Every reflex trigger (robot- and wall-caused) of the whole run.
    pub reflex_triggers: Option<Estimate>,
    /// Mean agent-reported reward of the whole run (`None` for scripted policies: they report
    /// none).
    pub mean_reward: Option<Estimate>,
    /// Cr values over every seed, robot and tick: (value, share of the reports).
    pub cr_shares: Vec<(f64, f64)>,
    /// Cr reports over every seed, robot and tick.
    pub cr_reports: u64,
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
    /// The variant as listed in `study.json`.
    pub spec: VariantPlan,
    /// Each seed with a completed run.
    pub seeds: Vec<SeedResult>,
    /// Seeds whose run is missing or not completed, with why.
    pub incomplete: Vec<String>,
    /// Over seeds (`None` without any completed run).
    pub summary: Option<TestSummary>,
    /// The paper's published row.
    pub paper: Option<PaperRow>,
    /// Its LSTMs against the constant-velocity predictor (variants with LSTM anticipation).
    pub lstm_check: Option<LstmCheck>,
}

/// A variant's LSTMs (of its seeds, every robot) checked against the constant-velocity
/// predictor on the same test rows: an LSTM whose test RMSE is not below the constant-velocity
/// RMSE (`test_rmse_m ≥ baseline_rmse_m` in its outcome record) predicts nothing a constant
/// velocity would not, and its Cr is no anticipation.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LstmCheck {
    /// The LSTMs' directory within each seed (`lstm/<baseline>-<inputs>`).
    pub group: String,
    /// LSTMs with both RMSEs recorded.
    pub checked: usize,
    /// Those whose test RMSE is not below the constant-velocity RMSE.
    pub not_better: Vec<LstmFlag>,
}

/// One LSTM no better than constant velocity.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LstmFlag {
    /// Seed.
    pub seed: u64,
    /// Robot (0-based).
    pub robot: usize,
    /// Its test RMSE.
    pub test_rmse_m: f64,
    /// The constant-velocity predictor's RMSE on the same rows.
    pub baseline_rmse_m: f64,
}

/// Outcome of a comparison against the baseline, on the window collisions.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// Significantly fewer collisions (Holm-adjusted p < 0.05: the paired t-test's for
    /// [`Comparison::verdict`], the sign-flip test's for [`Comparison::verdict_exact`]).
    Reduction,
    /// No significant difference.
    NoSignificantDifference,
    /// Significantly more collisions.
    Increase,
    /// Fewer than two paired seeds: no test possible.
    CannotTest,
}

/// Which ticks of a run a quantity counts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Span {
    /// The late-run collision window: ticks from `window_start_tick` to the end of the run
    /// (design §7.4).
    Window,
    /// The optimum segment of each run (design §7.3).
    OptimumSegment,
    /// Every tick of the run.
    WholeRun,
}

/// The ticks a quantity of [`METRICS`] counts: the window for `window_collisions`, the whole
/// run for the others (event totals of `summary.json`, the mean of every reported reward).
pub fn metric_span(metric: &str) -> Span {
    if metric == "window_collisions" {
        Span::Window
    } else {
        Span::WholeRun
    }
}

/// The family a comparison's p-values are Holm-adjusted in.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Family {
    /// A variant marked `primary` in the study: the family the study's conclusions rest on.
    Primary,
    /// Any other comparison of a study with primaries: Holm-adjusted within the secondaries.
    Secondary,
    /// No variant is marked primary: one family of every comparison.
    All,
    /// Two primaries of one baseline against each other (the later in the study file minus
    /// the earlier, paired by seed): is one Cr source better than another — the question a
    /// comparison with the baseline cannot answer. Holm-adjusted among the contrasts only;
    /// exploratory, like the secondaries.
    Contrast,
}

/// The quantities compared between a variant and its baseline, seed by seed.
pub const METRICS: [(&str, &str); 5] = [
    ("window_collisions", "robot-caused collisions in the window"),
    ("collisions", "robot-caused collisions, whole run"),
    ("wall_triggers", "wall-caused reflex triggers, whole run"),
    ("reflex_triggers", "all reflex triggers, whole run"),
    ("mean_reward", "mean reward, whole run"),
];

fn metric_value(s: &SeedResult, metric: &str) -> Option<f64> {
    match metric {
        "window_collisions" => s.window_collisions.map(|c| c as f64),
        "collisions" => Some(s.collisions as f64),
        "wall_triggers" => Some(s.wall_triggers as f64),
        "reflex_triggers" => Some(s.reflex_triggers as f64),
        "mean_reward" => s.mean_reward,
        _ => None,
    }
}

/// One quantity of a variant against its baseline over the paired seeds.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct MetricComparison {
    /// Key ([`METRICS`]).
    pub metric: String,
    /// What it is.
    pub label: String,
    /// Which ticks of each run it counts.
    pub span: Span,
    /// Seeds with both values.
    pub seeds: Vec<u64>,
    /// Baseline values per seed.
    pub baseline_values: Vec<f64>,
    /// Variant values per seed.
    pub variant_values: Vec<f64>,
    /// Mean of the baseline values.
    pub baseline_mean: Option<f64>,
    /// Mean of the variant values.
    pub variant_mean: Option<f64>,
    /// Mean paired difference (variant − baseline) with its 95 % CI.
    pub difference: Option<Estimate>,
    /// (mean(variant) − mean(baseline)) / |mean(baseline)|: the sign of the difference.
    pub relative_change: Option<f64>,
    /// Fieller's 95 % confidence interval of [`MetricComparison::relative_change`] (paired:
    /// with the covariance of the pairs; `None` when unbounded or with fewer than two pairs).
    pub relative_change_ci95: Option<Interval>,
    /// The paired percentile bootstrap 95 % interval of it
    /// ([`stats::BOOTSTRAP_RESAMPLES`] resamples, seed [`stats::BOOTSTRAP_SEED`]), for reference.
    pub relative_change_bootstrap: Option<BootstrapInterval>,
    /// Pearson's correlation of the baseline and variant values over the paired seeds: what
    /// the pairing achieved.
    pub correlation: Option<f64>,
    /// 1 − Var(differences) / (Var(baseline) + Var(variant)): the share of the variance the
    /// pairing removed against an unpaired comparison of the same seeds.
    pub variance_removed: Option<f64>,
    /// Paired t-test (the primary analysis).
    pub paired: Option<TTest>,
    /// Exact sign-flip permutation test of the paired differences (no normality assumed).
    pub sign_flip: Option<SignFlip>,
    /// Wilcoxon signed-rank test of the differences.
    pub wilcoxon: Option<Wilcoxon>,
    /// Welch's unpaired t-test of the two samples (what the comparison gives without pairing;
    /// unadjusted).
    pub welch: Option<TTest>,
    /// The paired t-test's p, Holm-adjusted within the comparison's family
    /// ([`Comparison::family`]) for this quantity.
    pub holm_t_p: Option<f64>,
    /// The sign-flip p, Holm-adjusted likewise.
    pub holm_sign_flip_p: Option<f64>,
    /// The Wilcoxon p, Holm-adjusted likewise.
    pub holm_wilcoxon_p: Option<f64>,
    /// The smallest true mean difference a two-sided paired t-test at α = 0.05 detects with 80 %
    /// power with these seeds and this spread of the differences (unadjusted α).
    pub mde80: Option<f64>,
    /// Paired seeds a two-sided paired t-test at α = 0.05 would need to detect, with 80 %
    /// power, a true change of 20 % of the baseline mean, given this spread of the differences
    /// (`None` beyond 1 000 or without a spread).
    pub seeds_for_20pct: Option<usize>,
}

fn compare_metric(
    baseline: &TestReport,
    test: &TestReport,
    metric: &str,
    label: &str,
) -> MetricComparison {
    let base: BTreeMap<u64, f64> = baseline
        .seeds
        .iter()
        .filter_map(|s| Some((s.seed, metric_value(s, metric)?)))
        .collect();
    let (mut seeds, mut a, mut b) = (Vec::new(), Vec::new(), Vec::new());
    for s in &test.seeds {
        if let (Some(&x), Some(y)) = (base.get(&s.seed), metric_value(s, metric)) {
            seeds.push(s.seed);
            a.push(x);
            b.push(y);
        }
    }
    let diffs: Vec<f64> = a.iter().zip(&b).map(|(x, y)| y - x).collect();
    let (ma, mb) = (stats::mean(&a), stats::mean(&b));
    MetricComparison {
        metric: metric.into(),
        label: label.into(),
        span: metric_span(metric),
        seeds,
        difference: stats::estimate(&diffs),
        relative_change: ma.zip(mb).and_then(|(x, y)| stats::relative_change(x, y)),
        relative_change_ci95: stats::fieller_change(&a, &b, ALPHA),
        relative_change_bootstrap: stats::bootstrap_change(
            &a,
            &b,
            ALPHA,
            stats::BOOTSTRAP_RESAMPLES,
            stats::BOOTSTRAP_SEED,
        ),
        correlation: stats::correlation(&a, &b),
        variance_removed: stats::variance_removed(&a, &b),
        paired: stats::paired_t_test(&a, &b),
        // From two pairs, as the t-test (one pair tests nothing, and would count in Holm's m).
        sign_flip: (diffs.len() >= 2)
            .then(|| stats::sign_flip_test(&diffs))
            .flatten(),
        wilcoxon: stats::wilcoxon_signed_rank(&diffs),
        welch: stats::welch_t_test(&a, &b),
        holm_t_p: None,
        holm_sign_flip_p: None,
        holm_wilcoxon_p: None,
        mde80: stats::sample_std(&diffs)
            .and_then(|sd| stats::paired_mde(sd, diffs.len(), ALPHA, POWER)),
        seeds_for_20pct: stats::sample_std(&diffs).zip(ma).and_then(|(sd, m)| {
            (sd > 0.0).then(|| stats::pairs_needed(0.2 * m / sd, ALPHA, POWER, 1000))?
        }),
        baseline_mean: ma,
        variant_mean: mb,
        baseline_values: a,
        variant_values: b,
    }
}

/// A variant against its baseline.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Comparison {
    /// The variant.
    pub test: String,
    /// Its baseline.
    pub baseline: String,
    /// Whether the variant has the baseline's draws (`VariantPlan::draws`): then the runs of a
    /// seed share their spawn poses, the world's noise and the agents' seeds (common random
    /// numbers) and the pairing by seed is real; else it is by seed index only. What the
    /// pairing removed is measured: [`MetricComparison::correlation`].
    pub common_draws: bool,
    /// The Holm family of its p-values.
    pub family: Family,
    /// The variant runs a scripted policy (`avoid`, `orca`, …; no learning, no LSTM, no Cr).
    pub scripted: bool,
    /// An A/A check: the variant is its baseline's configuration (policy, agents, turn rate,
    /// anticipation, agent options, world) with other draws, so only its random numbers
    /// differ; its difference is what chance alone gives and its test checks the false-positive
    /// rate.
    pub aa_check: bool,
    /// Per-seed relative change of the window collisions, in the order of
    /// [`Comparison::window`]'s seeds (None where the baseline had none).
    pub relative_change: Vec<Option<f64>>,
    /// Mean of the per-seed relative changes.
    pub mean_relative_change: Option<f64>,
    /// Welch's t-test of the window collisions over seeds (for reference).
    pub welch: Option<TTest>,
    /// Every quantity of [`METRICS`], the window collisions first ([`Comparison::window`]).
    pub metrics: Vec<MetricComparison>,
    /// The paper's relative change of this configuration's row against test 1.
    pub paper_relative_change: Option<f64>,
    /// The verdict on the window collisions, from the Holm-adjusted paired t-test (the primary
    /// analysis).
    pub verdict: Verdict,
    /// The verdict on the window collisions from the Holm-adjusted exact sign-flip test (the
    /// same without assuming normal differences).
    pub verdict_exact: Verdict,
}

impl Comparison {
    /// The window collisions, the paper's measure and the verdict's: `metrics[0]`.
    pub fn window(&self) -> &MetricComparison {
        &self.metrics[0]
    }

    /// Its name in a list: the variant, or `later − earlier` for a [`Family::Contrast`].
    pub fn label(&self) -> String {
        if self.family == Family::Contrast {
            format!("{} − {}", self.test, self.baseline)
        } else {
            self.test.clone()
        }
    }
}

/// The contrasts between the primaries of each baseline ([`Family::Contrast`]): every pair, in
/// the order of `tests` (the study file's), the later compared with the earlier.
pub fn contrasts(tests: &[TestReport]) -> Vec<Comparison> {
    let mut out = Vec::new();
    for (i, a) in tests.iter().enumerate() {
        if !a.spec.primary || a.spec.baseline.is_none() {
            continue;
        }
        for b in &tests[i + 1..] {
            if b.spec.primary && b.spec.baseline == a.spec.baseline {
                let mut c = compare(a, b);
                c.family = Family::Contrast;
                c.paper_relative_change = None;
                out.push(c);
            }
        }
    }
    out
}

/// One robot's LSTM of one seed.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct LstmRobot {
    /// The LSTMs' directory within the seed: `lstm/<baseline>-<inputs>`.
    pub group: String,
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
    /// Whether its test RMSE is not below the constant-velocity predictor's
    /// (`test_rmse_m ≥ baseline_rmse_m`); `None` without both.
    pub not_better_than_constant_velocity: Option<bool>,
}

/// One Holm family of the study's comparisons, and what an exact test can reach in it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct FamilyDesign {
    /// Which family.
    pub family: Family,
    /// Its comparisons (the variants' names).
    pub comparisons: Vec<String>,
    /// Those with a test of the window collisions (two paired seeds at least): the m of Holm's
    /// correction there.
    pub tested: usize,
    /// The fewest paired seeds among them (window collisions).
    pub min_pairs: Option<usize>,
    /// The most paired seeds among them.
    pub max_pairs: Option<usize>,
    /// The smallest p-value the exact sign-flip test can give in the family, whatever the
    /// data: 2/2ⁿ with the most pairs n ([`stats::sign_flip_min_p`]).
    pub smallest_exact_p: Option<f64>,
    /// m times that: the smallest Holm-adjusted exact p-value the family allows.
    pub smallest_holm_exact_p: Option<f64>,
    /// Whether an exact test can pass Holm's correction at α = 0.05 in this family at all.
    pub exact_can_reject: Option<bool>,
}

/// The design of the study's comparisons, as measured.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Design {
    /// Whether any variant is marked primary (else one family of every comparison).
    pub primaries_declared: bool,
    /// The Holm families: primary and secondary, or the one of all comparisons.
    pub families: Vec<FamilyDesign>,
    /// The analysis the verdicts come from.
    pub primary_analysis: String,
    /// The tests reported beside it.
    pub other_tests: String,
    /// How the interval of each relative change is computed.
    pub change_interval: String,
    /// Comparisons with their baseline's draws (common random numbers).
    pub common_draws: Vec<String>,
    /// Comparisons with other draws (paired by seed index only).
    pub other_draws: Vec<String>,
    /// The A/A checks among them (variants).
    pub aa_checks: Vec<String>,
    /// Mean over the common-draws comparisons of the correlation between a seed's baseline and
    /// variant window collisions.
    pub mean_window_correlation: Option<f64>,
    /// Mean over them of the share of the variance the pairing removed (window collisions).
    pub mean_window_variance_removed: Option<f64>,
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
    /// `study.json` as read.
    pub config: StudyPlan,
    /// Seeds.
    pub seeds: Vec<u64>,
    /// Robots per run.
    pub robots: usize,
    /// Per variant.
    pub tests: Vec<TestReport>,
    /// Every variant with a baseline against it.
    pub comparisons: Vec<Comparison>,
    /// The design of the comparisons: families, what is exact, what the pairing achieved.
    pub design: Design,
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

fn seed_result(
    seed: u64,
    s: &RunSummary,
    robots: usize,
    telemetry: Option<&[RobotTelemetry]>,
) -> SeedResult {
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
    let telemetry = telemetry.unwrap_or_default();
    let all_rewards: Vec<f64> = telemetry
        .iter()
        .flat_map(|r| r.rewards.iter().map(|&(_, x)| x))
        .collect();
    let reward_rolling_std = (0..robots)
        .map(|k| {
            let seg = seg?;
            let inside: Vec<f64> = telemetry
                .get(k)?
                .rewards
                .iter()
                .filter(|&&(t, _)| t >= seg.start_tick && t < seg.end_tick)
                .map(|&(_, x)| x)
                .collect();
            stats::rolling_mean_std(&inside, ROLLING_TICKS)
        })
        .collect();
    SeedResult {
        reflex_triggers: s.events.reflex_triggers_robot + s.events.reflex_triggers_wall,
        mean_reward: stats::mean(&all_rewards),
        reward_rolling_std,
        cr_counts: tally_cr(telemetry.iter().flat_map(|r| r.cr.iter().map(|&v| (v, 1)))),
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

/// (value, ticks) pairs summed by value (values within 1e-9 count together), sorted by value.
fn tally_cr(counts: impl IntoIterator<Item = (f64, u64)>) -> Vec<CrCount> {
    let mut total: BTreeMap<i64, CrCount> = BTreeMap::new();
    for (value, ticks) in counts {
        total
            .entry((value * 1e9).round() as i64)
            .or_insert(CrCount { value, ticks: 0 })
            .ticks += ticks;
    }
    total.into_values().collect()
}

fn summarize(seeds: &[SeedResult], summaries: &[&RunSummary], robots: usize) -> TestSummary {
    let cr = tally_cr(
        seeds
            .iter()
            .flat_map(|s| s.cr_counts.iter().map(|c| (c.value, c.ticks))),
    );
    let cr_reports: u64 = cr.iter().map(|c| c.ticks).sum();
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
        reward_rolling_std: (0..robots)
            .map(|k| estimate_of(seeds, |s| s.reward_rolling_std[k]))
            .collect(),
        cr_shares: cr
            .iter()
            .map(|c| (c.value, c.ticks as f64 / cr_reports.max(1) as f64))
            .collect(),
        cr_reports,
        segment_collisions: estimate_of(seeds, |s| s.segment_collisions.map(|c| c as f64)),
        window_collisions: estimate_of(seeds, |s| s.window_collisions.map(|c| c as f64)),
        wall_triggers: estimate_of(seeds, |s| Some(s.wall_triggers as f64)),
        collisions: estimate_of(seeds, |s| Some(s.collisions as f64)),
        reflex_triggers: estimate_of(seeds, |s| Some(s.reflex_triggers as f64)),
        mean_reward: estimate_of(seeds, |s| s.mean_reward),
        contacts: estimate_of(seeds, |s| Some(s.contacts as f64)),
        ticks_per_sec: estimate_of(seeds, |s| Some(s.ticks_per_sec)),
        self_id_accuracy,
        agent_reward: seeds.iter().all(|s| s.agent_reward),
    }
}

/// Compares `test` with `baseline` over the seeds both completed (Holm's adjustment is
/// applied across comparisons afterwards, by [`adjust`]).
pub fn compare(baseline: &TestReport, test: &TestReport) -> Comparison {
    let metrics: Vec<MetricComparison> = METRICS
        .iter()
        .map(|(m, label)| compare_metric(baseline, test, m, label))
        .collect();
    let (a, b) = (&metrics[0].baseline_values, &metrics[0].variant_values);
    let relative_change: Vec<Option<f64>> = a
        .iter()
        .zip(b)
        .map(|(x, y)| stats::relative_change(*x, *y))
        .collect();
    let defined: Vec<f64> = relative_change.iter().flatten().copied().collect();
    let paper_relative_change = test
        .spec
        .paper_row
        .as_deref()
        .and_then(paper_relative_change);
    Comparison {
        test: test.spec.name.clone(),
        baseline: baseline.spec.name.clone(),
        common_draws: baseline.spec.draws == test.spec.draws,
        family: if test.spec.primary {
            Family::Primary
        } else {
            Family::Secondary
        },
        scripted: test.spec.policy != "dqn",
        aa_check: is_aa_check(&baseline.spec, &test.spec),
        welch: stats::welch_t_test(a, b),
        relative_change,
        mean_relative_change: stats::mean(&defined),
        paper_relative_change,
        verdict: Verdict::CannotTest,
        verdict_exact: Verdict::CannotTest,
        metrics,
    }
}

/// Whether `variant` is an A/A check of `baseline`: the same configuration (policy, agents'
/// language, turn rate, anticipation, agent options, world, LSTM inputs) with other draws, so
/// that the two differ only by their random numbers.
pub fn is_aa_check(baseline: &VariantPlan, variant: &VariantPlan) -> bool {
    variant.draws != baseline.draws
        && variant.policy == baseline.policy
        && variant.agents == baseline.agents
        && variant.turn_radps == baseline.turn_radps
        && variant.anticipation == baseline.anticipation
        && variant.agent_options == baseline.agent_options
        && variant.world == baseline.world
        && variant.lstm_inputs == baseline.lstm_inputs
}

/// Holm's adjustment of one p-value per comparison (`p` of quantity `m`) within the
/// comparisons `members`, in their order.
fn holm_within(
    comparisons: &[Comparison],
    members: &[usize],
    m: usize,
    p: impl Fn(&MetricComparison) -> Option<f64>,
) -> Vec<Option<f64>> {
    let raw: Vec<Option<f64>> = members
        .iter()
        .map(|&i| p(&comparisons[i].metrics[m]))
        .collect();
    stats::holm(&raw)
}

/// A verdict from a mean difference and its Holm-adjusted p-value.
fn verdict_of(mean_difference: Option<f64>, holm_p: Option<f64>) -> Verdict {
    match (mean_difference, holm_p) {
        (Some(d), Some(p)) if p < ALPHA && d < 0.0 => Verdict::Reduction,
        (Some(_), Some(p)) if p < ALPHA => Verdict::Increase,
        (Some(_), Some(_)) => Verdict::NoSignificantDifference,
        _ => Verdict::CannotTest,
    }
}

/// Holm's adjustment of every quantity's p-values (paired t, sign-flip, Wilcoxon) within each
/// family of `comparisons`: the primaries (variants marked `primary`) and the secondaries
/// (the others) separately, or, when no comparison is primary, one family of them all (their
/// [`Comparison::family`] becomes [`Family::All`]). Then the verdicts on the window collisions:
/// from the adjusted paired t-test ([`Comparison::verdict`]) and the adjusted sign-flip test
/// ([`Comparison::verdict_exact`]).
pub fn adjust(comparisons: &mut [Comparison]) {
    if !comparisons.iter().any(|c| c.family == Family::Primary) {
        for c in comparisons.iter_mut() {
            c.family = Family::All;
        }
    }
    for family in [
        Family::Primary,
        Family::Secondary,
        Family::All,
        Family::Contrast,
    ] {
        let members: Vec<usize> = (0..comparisons.len())
            .filter(|&i| comparisons[i].family == family)
            .collect();
        for m in 0..METRICS.len() {
            let t = holm_within(comparisons, &members, m, |x| x.paired.as_ref().map(|t| t.p));
            let f = holm_within(comparisons, &members, m, |x| {
                x.sign_flip.as_ref().map(|s| s.p_two_sided)
            });
            let w = holm_within(comparisons, &members, m, |x| {
                x.wilcoxon.as_ref().map(|w| w.p_two_sided)
            });
            for (k, &i) in members.iter().enumerate() {
                let x = &mut comparisons[i].metrics[m];
                x.holm_t_p = t[k];
                x.holm_sign_flip_p = f[k];
                x.holm_wilcoxon_p = w[k];
            }
        }
    }
    for c in comparisons.iter_mut() {
        let window = c.window();
        let verdict = verdict_of(
            window.paired.as_ref().map(|t| t.mean_difference),
            window.holm_t_p,
        );
        let exact = verdict_of(
            window.sign_flip.as_ref().map(|s| s.mean_difference),
            window.holm_sign_flip_p,
        );
        (c.verdict, c.verdict_exact) = (verdict, exact);
    }
}

/// The design of `comparisons` (after [`adjust`]): their families and what an exact test can
/// reach in each, the analyses, what the pairing achieved, the A/A checks.
pub fn design(comparisons: &[Comparison]) -> Design {
    let primaries_declared = comparisons.iter().any(|c| c.family == Family::Primary);
    let families = [
        Family::Primary,
        Family::Secondary,
        Family::All,
        Family::Contrast,
    ]
    .into_iter()
    .filter_map(|family| {
        let members: Vec<&Comparison> = comparisons.iter().filter(|c| c.family == family).collect();
        if members.is_empty() {
            return None;
        }
        let tested: Vec<usize> = members
            .iter()
            .filter(|c| c.window().paired.is_some())
            .map(|c| c.window().seeds.len())
            .collect();
        let (min_pairs, max_pairs) = (tested.iter().min().copied(), tested.iter().max().copied());
        let smallest_exact_p = max_pairs.map(stats::sign_flip_min_p);
        let smallest_holm_exact_p = smallest_exact_p.map(|p| (p * tested.len() as f64).min(1.0));
        Some(FamilyDesign {
            family,
            comparisons: members.iter().map(|c| c.label()).collect(),
            tested: tested.len(),
            min_pairs,
            max_pairs,
            smallest_exact_p,
            smallest_holm_exact_p,
            exact_can_reject: smallest_holm_exact_p.map(|p| p < ALPHA),
        })
    })
    .collect();
    let names = |keep: &dyn Fn(&Comparison) -> bool| -> Vec<String> {
        comparisons
            .iter()
            .filter(|c| keep(c))
            .map(|c| c.test.clone())
            .collect()
    };
    let common: Vec<&MetricComparison> = comparisons
        .iter()
        .filter(|c| c.common_draws)
        .map(Comparison::window)
        .collect();
    let mean_of = |f: fn(&MetricComparison) -> Option<f64>| {
        stats::mean(&common.iter().filter_map(|m| f(m)).collect::<Vec<_>>())
    };
    Design {
        primaries_declared,
        families,
        primary_analysis: "paired t-test of the per-seed differences (variant − baseline), \
         two-sided, Holm-adjusted within its family"
            .into(),
        other_tests: format!(
            "exact sign-flip permutation test of the same differences (all 2^n sign \
             assignments up to n = {} pairs, else {} seeded Monte Carlo draws), Wilcoxon \
             signed-rank test, both Holm-adjusted likewise; Welch's unpaired t-test, unadjusted",
            stats::SIGN_FLIP_EXACT_MAX_N,
            stats::SIGN_FLIP_DRAWS
        ),
        change_interval: format!(
            "Fieller's 95 % interval for the ratio of the paired means (with their covariance), \
             as a change (variant − baseline)/|baseline|; a paired percentile bootstrap ({} \
             resamples, seed {:#x}) in report.json for reference",
            stats::BOOTSTRAP_RESAMPLES,
            stats::BOOTSTRAP_SEED
        ),
        common_draws: names(&|c| c.common_draws),
        other_draws: names(&|c| !c.common_draws),
        aa_checks: names(&|c| c.aa_check),
        mean_window_correlation: mean_of(|m| m.correlation),
        mean_window_variance_removed: mean_of(|m| m.variance_removed),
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
    let config = records::read_study(dir)?;
    let on_disk = records::seeds_on_disk(dir);
    let mut seeds = config.seeds.clone();
    for s in &on_disk {
        if !seeds.contains(s) {
            notes.push(format!(
                "`seed_{s}` is on disk but not in `study.json`; it is included"
            ));
            seeds.push(*s);
        }
    }
    let specs = config.variants.clone();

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
        // The variant's own seeds, and any other on disk.
        let variant_seeds: Vec<u64> = seeds
            .iter()
            .copied()
            .filter(|s| spec.seeds.contains(s) || summaries.contains_key(&(*s, spec.name.clone())))
            .collect();
        for &seed in &variant_seeds {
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
                                "{run} ran {} ticks, `study.json` says {t}",
                                s.ticks_completed
                            ));
                        }
                    }
                    let telemetry =
                        records::read_telemetry(&records::run_dir(dir, seed, &spec.name))?;
                    let r = seed_result(seed, s, robots, telemetry.as_deref());
                    results.push(r);
                    used.push(s);
                }
            }
        }
        missing.extend(incomplete.iter().cloned());
        let summary = (!results.is_empty()).then(|| summarize(&results, &used, robots));
        tests.push(TestReport {
            paper: spec.paper_row.as_deref().and_then(paper_row),
            spec: spec.clone(),
            seeds: results,
            incomplete,
            summary,
            lstm_check: None,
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

    let mut comparisons: Vec<Comparison> = tests
        .iter()
        .filter_map(|t| {
            let base = tests
                .iter()
                .find(|b| Some(&b.spec.name) == t.spec.baseline.as_ref())?;
            Some(compare(base, t))
        })
        .collect();
    comparisons.extend(contrasts(&tests));
    adjust(&mut comparisons);
    let design = design(&comparisons);

    // LSTM: every (baseline, inputs) the variants use, per seed and robot.
    let mut groups: Vec<(String, Vec<u64>)> = Vec::new();
    for spec in &specs {
        let Some(group) = spec.lstm_dir() else {
            continue;
        };
        match groups.iter_mut().find(|(g, _)| *g == group) {
            Some((_, seeds)) => {
                let new: Vec<u64> = spec
                    .seeds
                    .iter()
                    .copied()
                    .filter(|s| !seeds.contains(s))
                    .collect();
                seeds.extend(new);
            }
            None => groups.push((group, spec.seeds.clone())),
        }
    }
    let mut lstm = Vec::new();
    for (group, group_seeds) in &groups {
        for &seed in group_seeds {
            let ldir = records::lstm_dir(dir, seed, group);
            let at = |file: String| format!("`seed_{seed}/{group}/{file}`");
            for robot in 0..robots {
                let model = ldir.join(format!("robot_{robot}.safetensors"));
                if !model.exists() {
                    missing.push(format!(
                        "{}: missing",
                        at(format!("robot_{robot}.safetensors"))
                    ));
                }
                let losses = records::read_losses(&ldir, robot)?;
                if losses.is_none() {
                    missing.push(format!(
                        "{}: missing",
                        at(format!("robot_{robot}.safetensors.losses.csv"))
                    ));
                }
                let result = records::read_lstm_outcome(&ldir, robot)?;
                if result.is_none() && model.exists() {
                    missing.push(format!("{}: missing", at(format!("robot_{robot}.json"))));
                }
                let losses = losses.unwrap_or_default();
                let last = losses.last();
                if result.is_some() || !losses.is_empty() {
                    lstm.push(LstmRobot {
                        group: group.clone(),
                        seed,
                        robot,
                        epochs: losses.len(),
                        final_train_loss: last.map(|l| l.train_loss),
                        final_val_loss: last.and_then(|l| l.val_loss),
                        final_val_rmse_m: last.and_then(|l| l.val_rmse_m),
                        not_better_than_constant_velocity: result
                            .as_ref()
                            .and_then(|r| Some(r.test_rmse_m? >= r.baseline_rmse_m?)),
                        result,
                    });
                }
            }
        }
    }

    // Each LSTM variant's LSTMs against constant velocity.
    for t in tests.iter_mut() {
        let Some(group) = t.spec.lstm_dir() else {
            continue;
        };
        let mine: Vec<&LstmRobot> = lstm
            .iter()
            .filter(|l| l.group == group && t.spec.seeds.contains(&l.seed))
            .collect();
        let rmse = |l: &LstmRobot| {
            let r = l.result.as_ref()?;
            Some((r.test_rmse_m?, r.baseline_rmse_m?))
        };
        t.lstm_check = Some(LstmCheck {
            checked: mine.iter().filter(|l| rmse(l).is_some()).count(),
            not_better: mine
                .iter()
                .filter(|l| l.not_better_than_constant_velocity == Some(true))
                .filter_map(|l| {
                    let (test, cv) = rmse(l)?;
                    Some(LstmFlag {
                        seed: l.seed,
                        robot: l.robot,
                        test_rmse_m: test,
                        baseline_rmse_m: cv,
                    })
                })
                .collect(),
            group,
        });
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
        tests,
        comparisons,
        design,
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
    fn cr_values_are_summed_by_value_and_sorted() {
        let tally = tally_cr([(0.2, 3), (-0.2, 1), (0.2 + 1e-12, 2), (0.0, 4)]);
        assert_eq!(
            tally,
            [
                CrCount {
                    value: -0.2,
                    ticks: 1
                },
                CrCount {
                    value: 0.0,
                    ticks: 4
                },
                CrCount {
                    value: 0.2,
                    ticks: 5
                },
            ]
        );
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

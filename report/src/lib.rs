//! Arena's study report (and the paper's, `arena paper` being the paper's study), built from the
//! records of a study directory alone.
//!
//! [`write_report`] reads `DIR/study.json`, `DIR/stages.json`, every run directory
//! `DIR/seed_<s>/<variant>/` (`summary.json`, `telemetry.csv`, `ticks.csv`, `config.toml`) and
//! the LSTM stages' files
//! `DIR/seed_<s>/lstm/<baseline>-<inputs>/robot_<k>.{safetensors,safetensors.losses.csv,json}`,
//! and writes:
//!
//! - `DIR/report.md`: Table 1 (mean ± 95 % confidence interval over seeds beside the paper's
//!   numbers, each seed in an appendix), every variant against its baseline (paired
//!   differences with CIs, paired t and Wilcoxon signed-rank tests, Holm-corrected, the
//!   smallest effect detectable at 80 % power), how often each Cr value occurred, the figures,
//!   the LSTM results, ground-truth extras, stage wall times, the configuration, the versions
//!   and every open choice;
//! - `DIR/report.json`: the same numbers ([`Report`]);
//! - `DIR/figures/*.png`: the paper's Figures 5 (reward rolling mean and collisions per
//!   segment, one per variant), 6 (LSTM losses) and 7 (trajectories), for the first seed, and
//!   a dose–response figure (window collisions against k) when variants differ only in k.
//!
//! Missing or unfinished runs and stages never stop the report: they are listed in it.

#![warn(missing_docs)]

pub mod analysis;
pub mod figures;
mod markdown;
pub mod records;
pub mod stats;

use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

pub use analysis::{Report, Verdict};

/// Rolling-mean window of the reward figures (the paper's 100).
pub const ROLLING_WINDOW: usize = 100;
/// Points of each robot's trajectory drawn (the paper's 2 000).
pub const TRAJECTORY_POINTS: usize = 2000;

/// The files [`write_report`] wrote, and the numbers in them.
#[derive(Clone, Debug)]
pub struct ReportOutput {
    /// `DIR/report.md`.
    pub markdown: PathBuf,
    /// `DIR/report.json`.
    pub json: PathBuf,
    /// `DIR/figures/*.png`, in the order the report shows them.
    pub figures: Vec<PathBuf>,
    /// Every number of the report.
    pub report: Report,
}

/// Builds the report of the `arena paper` directory `dir` from its records: writes
/// `dir/report.md`, `dir/report.json` and `dir/figures/*.png` and returns their paths.
///
/// Fails only if `dir` does not exist, a record present on disk cannot be parsed, or a file
/// cannot be written; missing runs or stages are reported in the report itself.
pub fn write_report(dir: &Path) -> Result<ReportOutput> {
    anyhow::ensure!(
        dir.is_dir(),
        "{} is not a directory (expected the --out directory of `arena paper`)",
        dir.display()
    );
    let (mut report, summaries) = analysis::analyze(dir)?;
    let figures_dir = dir.join("figures");
    fs::create_dir_all(&figures_dir)
        .with_context(|| format!("cannot create {}", figures_dir.display()))?;
    let figures = draw_figures(dir, &figures_dir, &mut report, &summaries)?;

    let markdown = dir.join("report.md");
    fs::write(&markdown, markdown::render(&report, dir))
        .with_context(|| format!("cannot write {}", markdown.display()))?;
    let json = dir.join("report.json");
    fs::write(&json, serde_json::to_string_pretty(&report)? + "\n")
        .with_context(|| format!("cannot write {}", json.display()))?;
    Ok(ReportOutput {
        markdown,
        json,
        figures,
        report,
    })
}

/// The rewards of a run for Figure 5: the agents' (telemetry) if any, else the ground truth's
/// recomputed from `ticks.csv` (the reward of the action at tick n is that of the frontal
/// minimum at n + 1). The flag says whether they are the agents'.
fn run_rewards(run: &Path) -> Result<Option<(Vec<records::RewardSeries>, bool)>> {
    if let Some(robots) = records::read_telemetry(run)? {
        let r: Vec<records::RewardSeries> = robots.into_iter().map(|t| t.rewards).collect();
        if r.iter().any(|v| !v.is_empty()) {
            return Ok(Some((r, true)));
        }
    }
    let Some(ticks) = records::read_ticks(run)? else {
        return Ok(None);
    };
    let config = records::read_run_config(run)?;
    let reward = |d: f64| {
        if d < config.reward_collision_m {
            -1.0
        } else if d < config.reward_near_m {
            -0.2
        } else {
            1.0
        }
    };
    let rewards: Vec<records::RewardSeries> = ticks
        .iter()
        .map(|rows| {
            rows.windows(2)
                .map(|w| (w[0].tick, reward(w[1].frontal_min_m)))
                .collect()
        })
        .collect();
    Ok(rewards
        .iter()
        .any(|v| !v.is_empty())
        .then_some((rewards, false)))
}

fn draw_figures(
    dir: &Path,
    figures_dir: &Path,
    report: &mut Report,
    summaries: &analysis::Summaries,
) -> Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    let mut add = |report: &mut Report, path: PathBuf, caption: String| {
        report.figures.push(analysis::Figure {
            path: format!(
                "figures/{}",
                path.file_name().unwrap_or_default().to_string_lossy()
            ),
            caption,
        });
        written.push(path);
    };
    let tests: Vec<records::VariantPlan> = report.tests.iter().map(|t| t.spec.clone()).collect();
    let seeds = report.seeds.clone();

    // Figure 5, one per test.
    for spec in &tests {
        let mut drawn = false;
        for &seed in &seeds {
            let run = records::run_dir(dir, seed, &spec.name);
            let Some((rewards, agent)) = run_rewards(&run)? else {
                continue;
            };
            let summary = summaries.get(&(seed, spec.name.clone()));
            let segments = summary
                .and_then(|s| s.metrics.as_ref())
                .map(|m| m.segments.clone())
                .unwrap_or_default();
            let path = figures_dir.join(format!("reward_{}.png", spec.name));
            let status = summary.map(|s| s.status.as_str()).unwrap_or("no summary");
            let title = format!(
                "{} (seed {seed}): reward, rolling mean of {ROLLING_WINDOW}, and collisions per segment",
                spec.name
            );
            figures::reward_figure(&path, &title, &rewards, &segments, ROLLING_WINDOW)
                .with_context(|| format!("cannot draw {}", path.display()))?;
            let caption = format!(
                "Figure 5, {} ({}), seed {seed} (run {status}): {} reward per robot as a rolling \
                 mean of the last {ROLLING_WINDOW} ticks (robot 1 red, robot 2 blue); grey bars: \
                 collisions R1+R2 per segment (right axis).",
                spec.name,
                describe(spec),
                if agent {
                    "agent-reported"
                } else {
                    "ground-truth"
                },
            );
            add(report, path, caption);
            drawn = true;
            break;
        }
        if !drawn {
            report.missing.push(format!(
                "Figure 5 for {}: no seed has its `telemetry.csv` or `ticks.csv`",
                spec.name
            ));
        }
    }

    // Figure 7: trajectories, one panel per test.
    let mut panels = Vec::new();
    let mut side = None;
    for spec in &tests {
        for &seed in &seeds {
            let run = records::run_dir(dir, seed, &spec.name);
            let Some(ticks) = records::read_ticks(&run)? else {
                continue;
            };
            if ticks.iter().all(Vec::is_empty) {
                continue;
            }
            if side.is_none() {
                side = Some(records::read_run_config(&run)?.arena_side_m);
            }
            let robots: Vec<Vec<records::TickRow>> = ticks
                .into_iter()
                .map(|rows| rows[rows.len().saturating_sub(TRAJECTORY_POINTS)..].to_vec())
                .collect();
            let (first, last) = robots
                .iter()
                .filter_map(|r| r.first().zip(r.last()))
                .fold((u64::MAX, 0), |(a, b), (f, l)| {
                    (a.min(f.tick), b.max(l.tick))
                });
            panels.push(figures::TrajectoryPanel {
                title: format!(
                    "{} (seed {seed}), ticks {}–{}",
                    spec.name,
                    analysis::tick_label(first),
                    analysis::tick_label(last + 1)
                ),
                robots,
            });
            break;
        }
    }
    if panels.is_empty() {
        report
            .missing
            .push("Figure 7: no run has its `ticks.csv`".into());
    } else {
        let path = figures_dir.join("trajectories.png");
        figures::trajectories_figure(&path, &panels, side.unwrap_or(2.5))
            .with_context(|| format!("cannot draw {}", path.display()))?;
        let caption = format!(
            "Figure 7: the last {TRAJECTORY_POINTS} positions of each robot (robot 1 red, robot 2 \
             blue; a dot marks the last one) inside the {:.2} m arena square, per test, first \
             seed with the run.",
            side.unwrap_or(2.5)
        );
        add(report, path, caption);
    }

    // Dose–response: window collisions against k, for variants that differ only in k.
    // Keyed by the variant without its k, name, seeds and paper row: what the series share.
    let mut series: Vec<(records::VariantPlan, figures::DoseSeries)> = Vec::new();
    for t in report.tests.iter().filter(|t| t.spec.has_anticipation()) {
        if t.spec.baseline.is_none() {
            continue;
        }
        let Some(k) = t
            .spec
            .agent_options
            .get("k")
            .map_or(Some(1.0), |k| k.parse::<f64>().ok())
        else {
            continue;
        };
        let Some(window) = t.summary.as_ref().and_then(|s| s.window_collisions.clone()) else {
            continue;
        };
        let mut key = t.spec.clone();
        key.agent_options.remove("k");
        key.name.clear();
        key.seeds.clear();
        key.paper_row = None;
        let point = figures::DosePoint {
            x: k,
            mean: window.mean,
            ci95: window.ci95,
        };
        match series.iter_mut().find(|(k, _)| *k == key) {
            Some((_, s)) => s.points.push(point),
            None => {
                let name = describe(&key);
                series.push((
                    key,
                    figures::DoseSeries {
                        name,
                        points: vec![point],
                    },
                ));
            }
        }
    }
    // A dose–response needs two doses at least.
    series.retain(|(_, s)| s.points.iter().any(|p| p.x != s.points[0].x));
    if let Some(base) = series.first().and_then(|(k, _)| k.baseline.clone()) {
        let baseline = report
            .tests
            .iter()
            .find(|t| t.spec.name == base)
            .and_then(|t| {
                t.summary
                    .as_ref()?
                    .window_collisions
                    .as_ref()
                    .map(|e| e.mean)
            });
        let lines: Vec<figures::DoseSeries> = series
            .into_iter()
            .filter(|(k, _)| k.baseline.as_ref() == Some(&base))
            .map(|(_, mut s)| {
                s.points.sort_by(|a, b| a.x.total_cmp(&b.x));
                s
            })
            .collect();
        let path = figures_dir.join("dose_response.png");
        figures::dose_response_figure(
            &path,
            "Window collisions against the weight k of Cr",
            "k",
            "robot-caused collisions in the window",
            &lines,
            baseline,
        )
        .with_context(|| format!("cannot draw {}", path.display()))?;
        let caption = format!(
            "Dose–response: robot-caused collisions in the window (mean ± 95 % CI over seeds) \
             against the weight k of Cr, for the variants that differ only in k; dashed: \
             {base}, without anticipation."
        );
        add(report, path, caption);
    }

    // Figure 6: LSTM losses of the first seed that has them.
    if let Some(group) = tests.iter().find_map(|t| t.lstm_dir()) {
        let mut drawn = false;
        for &seed in &seeds {
            let lstm = records::lstm_dir(dir, seed, &group);
            let mut robots = Vec::new();
            for k in 0..report.robots {
                match records::read_losses(&lstm, k)? {
                    Some(l) if !l.is_empty() => robots.push(l),
                    _ => break,
                }
            }
            if robots.len() < report.robots {
                continue;
            }
            let path = figures_dir.join("lstm_loss.png");
            let title =
                format!("LSTM training and validation loss per epoch (seed {seed}, {group})");
            figures::loss_figure(&path, &title, &robots)
                .with_context(|| format!("cannot draw {}", path.display()))?;
            let caption = format!(
                "Figure 6: LSTM training loss (blue) and validation loss (orange) per epoch, one \
                 panel per robot, seed {seed}."
            );
            add(report, path, caption);
            drawn = true;
            break;
        }
        if !drawn {
            report
                .missing
                .push("Figure 6: no seed has the LSTM loss files of every robot".into());
        }
    }
    Ok(written)
}

/// "no anticipation" or "lstm anticipation, metric manhattan, k 3".
pub fn describe(spec: &records::VariantPlan) -> String {
    if !spec.has_anticipation() {
        return "no anticipation".into();
    }
    match options_text(spec) {
        None => format!("{} anticipation", spec.anticipation),
        Some(options) => format!("{} anticipation, {options}", spec.anticipation),
    }
}

/// A variant's agent options in words ("metric squared euclidean, k 3"); `None` without any.
fn options_text(spec: &records::VariantPlan) -> Option<String> {
    let options: Vec<String> = spec
        .agent_options
        .iter()
        .map(|(k, v)| format!("{} {}", k.replace('_', " "), v.replace('_', " ")))
        .collect();
    (!options.is_empty()).then(|| options.join(", "))
}

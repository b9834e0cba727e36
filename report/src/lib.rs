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
//!   numbers, each seed in an appendix), the design of the comparisons (what is paired and what
//!   the pairing achieved, the Holm families of primary and secondary comparisons, what is
//!   exact), every variant against its baseline (paired differences with CIs, the change with
//!   Fieller's interval, paired t, exact sign-flip and Wilcoxon signed-rank tests
//!   Holm-corrected, Welch's unpaired t-test, the smallest effect detectable at 80 % power),
//!   A/A checks, how often each Cr value occurred, the figures, the LSTM results (flagging those
//!   no better than constant velocity), ground-truth extras, stage wall times, the
//!   configuration, the versions and every open choice; every table says which ticks its
//!   columns count (the late-run window, the optimum segment or the whole run);
//! - `DIR/report.json`: the same numbers ([`Report`]);
//! - `DIR/figures/*.png`: the paper's Figures 5 (reward rolling mean and collisions per
//!   segment, one per variant), 6 (LSTM losses) and 7 (trajectories), for the first seed, a
//!   dose–response figure (window collisions against k) when variants differ only in k, and a
//!   trade-off figure per baseline (window collisions against wall triggers and against all
//!   reflex triggers, every variant with 95 % intervals over seeds) in a study's report (not
//!   in `arena paper`'s).
//!
//! Missing or unfinished runs and stages never stop the report: they are listed in it. But a
//! complete report (its `report.json` lists nothing missing) is never replaced by an incomplete
//! one: [`write_report`] then refuses and says why (e.g. a checked-in report whose run records
//! are not on disk).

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
/// Fails if `dir` does not exist, a record present on disk cannot be parsed, or a file cannot
/// be written; missing runs or stages are reported in the report itself. Also fails, writing
/// nothing, when `dir/report.json` is a complete report (nothing missing) and the records on
/// disk would give one with missing items ([`refuse_poorer_report`]).
pub fn write_report(dir: &Path) -> Result<ReportOutput> {
    anyhow::ensure!(
        dir.is_dir(),
        "{} is not a directory (expected the --out directory of `arena paper`)",
        dir.display()
    );
    let (mut report, summaries) = analysis::analyze(dir)?;
    // Before any figure is drawn over the complete report's ones.
    refuse_poorer_report(dir, &report)?;
    let figures_dir = dir.join("figures");
    fs::create_dir_all(&figures_dir)
        .with_context(|| format!("cannot create {}", figures_dir.display()))?;
    let figures = draw_figures(dir, &figures_dir, &mut report, &summaries)?;
    // A figure that could not be drawn is missing too (the figures drawn are the same data's).
    refuse_poorer_report(dir, &report)?;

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

/// Refuses to replace a complete report with a poorer one: an error when `dir/report.json`
/// exists, is a report, and lists nothing missing, while `new` lists missing items. (A
/// `report.json` that cannot be read as one, or that is itself incomplete, is replaced.) The
/// error says what is missing and how to write the report anyway.
pub fn refuse_poorer_report(dir: &Path, new: &Report) -> Result<()> {
    if new.missing.is_empty() {
        return Ok(());
    }
    let path = dir.join("report.json");
    let Ok(text) = fs::read_to_string(&path) else {
        return Ok(());
    };
    let Ok(old) = serde_json::from_str::<serde_json::Value>(&text) else {
        return Ok(());
    };
    let complete = old
        .get("missing")
        .and_then(serde_json::Value::as_array)
        .is_some_and(Vec::is_empty)
        && old.get("comparisons").is_some();
    if !complete {
        return Ok(());
    }
    let written = old
        .get("generated_at")
        .and_then(serde_json::Value::as_str)
        .unwrap_or("at an unknown time");
    let first: Vec<&str> = new.missing.iter().take(3).map(String::as_str).collect();
    anyhow::bail!(
        "not replacing {} (a complete report, written {written}, nothing missing) with an \
         incomplete one: the records on disk now give {} item(s) missing or unfinished ({}{}). \
         Its run records are probably not on disk (a checked-in report keeps only the report); \
         nothing was written. Restore the records, or move {} and report.md away to write the \
         incomplete report.",
        path.display(),
        new.missing.len(),
        first.join("; "),
        if new.missing.len() > first.len() {
            "; …"
        } else {
            ""
        },
        path.display()
    )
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
        key.primary = false;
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

    // The trade-off of each baseline's variants: window collisions against wall triggers and
    // against all reflex triggers. A study's figure: `arena paper`'s report keeps to the
    // paper's figures (and the dose–response, which its four tests never draw).
    let tradeoffs = if report.config.name == "paper" {
        Vec::new()
    } else {
        tradeoff_points(report)
    };
    for (base, points) in tradeoffs {
        let path = figures_dir.join(format!("tradeoff_{base}.png"));
        figures::tradeoff_figure(
            &path,
            &format!("Trade-off against {base}: robot-caused collisions (window) and reflex stops (whole run)"),
            &points,
        )
        .with_context(|| format!("cannot draw {}", path.display()))?;
        let caption = format!(
            "Trade-off against {base}: robot-caused collisions in the window ({window}, y) \
             against wall-caused reflex triggers (left) and all reflex triggers, robot- and \
             wall-caused (right), both over the whole run; mean ± 95 % CI over seeds \
             (Student's t) on both axes. Black square: {base}; grey triangles: scripted \
             policies; hollow circle: A/A check (the baseline with other draws); coloured dots: \
             the variants. Lower is better on both axes: a variant that trades collisions for \
             wall triggers moves up-left or down-right of {base}, not towards the origin.",
            window = report
                .tests
                .iter()
                .flat_map(|t| &t.seeds)
                .next()
                .map(|s| analysis::segment_label(s.window_start_tick, s.window_end_tick))
                .unwrap_or_else(|| "late run".into()),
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

/// "no anticipation", "lstm anticipation, metric manhattan, k 3", or "scripted policy avoid".
pub fn describe(spec: &records::VariantPlan) -> String {
    if spec.policy != "dqn" {
        return format!("scripted policy {}", spec.policy);
    }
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

/// The points of the trade-off figures, per baseline with comparisons (in the order of the
/// study): the baseline, every variant compared with it (scripted ones and A/A checks marked),
/// and the scripted rows without a baseline that run its turn rate and world. Variants without
/// a completed run are left out.
fn tradeoff_points(report: &Report) -> Vec<(String, Vec<figures::TradeoffPoint>)> {
    let value = |e: &Option<crate::stats::Estimate>| {
        e.as_ref().map(|e| figures::MeanCi {
            mean: e.mean,
            ci95: e.ci95,
        })
    };
    let point = |t: &analysis::TestReport, kind| {
        let s = t.summary.as_ref()?;
        Some(figures::TradeoffPoint {
            name: t.spec.name.clone(),
            kind,
            collisions: value(&s.window_collisions)?,
            wall: value(&s.wall_triggers)?,
            reflex: value(&s.reflex_triggers)?,
        })
    };
    let mut out = Vec::new();
    for base in &report.tests {
        let compared: Vec<&analysis::Comparison> = report
            .comparisons
            .iter()
            .filter(|c| c.baseline == base.spec.name && c.family != analysis::Family::Contrast)
            .collect();
        if compared.is_empty() {
            continue;
        }
        let mut points: Vec<figures::TradeoffPoint> = point(base, figures::TradeoffKind::Baseline)
            .into_iter()
            .collect();
        for t in &report.tests {
            let kind = if let Some(c) = compared.iter().find(|c| c.test == t.spec.name) {
                if c.scripted {
                    figures::TradeoffKind::Scripted
                } else if c.aa_check {
                    figures::TradeoffKind::AaCheck
                } else {
                    figures::TradeoffKind::Variant
                }
            } else if t.spec.baseline.is_none()
                && t.spec.policy != "dqn"
                && t.spec.turn_radps == base.spec.turn_radps
                && t.spec.world == base.spec.world
            {
                figures::TradeoffKind::Scripted
            } else {
                continue;
            };
            points.extend(point(t, kind));
        }
        if points.len() >= 2 {
            out.push((base.spec.name.clone(), points));
        }
    }
    out
}

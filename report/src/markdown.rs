//! `report.md`: the report a researcher reads.

use std::fmt::Write;
use std::path::Path;

use crate::analysis::{segment_label, tick_label, Comparison, Report, TestReport, Verdict, ALPHA};
use crate::stats::{Estimate, TTest};

const PAPER_TICKS: u64 = 100_000;

fn est(e: &Option<Estimate>, decimals: usize) -> String {
    match e {
        None => "–".into(),
        Some(e) => match e.ci95 {
            Some(ci) => format!("{:.*} ± {:.*}", decimals, e.mean, decimals, ci),
            None => format!("{:.*}", decimals, e.mean),
        },
    }
}

/// A count over seeds: one decimal, or the integer alone when n = 1.
fn count(e: &Option<Estimate>) -> String {
    match e {
        Some(x) if x.ci95.is_none() && x.mean.fract() == 0.0 => format!("{:.0}", x.mean),
        _ => est(e, 1),
    }
}

fn opt(v: Option<f64>, decimals: usize) -> String {
    v.map(|x| format!("{x:.decimals$}"))
        .unwrap_or_else(|| "–".into())
}

fn pct(v: Option<f64>) -> String {
    v.map(|x| format!("{:+.1} %", x * 100.0))
        .unwrap_or_else(|| "–".into())
}

fn secs(s: f64) -> String {
    if s >= 3600.0 {
        format!(
            "{:.0} h {:02.0} min",
            (s / 3600.0).floor(),
            (s % 3600.0) / 60.0
        )
    } else if s >= 60.0 {
        format!("{:.0} min {:02.0} s", (s / 60.0).floor(), s % 60.0)
    } else {
        format!("{s:.1} s")
    }
}

fn p_value(p: f64) -> String {
    if p < 1e-4 {
        "< 0.0001".into()
    } else {
        format!("{p:.4}")
    }
}

fn describe_test(t: &TestReport) -> (String, String) {
    let lstm = if t.spec.anticipation { "yes" } else { "no" };
    let metric = t
        .spec
        .metric
        .clone()
        .unwrap_or_else(|| "–".into())
        .replace('_', " ");
    (lstm.into(), metric)
}

fn verdict_text(c: &Comparison) -> String {
    match (&c.verdict, &c.paired) {
        (Verdict::CannotTest, _) => format!(
            "**cannot be tested** (n = {} paired seed{}; a test over seeds needs at least 2): \
             not established",
            c.seeds.len(),
            if c.seeds.len() == 1 { "" } else { "s" }
        ),
        (Verdict::Reproduced, Some(t)) => format!(
            "**reproduced**: significant reduction (paired t-test over {} seeds, p = {} < {ALPHA})",
            t.n,
            p_value(t.p)
        ),
        (_, Some(t)) if t.mean_difference >= 0.0 && t.p < ALPHA => format!(
            "**not reproduced**: significant *increase* (paired t-test over {} seeds, p = {})",
            t.n,
            p_value(t.p)
        ),
        (_, Some(t)) => format!(
            "**not reproduced**: no significant reduction (paired t-test over {} seeds, p = {} ≥ {ALPHA})",
            t.n,
            p_value(t.p)
        ),
        (_, None) => "**not reproduced**".into(),
    }
}

fn ttest_cell(t: &Option<TTest>) -> String {
    match t {
        None => "n < 2: –".into(),
        Some(t) => format!("t = {:.2}, df = {:.1}, p = {}", t.t, t.df, p_value(t.p)),
    }
}

/// Renders the report of `dir`.
pub fn render(r: &Report, dir: &Path) -> String {
    let mut md = String::new();
    let w = &mut md;
    let robots = r.robots;
    let cfg = &r.config;
    let ticks = cfg.ticks;
    let window = r
        .tests
        .iter()
        .flat_map(|t| &t.seeds)
        .next()
        .map(|s| (s.window_start_tick, s.window_end_tick));
    let window_label = window
        .map(|(a, b)| segment_label(a, b))
        .unwrap_or_else(|| format!("{}–end", tick_label(cfg.window_start_tick)));

    let _ = writeln!(w, "# Arena: the paper's Table 1 and figures, reproduced\n");
    let _ = writeln!(
        w,
        "*Deep Reinforcement Learning with anticipatory reward in LSTM for Collision Avoidance of \
         Mobile Robots*, §III and Table 1, rerun in Arena's simulator.\n"
    );
    if r.quick {
        let _ = writeln!(
            w,
            "> **QUICK RUN — NOT the paper's length.** {} ticks per test instead of the paper's \
             100 000 (and a shortened LSTM training): the numbers below show that the pipeline \
             works, not what the paper measured. Run `arena paper` without `--quick` for that.\n",
            ticks
        );
    } else if ticks != PAPER_TICKS {
        let _ = writeln!(
            w,
            "> **Not the paper's length:** {} ticks per test instead of the paper's 100 000; \
             collision counts are not on the paper's scale.\n",
            ticks
        );
    }
    if let Some(turn) = Some(cfg.turn_radps).filter(|&t| t != crate::analysis::PAPER_TURN_RADPS) {
        let _ = writeln!(
            w,
            "> **NOT the paper's actions:** the agents turn at ±{turn} rad/s instead of the \
             paper's ±{} rad/s (`--turn-radps`), which changes what the robots can avoid.\n",
            crate::analysis::PAPER_TURN_RADPS
        );
    }
    if !r.missing.is_empty() {
        let _ = writeln!(
            w,
            "> **INCOMPLETE:** {} item(s) missing or unfinished (see [Missing](#missing-or-unfinished)); \
             the tables use what is there.\n",
            r.missing.len()
        );
    }
    let _ = writeln!(w, "- Command: `{}`", r.command);
    let _ = writeln!(
        w,
        "- Report: `arena report {}`, written {}",
        dir.display(),
        r.generated_at
    );
    let _ = writeln!(
        w,
        "- Seeds: {} ({}); {} ticks per test; segments of {} ticks; collision window {}",
        r.seeds.len(),
        r.seeds
            .iter()
            .map(u64::to_string)
            .collect::<Vec<_>>()
            .join(", "),
        ticks,
        cfg.segment_ticks,
        window_label
    );
    let _ = writeln!(w, "- Agents: {}; {} robots", cfg.agents, robots);
    if r.total_stage_secs > 0.0 {
        let _ = writeln!(
            w,
            "- Stage wall time, summed: {} (see [Wall time](#wall-time))",
            secs(r.total_stage_secs)
        );
    }
    let _ = writeln!(w);

    // Table 1.
    let _ = writeln!(w, "## Table 1\n");
    let agent = r
        .tests
        .iter()
        .filter_map(|t| t.summary.as_ref())
        .all(|s| s.agent_reward);
    let _ = writeln!(
        w,
        "Measurements on each run's optimum segment (the complete segment with the fewest \
         collisions, the earliest on ties) and total collisions (robot-caused reflex triggers, \
         counted at onset) in the window. Ours: mean ± half-width of the 95 % confidence \
         interval over seeds (Student's t, n − 1 degrees of freedom; with n = 1 the value alone, \
         no interval). Segment: the most frequent optimum segment over seeds (seeds with it / \
         seeds). Rewards: {}; standard deviations are population ones within the segment. Each \
         seed's values are in the [appendix](#appendix-each-seed).\n",
        if agent {
            "as reported by the agents (computed on their noisy lidar)"
        } else {
            "the agents' where reported, else the server's ground truth"
        }
    );
    let mut header = String::from("| Test | LSTM | Metric | | Segment |");
    for k in 0..robots {
        let _ = write!(header, " Avg reward R{} |", k + 1);
    }
    for k in 0..robots {
        let _ = write!(header, " Std dev R{} |", k + 1);
    }
    let sum_label = (1..=robots)
        .map(|k| format!("R{k}"))
        .collect::<Vec<_>>()
        .join("+");
    let _ = write!(
        header,
        " Collisions {sum_label} | Total collisions ({window_label}) |"
    );
    let _ = writeln!(w, "{header}");
    let _ = writeln!(w, "|{}", "---|".repeat(7 + 2 * robots));
    for t in &r.tests {
        let (lstm, metric) = describe_test(t);
        let name = &t.spec.name;
        match &t.summary {
            Some(s) => {
                let mut row = format!(
                    "| {name} | {lstm} | {metric} | ours (n = {}) | {} |",
                    s.n,
                    s.segment_mode
                        .as_ref()
                        .map(|m| format!("{m} ({}/{})", s.segment_mode_count, s.n))
                        .unwrap_or_else(|| "–".into())
                );
                for e in &s.reward_mean {
                    let _ = write!(row, " {} |", est(e, 2));
                }
                for e in &s.reward_std {
                    let _ = write!(row, " {} |", est(e, 2));
                }
                let _ = write!(
                    row,
                    " {} | {} |",
                    count(&s.segment_collisions),
                    count(&s.window_collisions)
                );
                let _ = writeln!(w, "{row}");
            }
            None => {
                let _ = writeln!(
                    w,
                    "| {name} | {lstm} | {metric} | ours | **no completed run** |{}",
                    " – |".repeat(2 * robots + 2)
                );
            }
        }
        if let Some(p) = &t.paper {
            let mut row = format!("| | | | paper | {} |", p.segment);
            for k in 0..robots {
                let _ = write!(row, " {} |", opt(p.reward_mean.get(k).copied(), 2));
            }
            for k in 0..robots {
                let _ = write!(row, " {} |", opt(p.reward_std.get(k).copied(), 2));
            }
            let _ = write!(
                row,
                " {:.0} | {:.0} |",
                p.segment_collisions, p.window_collisions
            );
            let _ = writeln!(w, "{row}");
        }
    }
    let _ = writeln!(w);

    // Collisions against the baseline.
    if let Some(base) = &r.baseline {
        let _ = writeln!(w, "## Collisions against {base}\n");
        let _ = writeln!(
            w,
            "Total collisions in the window ({window_label}) of each test against {base}, over \
             the seeds where both runs completed. Mean change: the mean over seeds of each seed's \
             relative change (seeds where {base} had no collision are left out of it); ratio of \
             means: mean(test) / mean({base}) − 1. The verdict uses a two-sided **paired t-test** \
             on the per-seed differences, at α = {ALPHA}: *reproduced* means a significant \
             reduction, the direction the paper reports. {design} Welch's t-test (unpaired) is \
             given beside it.\n",
            design = pairing_design(base, &r.comparisons),
        );
        let _ = writeln!(
            w,
            "| Test | Seeds | {base} mean | Test mean | Mean change | Ratio of means | Paired t-test | Welch's t-test | Paper | Verdict |"
        );
        let _ = writeln!(w, "|---|---|---|---|---|---|---|---|---|---|");
        for c in &r.comparisons {
            let short = match c.verdict {
                Verdict::Reproduced => "reproduced",
                Verdict::NotReproduced => "not reproduced",
                Verdict::CannotTest => "cannot test (n < 2)",
            };
            let _ = writeln!(
                w,
                "| {} | {} | {} | {} | {} | {} | {} | {} | {} | **{short}** |",
                c.test,
                c.seeds.len(),
                opt(crate::stats::mean(&c.baseline_collisions), 1),
                opt(crate::stats::mean(&c.test_collisions), 1),
                pct(c.mean_relative_change),
                pct(c.ratio_of_means_change),
                ttest_cell(&c.paired),
                ttest_cell(&c.welch),
                pct(c.paper_relative_change),
            );
        }
        let _ = writeln!(w);
        for c in &r.comparisons {
            let metric = r
                .tests
                .iter()
                .find(|t| t.spec.name == c.test)
                .map(|t| describe_test(t).1)
                .unwrap_or_default();
            let _ = writeln!(
                w,
                "- **{}** ({metric}): {} window collisions on average against {} for {base} \
                 ({} by the ratio of means; the paper: {}) — {}.",
                c.test,
                opt(crate::stats::mean(&c.test_collisions), 1),
                opt(crate::stats::mean(&c.baseline_collisions), 1),
                pct(c.ratio_of_means_change),
                pct(c.paper_relative_change),
                verdict_text(c)
            );
        }
        let _ = writeln!(w);
    }

    // Figures.
    let _ = writeln!(w, "## Figures\n");
    if r.figures.is_empty() {
        let _ = writeln!(w, "No figure could be drawn (see Missing).\n");
    }
    for f in &r.figures {
        let _ = writeln!(w, "![{}]({})\n\n*{}*\n", f.caption, f.path, f.caption);
    }

    // LSTM.
    if !r.lstm.is_empty() {
        let _ = writeln!(w, "## LSTM predictors\n");
        let l = &cfg.lstm;
        let _ = writeln!(
            w,
            "Training parameters: {} epochs, batch {}, Adam lr {}, L2 weight decay {}, \
             chronological validation fraction {}, early stopping {}.\n",
            l.epochs,
            l.batch_size,
            l.lr,
            l.weight_decay,
            l.val_fraction,
            l.early_stopping.map_or("never".to_string(), |p| format!(
                "after {p} epochs without progress"
            ))
        );
        let _ = writeln!(
            w,
            "| Seed | Robot | Epochs | Final train loss | Final val loss | Final val RMSE (m) | Test RMSE (m) | Constant-velocity RMSE (m) | Samples |"
        );
        let _ = writeln!(w, "|---|---|---|---|---|---|---|---|---|");
        for l in &r.lstm {
            let res = l.result.as_ref();
            let _ = writeln!(
                w,
                "| {} | R{} | {} | {} | {} | {} | {} | {} | {} |",
                l.seed,
                l.robot + 1,
                l.epochs,
                opt(l.final_train_loss, 4),
                opt(l.final_val_loss, 4),
                opt(l.final_val_rmse_m, 4),
                opt(res.and_then(|r| r.test_rmse_m), 4),
                opt(res.and_then(|r| r.baseline_rmse_m), 4),
                res.map(|r| r.train_samples.to_string())
                    .unwrap_or_else(|| "–".into()),
            );
        }
        let _ = writeln!(w, "\nThe paper reports a final test RMSE around 0.03.\n");
    }

    // Ground-truth extras.
    let _ = writeln!(w, "## Ground-truth extras\n");
    let _ = writeln!(
        w,
        "Per run, over the whole run, mean ± 95 % CI over seeds: robot-caused reflex triggers \
         (the paper's collisions), wall-caused reflex triggers, physical contacts (robot–robot \
         and robot–wall onsets), self-identification accuracy in the anonymous pose list (over \
         all seeds' scored ticks), simulation speed.\n"
    );
    let mut header = String::from("| Test | Runs | Collisions | Wall triggers | Contacts |");
    for k in 0..robots {
        let _ = write!(header, " Self-id R{} |", k + 1);
    }
    let _ = writeln!(w, "{header} Ticks/s |");
    let _ = writeln!(w, "|{}", "---|".repeat(6 + robots));
    for t in &r.tests {
        match &t.summary {
            None => {
                let _ = writeln!(w, "| {} | 0 |{}", t.spec.name, " – |".repeat(4 + robots));
            }
            Some(s) => {
                let collisions: Vec<f64> = t.seeds.iter().map(|x| x.collisions as f64).collect();
                let mut row = format!(
                    "| {} | {} | {} | {} | {} |",
                    t.spec.name,
                    s.n,
                    count(&crate::stats::estimate(&collisions)),
                    count(&s.wall_triggers),
                    count(&s.contacts)
                );
                for a in &s.self_id_accuracy {
                    let _ = write!(
                        row,
                        " {} |",
                        a.map(|a| format!("{:.2} %", a * 100.0))
                            .unwrap_or_else(|| "–".into())
                    );
                }
                let _ = writeln!(w, "{row} {} |", est(&s.ticks_per_sec, 0));
            }
        }
    }
    let _ = writeln!(w);

    // Wall time.
    let _ = writeln!(w, "## Wall time\n");
    if r.stages.is_empty() {
        let _ = writeln!(w, "No stage timings (`stages.json` missing or empty).\n");
    } else {
        let _ = writeln!(
            w,
            "Each stage's wall time, summed over seeds (stages of different seeds may have run in \
             parallel, so the elapsed time can be shorter than the sum).\n"
        );
        let _ = writeln!(w, "| Stage | Seeds | Wall time (sum) | Mean per seed |");
        let _ = writeln!(w, "|---|---|---|---|");
        for t in &r.stage_totals {
            let _ = writeln!(
                w,
                "| {} | {} | {} | {} |",
                t.stage,
                t.count,
                secs(t.wall_secs),
                secs(t.wall_secs / t.count.max(1) as f64)
            );
        }
        let _ = writeln!(w, "| **total** | | **{}** | |\n", secs(r.total_stage_secs));
        let _ = writeln!(w, "| Seed | Stage | Status | Wall time |");
        let _ = writeln!(w, "|---|---|---|---|");
        for s in &r.stages {
            let _ = writeln!(
                w,
                "| {} | {} | {} | {} |",
                s.seed,
                s.stage,
                s.status,
                secs(s.wall_secs)
            );
        }
        let _ = writeln!(w);
    }

    // Configuration.
    let _ = writeln!(w, "## Configuration and versions\n");
    if !cfg.versions.is_empty() {
        for (k, v) in &cfg.versions {
            let v = v
                .as_str()
                .map(str::to_string)
                .unwrap_or_else(|| v.to_string());
            let _ = writeln!(w, "- {k}: {v}");
        }
        let _ = writeln!(w);
    }
    // The plan as `paper.json` holds it (keys sorted, as a JSON object's), choices apart.
    let mut shown = serde_json::to_value(&r.config).unwrap_or_default();
    if let Some(obj) = shown.as_object_mut() {
        obj.remove("choices");
    }
    let _ = writeln!(
        w,
        "`paper.json` (the open choices are listed below):\n\n```json\n{}\n```\n",
        serde_json::to_string_pretty(&shown).unwrap_or_default()
    );
    let _ = writeln!(
        w,
        "Each run's resolved configuration is in its `config.toml` (`seed_<s>/<test>/config.toml`).\n"
    );

    // Open choices.
    let _ = writeln!(w, "## Choices the paper leaves open\n");
    if cfg.choices.is_empty() {
        let _ = writeln!(w, "None recorded in `paper.json`.\n");
    } else {
        let _ = writeln!(w, "| Choice | Value used |");
        let _ = writeln!(w, "|---|---|");
        for c in &cfg.choices {
            let _ = writeln!(
                w,
                "| {} | {} |",
                c.item.replace('|', "\\|"),
                c.value.replace('|', "\\|")
            );
        }
        let _ = writeln!(w);
    }

    // Missing and notes.
    let _ = writeln!(w, "## Missing or unfinished\n");
    if r.missing.is_empty() {
        let _ = writeln!(w, "Nothing: every run and stage is complete.\n");
    } else {
        for m in &r.missing {
            let _ = writeln!(w, "- {m}");
        }
        let _ = writeln!(w);
    }
    if !r.notes.is_empty() {
        let _ = writeln!(w, "## Notes\n");
        for n in &r.notes {
            let _ = writeln!(w, "- {n}");
        }
        let _ = writeln!(w);
    }

    // Appendix.
    let _ = writeln!(w, "## Appendix: each seed\n");
    for t in &r.tests {
        let _ = writeln!(w, "### {}\n", t.spec.name);
        if t.seeds.is_empty() {
            let _ = writeln!(w, "No completed run.\n");
        } else {
            let mut header = String::from("| Seed | Optimum segment |");
            for k in 0..robots {
                let _ = write!(header, " Avg R{} |", k + 1);
            }
            for k in 0..robots {
                let _ = write!(header, " Std R{} |", k + 1);
            }
            let _ = writeln!(
                w,
                "{header} Collisions (segment) | Total collisions (window) | Window | Reward source |"
            );
            let _ = writeln!(w, "|{}", "---|".repeat(6 + 2 * robots));
            for s in &t.seeds {
                let seg = match (s.segment, s.segment_start_tick, s.segment_end_tick) {
                    (Some(i), Some(a), Some(b)) => format!("{} (#{i})", segment_label(a, b)),
                    _ => "–".into(),
                };
                let mut row = format!("| {} | {seg} |", s.seed);
                for v in &s.reward_mean {
                    let _ = write!(row, " {} |", opt(*v, 3));
                }
                for v in &s.reward_std {
                    let _ = write!(row, " {} |", opt(*v, 3));
                }
                let _ = writeln!(
                    w,
                    "{row} {} | {} | {} | {} |",
                    s.segment_collisions
                        .map(|c| c.to_string())
                        .unwrap_or_else(|| "–".into()),
                    s.window_collisions
                        .map(|c| c.to_string())
                        .unwrap_or_else(|| "– (run ended before)".into()),
                    segment_label(s.window_start_tick, s.window_end_tick),
                    if s.agent_reward {
                        "agent"
                    } else {
                        "ground truth"
                    }
                );
            }
            let _ = writeln!(w);
        }
        for i in &t.incomplete {
            let _ = writeln!(w, "- not counted: {i}");
        }
        if !t.incomplete.is_empty() {
            let _ = writeln!(w);
        }
    }
    if !r.comparisons.is_empty() {
        let _ = writeln!(w, "### Per-seed relative change of the window collisions\n");
        let _ = writeln!(w, "| Test | Seed | Baseline | Test | Change |");
        let _ = writeln!(w, "|---|---|---|---|---|");
        for c in &r.comparisons {
            for (i, seed) in c.seeds.iter().enumerate() {
                let _ = writeln!(
                    w,
                    "| {} | {seed} | {:.0} | {:.0} | {} |",
                    c.test,
                    c.baseline_collisions[i],
                    c.test_collisions[i],
                    pct(c.relative_change[i])
                );
            }
        }
        let _ = writeln!(w);
    }
    md
}

/// What the pairing of the comparisons is, from the tests' draws (`TestPlan::draws`).
fn pairing_design(base: &str, comparisons: &[crate::analysis::Comparison]) -> String {
    let list = |common: bool| -> Vec<&str> {
        comparisons
            .iter()
            .filter(|c| c.common_draws == common)
            .map(|c| c.test.as_str())
            .collect()
    };
    let (paired, by_index) = (list(true), list(false));
    // "Test test4", "Tests test2 and test3", "Tests test2, test3 and test4".
    let names = |tests: &[&str]| -> String {
        match tests {
            [one] => format!("Test {one}"),
            [rest @ .., last] => format!("Tests {} and {last}", rest.join(", ")),
            [] => String::new(),
        }
    };
    let mut out = String::new();
    if !paired.is_empty() {
        out += &format!(
            "{} {} {base}'s draws: the runs of one seed have the same world seed, so the same \
             spawn poses and lidar noise stream and the same agent seeds (initial weights, \
             exploration and replay streams) — common random numbers, and the pairing removes \
             the variance they share.",
            names(&paired),
            if paired.len() == 1 { "has" } else { "have" },
        );
    }
    if !by_index.is_empty() {
        if !out.is_empty() {
            out.push(' ');
        }
        out += &format!(
            "{} {} draws of {} own (a replicate), so against {base} the pairing is by seed \
             index only and removes no variance.",
            names(&by_index),
            if by_index.len() == 1 { "has" } else { "have" },
            if by_index.len() == 1 { "its" } else { "their" },
        );
    }
    out
}

//! `report.md`: the report a researcher reads.

use std::fmt::Write;
use std::path::Path;

use crate::analysis::{
    segment_label, tick_label, Comparison, Report, TestReport, Verdict, ALPHA, ROLLING_TICKS,
};
use crate::stats::Estimate;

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

/// A signed mean ± CI half-width ("−12.3 ± 4.5").
fn signed_est(e: &Option<Estimate>, decimals: usize) -> String {
    match e {
        None => "–".into(),
        Some(e) => match e.ci95 {
            Some(ci) => format!("{:+.*} ± {:.*}", decimals, e.mean, decimals, ci),
            None => format!("{:+.*}", decimals, e.mean),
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
    let options = crate::options_text(&t.spec).unwrap_or_else(|| "–".into());
    (t.spec.anticipation.clone(), options)
}

fn verdict_text(c: &Comparison, paper: bool) -> String {
    let window = c.window();
    let (Some(t), Some(holm)) = (&window.paired, window.holm_t_p) else {
        return format!(
            "**cannot be tested** (n = {} paired seed{}; a test over seeds needs at least 2): \
             not established",
            window.seeds.len(),
            if window.seeds.len() == 1 { "" } else { "s" }
        );
    };
    let tests = format!(
        "paired t-test over {} seeds, p = {}, Holm-adjusted {}",
        t.n,
        p_value(t.p),
        p_value(holm)
    );
    let (word, paper_word) = match c.verdict {
        Verdict::Reduction => ("significant reduction", "reproduced"),
        Verdict::Increase => ("significant *increase*", "not reproduced"),
        Verdict::NoSignificantDifference => ("no significant difference", "not reproduced"),
        Verdict::CannotTest => ("cannot be tested", "not established"),
    };
    let compare = if holm < ALPHA { "<" } else { "≥" };
    if paper {
        format!("**{paper_word}**: {word} ({tests} {compare} {ALPHA})")
    } else {
        format!("**{word}** ({tests} {compare} {ALPHA})")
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

    let paper = cfg.name == "paper";
    if paper {
        let _ = writeln!(w, "# Arena: the paper's Table 1 and figures, reproduced\n");
        let _ = writeln!(
            w,
            "*Deep Reinforcement Learning with anticipatory reward in LSTM for Collision Avoidance \
             of Mobile Robots*, §III and Table 1, rerun in Arena's simulator.\n"
        );
    } else {
        let _ = writeln!(w, "# Arena study: {}\n", cfg.name);
        if !cfg.description.is_empty() {
            let _ = writeln!(w, "{}\n", cfg.description);
        }
    }
    if r.quick {
        let _ = writeln!(
            w,
            "> **QUICK RUN — NOT the paper's length.** {} ticks per test instead of the paper's \
             100 000 (and a shortened LSTM training): the numbers below show that the pipeline \
             works, not what the paper measured. Run the same command without `--quick` for \
             that.\n",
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
    let other_turns: Vec<String> = cfg
        .variants
        .iter()
        .filter(|v| v.turn_radps != crate::analysis::PAPER_TURN_RADPS)
        .map(|v| format!("{} (±{} rad/s)", v.name, v.turn_radps))
        .collect();
    if !other_turns.is_empty() {
        let _ = writeln!(
            w,
            "> **NOT the paper's actions:** {} turn at another rate than the paper's ±{} rad/s \
             (`turn_radps`), which changes what the robots can avoid.\n",
            other_turns.join(", "),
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
    let languages: std::collections::BTreeSet<&str> =
        cfg.variants.iter().map(|v| v.agents.as_str()).collect();
    let _ = writeln!(
        w,
        "- Agents: {}; {} robots",
        languages.into_iter().collect::<Vec<_>>().join(", "),
        robots
    );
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
         seeds). Rewards: {}; *Std dev* is the population standard deviation of the per-tick \
         reward within the segment, *Std roll.* that of its {ROLLING_TICKS}-tick rolling mean \
         (full windows inside the segment). The reward of a tick is 1, −0.2 or −1, so a per-tick \
         standard deviation at a mean of 0.9 is at least 0.33 (11/12 of the ticks at 1, the rest \
         at −0.2): the paper's 0.01–0.08 at means of 0.90–0.98 are only possible as the standard \
         deviation of a smoothed reward such as the rolling mean its Figure 5 plots. Each \
         seed's values are in the [appendix](#appendix-each-seed).\n",
        if agent {
            "as reported by the agents (computed on their noisy lidar)"
        } else {
            "the agents' where reported, else the server's ground truth"
        }
    );
    let mut header = String::from("| Variant | Anticipation | Options | | Segment |");
    for k in 0..robots {
        let _ = write!(header, " Avg reward R{} |", k + 1);
    }
    for k in 0..robots {
        let _ = write!(header, " Std dev R{} |", k + 1);
    }
    for k in 0..robots {
        let _ = write!(header, " Std roll. R{} |", k + 1);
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
    let _ = writeln!(w, "|{}", "---|".repeat(7 + 3 * robots));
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
                for e in &s.reward_rolling_std {
                    let _ = write!(row, " {} |", est(e, 3));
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
                    " – |".repeat(3 * robots + 2)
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
            let _ = write!(row, "{}", " |".repeat(robots));
            let _ = write!(
                row,
                " {:.0} | {:.0} |",
                p.segment_collisions, p.window_collisions
            );
            let _ = writeln!(w, "{row}");
        }
    }
    let _ = writeln!(w);

    // Variants against their baselines.
    if !r.comparisons.is_empty() {
        let _ = writeln!(w, "## Variants against their baselines\n");
        let _ = writeln!(
            w,
            "Each variant against its baseline, over the seeds where both runs completed: the \
             mean paired difference (variant − baseline) with its 95 % confidence interval \
             (Student's t), the two-sided paired t-test and the Wilcoxon signed-rank test \
             (zero differences dropped; exact null distribution without ties, else the normal \
             approximation), each p also **Holm-adjusted across the study's comparisons of the \
             same quantity that have a p-value** ({n} of the {all} for the window collisions; a \
             comparison without two paired seeds has none and does not count), and the smallest true mean difference a paired t-test at \
             α = {ALPHA} detects with {power:.0} % power with these seeds and this spread of the \
             differences (*MDE*, noncentral t; unadjusted α), and the paired seeds that would be \
             needed to detect a change of 20 % of the baseline at that power (*Seeds for 20 %*). \
             The verdict is on the window \
             collisions (the paper's measure) from the Holm-adjusted paired t-test at \
             α = {ALPHA}. {design}\n",
            n = r
                .comparisons
                .iter()
                .filter(|c| c.window().paired.is_some())
                .count(),
            all = r.comparisons.len(),
            power = crate::analysis::POWER * 100.0,
            design = pairing_design(&r.comparisons),
        );
        let _ = writeln!(
            w,
            "| Variant | vs | Quantity | Seeds | Baseline | Variant | Difference (95 % CI) | Change | t-test p | Holm | Wilcoxon p | Holm | MDE (80 %) | Seeds for 20 % |"
        );
        let _ = writeln!(
            w,
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
        );
        for c in &r.comparisons {
            for (i, m) in c.metrics.iter().enumerate() {
                let decimals = if m.metric == "mean_reward" { 4 } else { 1 };
                let _ = writeln!(
                    w,
                    "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                    if i == 0 {
                        format!("**{}**", c.test)
                    } else {
                        String::new()
                    },
                    if i == 0 {
                        c.baseline.clone()
                    } else {
                        String::new()
                    },
                    m.label,
                    m.seeds.len(),
                    opt(m.baseline_mean, decimals),
                    opt(m.variant_mean, decimals),
                    signed_est(&m.difference, decimals),
                    pct(m.relative_change),
                    m.paired
                        .as_ref()
                        .map(|t| if t.t.is_infinite() {
                            "0 (every difference equal)".to_string()
                        } else {
                            p_value(t.p)
                        })
                        .unwrap_or_else(|| "–".into()),
                    m.holm_t_p.map(p_value).unwrap_or_else(|| "–".into()),
                    m.wilcoxon
                        .as_ref()
                        .map(|t| p_value(t.p_two_sided))
                        .unwrap_or_else(|| "–".into()),
                    m.holm_wilcoxon_p.map(p_value).unwrap_or_else(|| "–".into()),
                    opt(m.mde80, decimals),
                    m.seeds_for_20pct
                        .map(|n| n.to_string())
                        .unwrap_or_else(|| "> 1000 or –".into()),
                );
            }
        }
        let _ = writeln!(w);
        for c in &r.comparisons {
            let spec = r.tests.iter().find(|t| t.spec.name == c.test);
            let what = spec.map(|t| crate::describe(&t.spec)).unwrap_or_default();
            let window = c.window();
            let paper_part = match c.paper_relative_change {
                Some(p) => format!("; the paper: {}", pct(Some(p))),
                None => String::new(),
            };
            let _ = writeln!(
                w,
                "- **{}** ({what}): {} window collisions on average against {} for {} ({} by \
                 the ratio of means{paper_part}; smallest effect detectable at 80 % power: {}) \
                 — {}.",
                c.test,
                opt(window.variant_mean, 1),
                opt(window.baseline_mean, 1),
                c.baseline,
                pct(window.relative_change),
                match (window.mde80, window.baseline_mean) {
                    (Some(m), Some(b)) if b > 0.0 =>
                        format!("{m:.1}, {:.0} % of the baseline", 100.0 * m / b),
                    (Some(m), _) => format!("{m:.1}"),
                    _ => "–".into(),
                },
                verdict_text(c, paper && c.paper_relative_change.is_some())
            );
        }
        let _ = writeln!(w);
    }

    // Cr.
    let with_cr: Vec<&TestReport> = r
        .tests
        .iter()
        .filter(|t| t.summary.as_ref().is_some_and(|s| s.cr_reports > 0))
        .collect();
    if !with_cr.is_empty() {
        let _ = writeln!(w, "## How often each Cr value occurred\n");
        let _ = writeln!(
            w,
            "Share of the Cr values the agents reported (telemetry `cr`: the Cr computed at that \
             tick, whichever transition it is credited to), over every seed, robot and tick of \
             each variant.\n"
        );
        let _ = writeln!(w, "| Variant | Reports | Cr values (share) |");
        let _ = writeln!(w, "|---|---|---|");
        for t in with_cr {
            let s = t.summary.as_ref().expect("filtered on it");
            let shares = s
                .cr_shares
                .iter()
                .map(|(v, share)| format!("{v:+} ({:.1} %)", share * 100.0))
                .collect::<Vec<_>>()
                .join(", ");
            let _ = writeln!(w, "| {} | {} | {shares} |", t.spec.name, s.cr_reports);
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
            "| LSTMs | Seed | Robot | Epochs | Final train loss | Final val loss | Final val RMSE (m) | Test RMSE (m) | Constant-velocity RMSE (m) | Samples |"
        );
        let _ = writeln!(w, "|---|---|---|---|---|---|---|---|---|---|");
        for l in &r.lstm {
            let res = l.result.as_ref();
            let _ = writeln!(
                w,
                "| `{}` | {} | R{} | {} | {} | {} | {} | {} | {} | {} |",
                l.group,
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
    let mut header = String::from(
        "| Variant | Runs | Collisions | Wall triggers | All reflex triggers | Mean reward | Contacts |",
    );
    for k in 0..robots {
        let _ = write!(header, " Self-id R{} |", k + 1);
    }
    let _ = writeln!(w, "{header} Ticks/s |");
    let _ = writeln!(w, "|{}", "---|".repeat(8 + robots));
    for t in &r.tests {
        match &t.summary {
            None => {
                let _ = writeln!(w, "| {} | 0 |{}", t.spec.name, " – |".repeat(6 + robots));
            }
            Some(s) => {
                let of = |f: fn(&crate::analysis::SeedResult) -> Option<f64>| {
                    crate::stats::estimate(&t.seeds.iter().filter_map(f).collect::<Vec<_>>())
                };
                let mut row = format!(
                    "| {} | {} | {} | {} | {} | {} | {} |",
                    t.spec.name,
                    s.n,
                    count(&of(|x| Some(x.collisions as f64))),
                    count(&s.wall_triggers),
                    count(&of(|x| Some(x.reflex_triggers as f64))),
                    est(&of(|x| x.mean_reward), 4),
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
    // The plan as `study.json` holds it (keys sorted, as a JSON object's), choices and the
    // study file apart.
    let mut shown = serde_json::to_value(&r.config).unwrap_or_default();
    if let Some(obj) = shown.as_object_mut() {
        obj.remove("choices");
        obj.remove("study_file");
    }
    let _ = writeln!(
        w,
        "The study file:\n\n```toml\n{}\n```\n",
        r.config.study_file.trim_end()
    );
    let _ = writeln!(
        w,
        "`study.json` (the open choices are listed below):\n\n```json\n{}\n```\n",
        serde_json::to_string_pretty(&shown).unwrap_or_default()
    );
    let _ = writeln!(
        w,
        "Each run's resolved configuration is in its `config.toml` (`seed_<s>/<variant>/config.toml`).\n"
    );

    // Open choices.
    let _ = writeln!(w, "## Choices the paper leaves open\n");
    if cfg.choices.is_empty() {
        let _ = writeln!(w, "None recorded in `study.json`.\n");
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
        let _ = writeln!(w, "| Variant | Seed | Baseline | Variant | Change |");
        let _ = writeln!(w, "|---|---|---|---|---|");
        for c in &r.comparisons {
            let window = c.window();
            for (i, seed) in window.seeds.iter().enumerate() {
                let _ = writeln!(
                    w,
                    "| {} | {seed} | {:.0} | {:.0} | {} |",
                    c.test,
                    window.baseline_values[i],
                    window.variant_values[i],
                    pct(c.relative_change[i])
                );
            }
        }
        let _ = writeln!(w);
    }
    md
}

/// What the pairing of the comparisons is, from the variants' draws (`VariantPlan::draws`).
fn pairing_design(comparisons: &[crate::analysis::Comparison]) -> String {
    let list = |common: bool| -> Vec<String> {
        comparisons
            .iter()
            .filter(|c| c.common_draws == common)
            .map(|c| format!("{} (vs {})", c.test, c.baseline))
            .collect()
    };
    let (paired, by_index) = (list(true), list(false));
    let names = |tests: &[String]| -> String {
        match tests {
            [one] => one.clone(),
            [rest @ .., last] => format!("{} and {last}", rest.join(", ")),
            [] => String::new(),
        }
    };
    let mut out = String::new();
    if !paired.is_empty() {
        out += &format!(
            "{} {} baseline's draws: the runs of one seed have the same world seed, so \
             the same spawn poses and lidar noise stream and the same agent seeds (initial \
             weights, exploration and replay streams) — common random numbers, and the pairing \
             removes the variance they share.",
            names(&paired),
            if paired.len() == 1 {
                "has its"
            } else {
                "have their"
            },
        );
    }
    if !by_index.is_empty() {
        if !out.is_empty() {
            out.push(' ');
        }
        out += &format!(
            "{} {} draws of {} own (a replicate), so against the baseline the pairing is by seed \
             index only and removes no variance.",
            names(&by_index),
            if by_index.len() == 1 { "has" } else { "have" },
            if by_index.len() == 1 { "its" } else { "their" },
        );
    }
    out
}

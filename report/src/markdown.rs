//! `report.md`: the report a researcher reads.

use std::fmt::Write;
use std::path::Path;

use crate::analysis::{
    segment_label, tick_label, Comparison, Family, MetricComparison, Report, Span, TestReport,
    Verdict, ALPHA, ROLLING_TICKS,
};
use crate::stats::{Estimate, SignFlipMethod};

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

/// "p = 0.0136" or "p < 0.0001".
fn p_is(p: f64) -> String {
    if p < 1e-4 {
        "p < 0.0001".into()
    } else {
        format!("p = {p:.4}")
    }
}

/// An integer with a space between groups of three digits ("100 000").
fn grouped(n: u64) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(' ');
        }
        out.push(c);
    }
    out
}

fn describe_test(t: &TestReport) -> (String, String) {
    let options = crate::options_text(&t.spec).unwrap_or_else(|| "–".into());
    if t.spec.policy != "dqn" {
        return (format!("– (scripted policy {})", t.spec.policy), options);
    }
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
        "paired t-test over {} seeds, {}, Holm-adjusted{} {}",
        t.n,
        p_is(t.p),
        match c.family {
            Family::Primary => " among the primaries",
            Family::Secondary => " among the secondaries",
            Family::All => "",
            Family::Contrast => " among the contrasts",
        },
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
         seed's values are in the [appendix](#appendix-each-seed). Which ticks each column \
         counts: *(opt. seg.)* the run's optimum segment; *(window …)* the late-run collision \
         window, tick {} to the end of the run. Scripted policies report no reward: their \
         rewards are the server's ground truth.\n",
        if agent {
            "as reported by the agents (computed on their noisy lidar)"
        } else {
            "the agents' where reported, else the server's ground truth"
        },
        cfg.window_start_tick
    );
    let mut header = String::from("| Variant | Anticipation | Options | | Optimum segment |");
    for k in 0..robots {
        let _ = write!(header, " Avg reward R{} (opt. seg.) |", k + 1);
    }
    for k in 0..robots {
        let _ = write!(header, " Std dev R{} (opt. seg.) |", k + 1);
    }
    for k in 0..robots {
        let _ = write!(header, " Std roll. R{} (opt. seg.) |", k + 1);
    }
    let sum_label = (1..=robots)
        .map(|k| format!("R{k}"))
        .collect::<Vec<_>>()
        .join("+");
    let _ = write!(
        header,
        " Collisions {sum_label} (opt. seg.) | Total collisions (window {window_label}) |"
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
        let _ = writeln!(w, "### Design of the comparisons\n");
        for paragraph in design_text(r, &window_label) {
            let _ = writeln!(w, "{paragraph}\n");
        }
        let _ = writeln!(
            w,
            "Each variant against its baseline, over the seeds where both runs completed: the \
             mean paired difference (variant − baseline) with its 95 % confidence interval \
             (Student's t); the two-sided paired t-test, the exact sign-flip test and the \
             Wilcoxon signed-rank test (zero differences dropped; exact null distribution \
             without ties, else the normal approximation), each p also **Holm-adjusted within \
             its family, per quantity, over the comparisons that have a p-value** ({n} of the \
             {all} for the window collisions; a comparison without two paired seeds has none and \
             does not count); Welch's unpaired t-test (unadjusted); and the smallest true mean \
             difference a paired t-test at α = {ALPHA} detects with {power:.0} % power with \
             these seeds and this spread of the differences (*MDE*, noncentral t; unadjusted α), \
             and the paired seeds that would be needed to detect a change of 20 % of the \
             baseline at that power (*Seeds for 20 %*). *Counts*: the ticks of each run the \
             quantity counts — *window*: the late-run collision window, tick {start} to the end \
             of the run ({window_label}); *whole run*: every tick. *r*: the correlation of a \
             seed's baseline and variant values; *Pairing removed*: \
             1 − Var(difference) / (Var(baseline) + Var(variant)), the share of the variance \
             the pairing removed against an unpaired comparison (negative: it added some).\n",
            n = r
                .comparisons
                .iter()
                .filter(|c| c.window().paired.is_some())
                .count(),
            all = r.comparisons.len(),
            power = crate::analysis::POWER * 100.0,
            start = cfg.window_start_tick,
        );
        let _ = writeln!(w, "#### Differences\n");
        let _ = writeln!(
            w,
            "| Variant | vs | Family | Quantity | Counts | Seeds | Baseline | Variant | Difference (95 % CI) | Change (95 % CI, Fieller) | r | Pairing removed |"
        );
        let _ = writeln!(w, "|---|---|---|---|---|---|---|---|---|---|---|---|");
        for c in &r.comparisons {
            for (i, m) in c.metrics.iter().enumerate() {
                let decimals = if m.metric == "mean_reward" { 4 } else { 1 };
                let first = |s: String| if i == 0 { s } else { String::new() };
                let _ = writeln!(
                    w,
                    "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                    first(format!("**{}**", c.label())),
                    first(c.baseline.clone()),
                    first(family_label(c).into()),
                    m.label,
                    span_label(m.span, &window_label),
                    m.seeds.len(),
                    opt(m.baseline_mean, decimals),
                    opt(m.variant_mean, decimals),
                    signed_est(&m.difference, decimals),
                    change_with_ci(m),
                    opt_signed(m.correlation, 2),
                    m.variance_removed
                        .map(|v| format!("{:.0} %", v * 100.0))
                        .unwrap_or_else(|| "–".into()),
                );
            }
        }
        let _ = writeln!(w);
        let _ = writeln!(w, "#### Tests\n");
        let _ = writeln!(
            w,
            "Two-sided p-values; *Holm*: adjusted within the comparison's family (the family \
             column above). The paired t-test is the primary analysis; the sign-flip test is \
             exact; Welch's test ignores the pairing.\n"
        );
        let _ = writeln!(
            w,
            "| Variant | Quantity | Counts | Paired t p | Holm | Sign-flip p (exact) | Holm | Wilcoxon p | Holm | Welch p (unpaired) | MDE (80 %) | Seeds for 20 % |"
        );
        let _ = writeln!(w, "|---|---|---|---|---|---|---|---|---|---|---|---|");
        for c in &r.comparisons {
            for (i, m) in c.metrics.iter().enumerate() {
                let decimals = if m.metric == "mean_reward" { 4 } else { 1 };
                let _ = writeln!(
                    w,
                    "| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
                    if i == 0 {
                        format!("**{}**", c.label())
                    } else {
                        String::new()
                    },
                    m.label,
                    span_label(m.span, &window_label),
                    m.paired
                        .as_ref()
                        .map(|t| if t.t.is_infinite() {
                            "0 (every difference equal)".to_string()
                        } else {
                            p_value(t.p)
                        })
                        .unwrap_or_else(|| "–".into()),
                    m.holm_t_p.map(p_value).unwrap_or_else(|| "–".into()),
                    m.sign_flip
                        .as_ref()
                        .map(|s| match s.method {
                            SignFlipMethod::Exact => p_value(s.p_two_sided),
                            SignFlipMethod::MonteCarlo => {
                                format!("{} (Monte Carlo)", p_value(s.p_two_sided))
                            }
                        })
                        .unwrap_or_else(|| "–".into()),
                    m.holm_sign_flip_p
                        .map(p_value)
                        .unwrap_or_else(|| "–".into()),
                    m.wilcoxon
                        .as_ref()
                        .map(|t| p_value(t.p_two_sided))
                        .unwrap_or_else(|| "–".into()),
                    m.holm_wilcoxon_p.map(p_value).unwrap_or_else(|| "–".into()),
                    m.welch
                        .as_ref()
                        .map(|t| p_value(t.p))
                        .unwrap_or_else(|| "–".into()),
                    opt(m.mde80, decimals),
                    m.seeds_for_20pct
                        .map(|n| n.to_string())
                        .unwrap_or_else(|| "> 1000 or –".into()),
                );
            }
        }
        let _ = writeln!(w);
        let _ = writeln!(w, "#### Verdicts on the window collisions\n");
        for c in &r.comparisons {
            let spec = r.tests.iter().find(|t| t.spec.name == c.test);
            let what = spec.map(|t| crate::describe(&t.spec)).unwrap_or_default();
            let window = c.window();
            let paper_part = match c.paper_relative_change {
                Some(p) => format!("; the paper: {}", pct(Some(p))),
                None => String::new(),
            };
            let lstm_part = spec
                .and_then(|t| t.lstm_check.as_ref())
                .filter(|l| !l.not_better.is_empty())
                .map(|l| {
                    format!(
                        " Its LSTMs: {} of {} no better than constant velocity (see \
                         [LSTM predictors](#lstm-predictors)).",
                        l.not_better.len(),
                        l.checked
                    )
                })
                .unwrap_or_default();
            let aa_part = if c.aa_check {
                " **A/A check** (the baseline's configuration with other draws): this \
                 difference is chance alone, and a significant verdict here is a false positive."
                    .to_string()
            } else {
                String::new()
            };
            let _ = writeln!(
                w,
                "- **{}** ({what}; {}): {} window collisions on average against {} for {} ({} \
                 by the ratio of means, 95 % CI {}{paper_part}; smallest effect detectable at \
                 80 % power: {}) — {}; {}. Pairing: {}.{aa_part}{lstm_part}",
                c.label(),
                family_words(c),
                opt(window.variant_mean, 1),
                opt(window.baseline_mean, 1),
                c.baseline,
                pct(window.relative_change),
                change_ci(window),
                match (window.mde80, window.baseline_mean) {
                    (Some(m), Some(b)) if b > 0.0 =>
                        format!("{m:.1}, {:.0} % of the baseline", 100.0 * m / b),
                    (Some(m), _) => format!("{m:.1}"),
                    _ => "–".into(),
                },
                verdict_text(c, paper && c.paper_relative_change.is_some()),
                exact_verdict_text(c),
                pairing_words(c),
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
             each variant (whole runs). Variants without anticipation, scripted policies \
             included, report no Cr and are not listed.\n"
        );
        let _ = writeln!(
            w,
            "| Variant | Reports (whole run) | Cr values (share of the reports, whole run) |"
        );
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
            "| LSTMs | Seed | Robot | Epochs | Final train loss | Final val loss | Final val RMSE (m) | Test RMSE (m) | Constant-velocity RMSE (m) | Samples | Better than constant velocity |"
        );
        let _ = writeln!(w, "|---|---|---|---|---|---|---|---|---|---|---|");
        for l in &r.lstm {
            let res = l.result.as_ref();
            let _ = writeln!(
                w,
                "| `{}` | {} | R{} | {} | {} | {} | {} | {} | {} | {} | {} |",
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
                match l.not_better_than_constant_velocity {
                    Some(true) => "**no**",
                    Some(false) => "yes",
                    None => "–",
                },
            );
        }
        let _ = writeln!(w, "\nThe paper reports a final test RMSE around 0.03.\n");
        lstm_flags(w, r);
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
        "| Variant | Runs | Collisions (whole run) | Wall triggers (whole run) | All reflex triggers (whole run) | Mean reward (whole run) | Contacts (whole run) |",
    );
    for k in 0..robots {
        let _ = write!(header, " Self-id R{} (whole run) |", k + 1);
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
                let _ = write!(header, " Avg R{} (opt. seg.) |", k + 1);
            }
            for k in 0..robots {
                let _ = write!(header, " Std R{} (opt. seg.) |", k + 1);
            }
            let _ = writeln!(
                w,
                "{header} Collisions (opt. segment) | Total collisions (window) | Window | Reward source |"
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
        let _ = writeln!(
            w,
            "Robot-caused collisions in the window ({window_label}) of each seed's two runs; \
             *Change*: (variant − baseline) / |baseline|.\n"
        );
        let _ = writeln!(
            w,
            "| Variant | Seed | Baseline (window) | Variant (window) | Change |"
        );
        let _ = writeln!(w, "|---|---|---|---|---|");
        for c in &r.comparisons {
            let window = c.window();
            for (i, seed) in window.seeds.iter().enumerate() {
                let _ = writeln!(
                    w,
                    "| {} | {seed} | {:.0} | {:.0} | {} |",
                    c.label(),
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

/// "+0.02" or "–".
fn opt_signed(v: Option<f64>, decimals: usize) -> String {
    v.map(|x| format!("{x:+.decimals$}"))
        .unwrap_or_else(|| "–".into())
}

/// Which ticks a quantity counts, as the tables say it.
fn span_label(span: Span, window_label: &str) -> String {
    match span {
        Span::Window => format!("window {window_label}"),
        Span::OptimumSegment => "optimum segment".into(),
        Span::WholeRun => "whole run".into(),
    }
}

fn family_label(c: &Comparison) -> &'static str {
    match c.family {
        Family::Primary => "primary",
        Family::Secondary => "secondary",
        Family::All => "all (none declared)",
        Family::Contrast => "contrast",
    }
}

fn family_words(c: &Comparison) -> &'static str {
    match c.family {
        Family::Primary => "primary comparison",
        Family::Secondary => "secondary comparison, Holm within the secondaries",
        Family::All => "Holm over all comparisons",
        Family::Contrast => "contrast between two primaries, Holm within the contrasts",
    }
}

/// The change's Fieller interval, "[−28.0 %, −10.3 %]", or why there is none.
fn change_ci(m: &MetricComparison) -> String {
    match (&m.relative_change_ci95, m.relative_change) {
        (Some(i), _) => format!("[{:+.1} %, {:+.1} %]", i.lo * 100.0, i.hi * 100.0),
        (None, Some(_)) if m.seeds.len() >= 2 => {
            "unbounded (the baseline mean is not distinguishable from 0)".into()
        }
        _ => "–".into(),
    }
}

/// "−19.6 % [−28.0 %, −10.3 %]".
fn change_with_ci(m: &MetricComparison) -> String {
    match (&m.relative_change_ci95, m.relative_change) {
        (_, None) => "–".into(),
        (Some(_), Some(_)) => format!("{} {}", pct(m.relative_change), change_ci(m)),
        (None, Some(_)) if m.seeds.len() >= 2 => format!("{} (unbounded)", pct(m.relative_change)),
        (None, Some(_)) => pct(m.relative_change),
    }
}

/// The verdict of the exact sign-flip test on the window collisions.
fn exact_verdict_text(c: &Comparison) -> String {
    let window = c.window();
    let (Some(s), Some(holm)) = (&window.sign_flip, window.holm_sign_flip_p) else {
        return "no exact test (fewer than 2 paired seeds)".into();
    };
    let smallest = if (s.p_two_sided - s.min_p).abs() < 1e-12 {
        format!(" (the smallest possible with {} pairs)", s.n)
    } else {
        String::new()
    };
    let compare = if holm < ALPHA { "<" } else { "≥" };
    let word = match c.verdict_exact {
        Verdict::Reduction => "a significant reduction by the exact test too",
        Verdict::Increase => "a significant *increase* by the exact test too",
        _ if c.verdict == Verdict::Reduction || c.verdict == Verdict::Increase => {
            "**not significant without assuming normal differences**"
        }
        _ => "not significant either",
    };
    format!(
        "exact sign-flip test: {}{smallest}, Holm-adjusted {} {compare} {ALPHA}: {word}",
        p_is(s.p_two_sided),
        p_value(holm)
    )
}

/// What the pairing achieved on the window collisions, in words.
fn pairing_words(c: &Comparison) -> String {
    let window = c.window();
    let design = if c.common_draws {
        "paired by common random numbers"
    } else {
        "paired by seed index only (its own draws)"
    };
    match (window.correlation, window.variance_removed) {
        (Some(r), Some(v)) => format!("{design}, r = {r:+.2}: {}", removed_words(v)),
        (None, Some(v)) => format!(
            "{design}, no correlation with {} pairs: {}",
            window.seeds.len(),
            removed_words(v)
        ),
        _ => format!(
            "{design}; what it removed is not measurable (fewer than 2 pairs, or no spread)"
        ),
    }
}

fn removed_words(v: f64) -> String {
    let p = v * 100.0;
    if v < 0.0 {
        format!(
            "the pairing added variance ({:.0} % more than unpaired)",
            -p
        )
    } else if v < 0.1 {
        format!("the pairing removed almost no variance ({p:.0} %)")
    } else if v < 0.5 {
        format!("the pairing removed {p:.0} % of the variance")
    } else {
        format!("the pairing removed most of the variance ({p:.0} %)")
    }
}

/// "a, b and c".
fn join_names(names: &[String]) -> String {
    match names {
        [] => String::new(),
        [one] => one.clone(),
        [rest @ .., last] => format!("{} and {last}", rest.join(", ")),
    }
}

/// The paragraphs saying what the comparisons' design is and what it achieved: the unit of
/// analysis and the pairs, the families and their correction, the primary analysis, what is
/// exact and whether an exact test can pass the correction, the change's interval, Welch's
/// test, the scripted rows and the A/A checks.
fn design_text(r: &Report, window_label: &str) -> Vec<String> {
    let d = &r.design;
    let mut out = Vec::new();
    let mut pairs: Vec<usize> = r
        .comparisons
        .iter()
        .map(|c| c.window().seeds.len())
        .collect();
    pairs.sort_unstable();
    pairs.dedup();
    let pairs_text = match pairs.as_slice() {
        [one] => format!("{one}"),
        many => join_names(&many.iter().map(|n| n.to_string()).collect::<Vec<_>>()),
    };
    let correlations: Vec<f64> = r
        .comparisons
        .iter()
        .filter(|c| c.common_draws)
        .filter_map(|c| c.window().correlation)
        .collect();
    let range = correlations
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(*x), b.max(*x))
        });
    let achieved = match d.mean_window_variance_removed {
        Some(v) => format!(
            " What it achieved, measured on the window collisions over those comparisons \
             ({pairs_text} seeds each): {} {} on average — {}.",
            match d.mean_window_correlation {
                Some(m) => format!(
                    "the correlation between a seed's baseline and variant values is \
                     r = {m:+.2} on average (from {:+.2} to {:+.2}; column *r*), so",
                    range.0, range.1
                ),
                None => "too few pairs for a correlation (it needs 3), but".to_string(),
            },
            removed_words(v),
            if v < 0.1 {
                "the pairing is a design, not a gain in precision: these comparisons are about \
                 as precise as unpaired ones (compare the Welch p beside the paired p)"
            } else {
                "the paired analysis is more precise than an unpaired one would be"
            }
        ),
        _ => String::new(),
    };
    out.push(format!(
        "**What is compared, and what is paired.** The unit of analysis is the seed: each run \
         gives one number per quantity (a count over the run's window or whole run, or a mean \
         reward), and a variant is compared with its baseline over the seeds where both runs \
         completed ({pairs_text} paired seeds); robots and ticks are not independent \
         observations and are not counted as such. {}{achieved}",
        pairing_design(&r.comparisons)
    ));
    let families: Vec<String> = d
        .families
        .iter()
        .map(|f| {
            let who = join_names(&f.comparisons);
            match f.family {
                Family::Primary => format!(
                    "the **primary** family — the comparisons marked `primary = true` in the \
                     study file: {who} ({} with a test)",
                    f.tested
                ),
                Family::Secondary => format!(
                    "the **secondary** family — every other comparison: {who} ({} with a \
                     test), Holm-adjusted among themselves only, so exploratory: they are not \
                     corrected for the primaries nor the primaries for them",
                    f.tested
                ),
                Family::All => format!(
                    "**one family of all {} comparisons** ({} with a test): no variant is \
                     marked primary (`primary = true` in the study file), so the correction \
                     is the same as before primaries existed",
                    f.comparisons.len(),
                    f.tested
                ),
                Family::Contrast => format!(
                    "the **contrasts** — each pair of primaries of one baseline against each \
                     other, the later in the study file minus the earlier, paired by seed: \
                     {who} ({} with a test), Holm-adjusted among themselves only, so \
                     exploratory like the secondaries; they say whether one primary differs \
                     from another, which two comparisons with the baseline cannot",
                    f.tested
                ),
            }
        })
        .collect();
    out.push(format!(
        "**Primary analysis and correction.** The verdicts come from the two-sided paired \
         t-test of the per-seed differences (variant − baseline) of the window collisions \
         ({window_label}), at α = {ALPHA} after Holm's step-down correction, which controls the \
         family-wise error rate at {ALPHA} within a family; the correction is applied per \
         quantity within {}. The t-test assumes normally distributed differences, which \
         {} values per comparison cannot show.",
        join_names(&families),
        pairs_text
    ));
    let exact: Vec<String> = d
        .families
        .iter()
        .filter_map(|f| {
            let (p, holm, can) = (
                f.smallest_exact_p?,
                f.smallest_holm_exact_p?,
                f.exact_can_reject?,
            );
            let most = f.max_pairs?;
            Some(format!(
                "in the {} family (m = {}, at most {most} pairs) the smallest exact p is {}, \
                 × {} = {}: {}",
                match f.family {
                    Family::Primary => "primary",
                    Family::Secondary => "secondary",
                    Family::All => "one",
                    Family::Contrast => "contrast",
                },
                f.tested,
                small_p(p),
                f.tested,
                p_value(holm),
                if can {
                    "an exact test can pass the correction"
                } else {
                    "**no exact test can pass the correction, whatever the data: a significant \
                     verdict there rests on the t-test's normality**"
                }
            ))
        })
        .collect();
    out.push(format!(
        "**What is exact.** Beside the t-test, the sign-flip permutation test of the same \
         differences: if the variant changes nothing, a seed's two runs are exchangeable and \
         each difference is as likely to have either sign, so p is the share of the 2ⁿ sign \
         assignments whose mean difference is at least as far from 0 as the observed one — \
         every assignment enumerated up to n = {} pairs (exact), else {} seeded Monte Carlo \
         draws. It assumes no distribution. The Wilcoxon signed-rank test (ranks of the \
         differences) is exact only without ties. With n pairs no exact test can give less \
         than 2/2ⁿ, and Holm multiplies the smallest p of a family by its size m: {}.",
        crate::stats::SIGN_FLIP_EXACT_MAX_N,
        grouped(crate::stats::SIGN_FLIP_DRAWS),
        if exact.is_empty() {
            "no family has a test".to_string()
        } else {
            exact.join("; ")
        }
    ));
    out.push(format!(
        "**Changes and their intervals.** *Change* is (mean variant − mean baseline) / |mean \
         baseline|: it has the sign of the difference, whatever the sign of the baseline (a \
         negative mean reward included). Its 95 % interval is Fieller's for the ratio of the \
         paired means (using their covariance over the seeds): exact for normal pairs, and it \
         excludes 0 exactly when the paired t interval of the difference does; unbounded when \
         the baseline mean is not distinguishable from 0. A paired percentile bootstrap \
         interval ({} resamples, seed {:#x}) is in `report.json` \
         (`relative_change_bootstrap`) for reference; with few seeds it is too narrow. \
         **Welch's unpaired t-test** (column *Welch p*, unadjusted) is what the comparison \
         gives if the pairing is ignored; the paired t-test remains the primary analysis.",
        grouped(crate::stats::BOOTSTRAP_RESAMPLES as u64),
        crate::stats::BOOTSTRAP_SEED
    ));
    let scripted: Vec<String> = r
        .comparisons
        .iter()
        .filter(|c| c.scripted)
        .map(|c| {
            let policy = r
                .tests
                .iter()
                .find(|t| t.spec.name == c.test)
                .map(|t| t.spec.policy.clone())
                .unwrap_or_default();
            format!("{} ({policy})", c.test)
        })
        .collect();
    if !scripted.is_empty() {
        out.push(format!(
            "**Scripted policies.** {} {} no learning agent: compared with {} baseline like any \
             variant, without LSTM and without Cr; {} no reward telemetry, so {} mean reward \
             is –.",
            join_names(&scripted),
            if scripted.len() == 1 { "runs" } else { "run" },
            if scripted.len() == 1 { "its" } else { "their" },
            if scripted.len() == 1 {
                "it reports"
            } else {
                "they report"
            },
            if scripted.len() == 1 { "its" } else { "their" },
        ));
    }
    let aa: Vec<&Comparison> = r.comparisons.iter().filter(|c| c.aa_check).collect();
    if !aa.is_empty() {
        let draws = |name: &str| {
            r.tests
                .iter()
                .find(|t| t.spec.name == name)
                .map(|t| t.spec.draws.to_string())
                .unwrap_or_else(|| "?".into())
        };
        let items: Vec<String> = aa
            .iter()
            .map(|c| {
                let window = c.window();
                format!(
                    "{} (draws {} against {}'s {}: difference {} window collisions, paired t \
                     {}, sign-flip {}, {})",
                    c.test,
                    draws(&c.test),
                    c.baseline,
                    draws(&c.baseline),
                    signed_est(&window.difference, 1),
                    window
                        .paired
                        .as_ref()
                        .map(|t| p_is(t.p))
                        .unwrap_or_else(|| "–".into()),
                    window
                        .sign_flip
                        .as_ref()
                        .map(|s| p_is(s.p_two_sided))
                        .unwrap_or_else(|| "–".into()),
                    match window.paired.as_ref().map(|t| t.p < ALPHA) {
                        Some(true) => "**a false positive at α = 0.05 before correction**",
                        Some(false) => "no false positive",
                        None => "not testable",
                    }
                )
            })
            .collect();
        out.push(format!(
            "**A/A check: the false-positive rate.** {}: the baseline's own configuration \
             (policy, options, world) with draws of its own, so only the random numbers differ. \
             Its difference is what chance alone gives, and its test checks the false-positive \
             rate: a calibrated test at α = {ALPHA} finds a difference in {:.0} % of such checks \
             (one check is one draw of that event, so a single one can reveal a badly \
             miscalibrated test, not measure its rate). Its r is what the pairing gives without \
             common random numbers.",
            items.join("; "),
            ALPHA * 100.0
        ));
    }
    out
}

/// A small p-value with its fraction when it is 2/2ⁿ ("2/256 = 0.0078").
fn small_p(p: f64) -> String {
    let inv = 2.0 / p;
    if p < 1.0 && (inv - inv.round()).abs() < 1e-9 && (inv.round() as u64).is_power_of_two() {
        format!("2/{} = {}", inv.round() as u64, p_value(p))
    } else {
        p_value(p)
    }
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
             weights, exploration and replay streams) — common random numbers, so the pairing \
             can remove whatever variance the two runs of a seed share.",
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
             index only and, by design, removes no variance.",
            names(&by_index),
            if by_index.len() == 1 { "has" } else { "have" },
            if by_index.len() == 1 { "its" } else { "their" },
        );
    }
    out
}

/// Per variant with LSTM anticipation, how many of its LSTMs are no better than constant
/// velocity, and which.
fn lstm_flags(w: &mut String, r: &Report) {
    let checks: Vec<(&str, &crate::analysis::LstmCheck)> = r
        .tests
        .iter()
        .filter_map(|t| Some((t.spec.name.as_str(), t.lstm_check.as_ref()?)))
        .collect();
    if checks.is_empty() {
        return;
    }
    let _ = writeln!(
        w,
        "**LSTMs no better than constant velocity.** An LSTM whose test RMSE is not below the \
         constant-velocity predictor's on the same test rows (`test_rmse_m ≥ baseline_rmse_m` \
         in its `robot_<k>.json`) predicts nothing a constant velocity would not, so its Cr is \
         no anticipation. Per variant, over its seeds and robots:\n"
    );
    for (name, c) in checks {
        let which: Vec<String> = c
            .not_better
            .iter()
            .map(|f| {
                format!(
                    "seed {} R{} ({:.4} m against {:.4} m)",
                    f.seed,
                    f.robot + 1,
                    f.test_rmse_m,
                    f.baseline_rmse_m
                )
            })
            .collect();
        let _ = writeln!(
            w,
            "- {name} (`{}`): {} of {} no better than constant velocity{}",
            c.group,
            if c.not_better.is_empty() {
                "none".to_string()
            } else {
                format!("**{}**", c.not_better.len())
            },
            c.checked,
            if which.is_empty() {
                ".".to_string()
            } else {
                format!(": {}.", which.join(", "))
            }
        );
    }
    let _ = writeln!(w);
}

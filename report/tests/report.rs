//! The report written for synthetic `arena paper` directories: every file present, a missing
//! stage, the figures' PNG files, and records the report must refuse. Every record is built with
//! the `arena-records` types and written by their own writers (`write_json_atomic`,
//! `CsvRecord::write_csv`), as `arena paper`, the server and `train-lstm` write them.

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use arena_records::{
    optimum_segment, read_json, write_json_atomic, AgentLanguage, Choice, CsvRecord, EpochLoss,
    EventTotals, LstmOutcome, LstmSettings, Metrics, Reflex, RobotSegment, RunStatus, RunSummary,
    Segment, SelfIdScore, StageRecord, StageStatus, StagesFile, StudyPlan, TelemetryRow, TickRow,
    VariantPlan, Window, SCHEMA_VERSION,
};
use arena_report::analysis::Verdict;
use arena_report::write_report;
use serde_json::Value;

const TICKS: u64 = 1000;
const SEGMENT: u64 = 100;
const WINDOW: u64 = 400;
const TESTS: [&str; 4] = ["test1", "test2", "test3", "test4"];

/// A fresh, empty temporary directory.
fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("arena-report-{name}-{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).unwrap();
    dir
}

/// Writes `rows` to the CSV file `path`, header first.
fn write_csv_file<T: CsvRecord>(path: &Path, rows: &[T]) {
    let mut bytes = T::header().into_bytes();
    for row in rows {
        row.write_csv(&mut bytes);
    }
    fs::write(path, bytes).unwrap();
}

/// A synthetic run: `collisions[i]` collisions in segment i (split between the robots), the
/// window's collisions given separately, rewards from `segment_reward(segment, robot)`.
struct Run {
    collisions: Vec<u64>,
    window: u64,
    /// Whether the agents reported rewards (else only the ground-truth ones exist).
    agent: bool,
    /// A run that is not completed stopped at tick `TICKS / 2`.
    status: RunStatus,
}

fn segment_reward(segment: u64, robot: usize) -> (f64, f64) {
    (
        0.5 + 0.04 * segment as f64 + 0.01 * robot as f64,
        0.1 + 0.01 * robot as f64,
    )
}

/// The `summary.json` of `run`, as the server writes it.
fn run_summary(seed: u64, run: &Run) -> RunSummary {
    let ticks = if run.status == RunStatus::Completed {
        TICKS
    } else {
        TICKS / 2
    };
    let segments: Vec<Segment> = run
        .collisions
        .iter()
        .enumerate()
        .map(|(i, &c)| {
            let robots = (0..2)
                .map(|k| {
                    let (m, s) = segment_reward(i as u64, k);
                    RobotSegment {
                        collisions: if k == 0 { c / 2 } else { c - c / 2 },
                        wall_triggers: 3,
                        contacts: 1,
                        reward_mean: Some(m - 0.2),
                        reward_std: Some(s + 0.2),
                        agent_reward_mean: run.agent.then_some(m),
                        agent_reward_std: run.agent.then_some(s),
                        agent_reward_count: if run.agent { SEGMENT } else { 0 },
                    }
                })
                .collect();
            Segment {
                segment: i as u64,
                start_tick: i as u64 * SEGMENT,
                end_tick: (i as u64 + 1) * SEGMENT,
                complete: true,
                collisions: c,
                robots,
            }
        })
        .filter(|s| s.end_tick <= ticks)
        .collect();
    let mut summary = RunSummary::new(seed, 2, TICKS, "lockstep");
    summary.status = run.status;
    summary.ticks_completed = ticks;
    summary.wall_secs = 2.0;
    summary.ticks_per_sec = 500.0;
    summary.startup_secs = 0.01;
    summary.steady_ticks_per_sec = 510.0;
    summary.events = EventTotals {
        reflex_triggers_robot: segments.iter().map(|s| s.collisions).sum(),
        reflex_triggers_wall: 60,
        contacts_robot_robot: 2,
        contacts_robot_wall: 18,
        min_robot_distance_m: Some(0.31),
    };
    summary.self_identification = vec![
        SelfIdScore {
            scored: 1000,
            correct: 990,
        },
        SelfIdScore {
            scored: 1000,
            correct: 1000,
        },
    ];
    summary.metrics = Some(Metrics {
        // The server's optimum, by the one rule.
        optimum_segment: optimum_segment(&segments).map(|i| segments[i].segment),
        segments,
        window: Window {
            start_tick: WINDOW,
            end_tick: ticks,
            collisions: Some(run.window),
        },
    });
    summary
}

fn write_run(dir: &Path, seed: u64, run: &Run) {
    fs::create_dir_all(dir).unwrap();
    let summary = run_summary(seed, run);
    write_json_atomic(&dir.join("summary.json"), &summary).unwrap();
    // Robots circling in opposite corners, rewards oscillating.
    let mut ticks = Vec::new();
    let mut telemetry = Vec::new();
    for t in 0..summary.ticks_completed {
        for k in 0..2usize {
            let a = t as f64 * 0.05 * if k == 0 { 1.0 } else { -1.0 };
            let (cx, cy) = if k == 0 { (0.8, 0.8) } else { (1.7, 1.7) };
            ticks.push(TickRow {
                tick: t,
                robot: k,
                x_m: cx + 0.5 * a.cos(),
                y_m: cy + 0.5 * a.sin(),
                heading_rad: a,
                cmd_linear_mps: 0.25,
                cmd_angular_radps: 0.15,
                linear_mps: 0.25,
                angular_radps: 0.15,
                frontal_min_m: 0.3 + 0.5 * (1.0 + (t as f64 * 0.11 + k as f64).sin()),
                reflex: Reflex::Drive,
                reflex_trigger: None,
                contacts: Vec::new(),
                min_robot_distance_m: 1.0,
            });
            if run.agent {
                let mut row = TelemetryRow {
                    robot: k,
                    telemetry: Default::default(),
                    self_correct: Some(true),
                };
                let m = &mut row.telemetry;
                m.tick = t;
                m.reward = (t > 0).then_some(if (t + k as u64).is_multiple_of(7) {
                    -1.0
                } else {
                    1.0
                });
                m.cr = Some(0.2);
                m.action = Some(1);
                m.q_values = vec![0.1, 0.2, 0.3];
                m.k_t = Some(1.0);
                m.self_index = Some(k);
                telemetry.push(row);
            }
        }
    }
    write_csv_file(&dir.join("ticks.csv"), &ticks);
    write_csv_file(&dir.join("telemetry.csv"), &telemetry);
    // config.toml is TOML, not an arena-records record: the report reads three numbers of it.
    fs::write(
        dir.join("config.toml"),
        "[versions]\narena = \"0.1.0\"\n\n[run]\nticks = 1000\nreward_collision_m = 0.225\n\
         reward_near_m = 0.45\n\n[sim]\narena_side_m = 2.5\n",
    )
    .unwrap();
}

/// The LSTM settings of the synthetic directories: the paper's, with 10 epochs.
fn lstm_settings() -> LstmSettings {
    LstmSettings {
        epochs: 10,
        ..LstmSettings::default()
    }
}

/// The outcome record `robot_<robot>.json` of seed `seed`'s LSTM.
fn lstm_outcome(seed: u64, robot: usize) -> LstmOutcome {
    LstmOutcome {
        schema_version: SCHEMA_VERSION,
        language: AgentLanguage::Rust,
        data: vec![format!("seed_{seed}/test1/robot_{robot}/history.csv")],
        settings: lstm_settings(),
        seed,
        train_samples: 980,
        val_samples: 245,
        epochs_run: 10,
        test_rmse_m: Some(0.05),
        baseline_rmse_m: Some(0.06),
        wall_secs: 150.0,
    }
}

fn write_lstm(dir: &Path, seed: u64, robots: &[usize]) {
    fs::create_dir_all(dir).unwrap();
    for &k in robots {
        fs::write(
            dir.join(format!("robot_{k}.safetensors")),
            b"not a real model",
        )
        .unwrap();
        let losses: Vec<EpochLoss> = (1..=10u64)
            .map(|e| {
                let l = 1.0 / e as f64;
                EpochLoss {
                    epoch: e,
                    train_loss: l,
                    val_loss: Some(l * 0.8 + 0.01 * k as f64),
                    val_rmse_m: Some(l.sqrt() * 0.1),
                }
            })
            .collect();
        write_csv_file(
            &dir.join(format!(
                "robot_{k}.safetensors{}",
                arena_records::LOSSES_FILE_SUFFIX
            )),
            &losses,
        );
        write_json_atomic(&dir.join(format!("robot_{k}.json")), &lstm_outcome(seed, k)).unwrap();
    }
}

/// The paper's four tests, as `studies/paper.toml` plans them.
fn paper_variants(seeds: &[u64]) -> Vec<VariantPlan> {
    let test = |n: u32, metric: Option<&str>, draws: u32| VariantPlan {
        name: format!("test{n}"),
        agents: "rust".into(),
        turn_radps: 0.15,
        anticipation: if metric.is_some() { "lstm" } else { "none" }.into(),
        agent_options: metric
            .map(|m| {
                [("metric".to_string(), m.to_string())]
                    .into_iter()
                    .collect()
            })
            .unwrap_or_default(),
        world: BTreeMap::new(),
        baseline: metric.map(|_| "test1".to_string()),
        lstm_inputs: metric.map(|_| "observed".to_string()),
        draws,
        seeds: seeds.to_vec(),
        paper_row: Some(format!("test{n}")),
        policy: "dqn".into(),
        primary: false,
    };
    vec![
        test(1, None, 1),
        test(2, Some("manhattan"), 1),
        test(3, Some("squared_euclidean"), 1),
        test(4, Some("squared_euclidean"), 4),
    ]
}

fn paper_plan(seeds: &[u64], quick: bool) -> StudyPlan {
    let versions: BTreeMap<String, Value> = [
        ("arena", Value::from("0.1.0")),
        ("protocol", Value::from(1)),
        ("zenoh", Value::from("1.10.2")),
        ("rapier2d", Value::from("0.36.1")),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    let choice = |item: &str, value: &str| Choice {
        item: item.into(),
        value: value.into(),
    };
    StudyPlan {
        schema_version: SCHEMA_VERSION,
        command: "arena paper --out DIR".into(),
        name: "paper".into(),
        description: "The paper's four tests.".into(),
        study_file: "name = \"paper\"\n".into(),
        seeds: seeds.to_vec(),
        ticks: TICKS,
        segment_ticks: SEGMENT,
        window_start_tick: WINDOW,
        quick,
        lstm: lstm_settings(),
        variants: paper_variants(seeds),
        versions,
        choices: vec![
            choice("LSTM split", "chronological 80/20"),
            choice("Boltzmann k_t increment", "+1 every 10 000 ticks"),
        ],
    }
}

fn write_paper(dir: &Path, seeds: &[u64], quick: bool) {
    write_json_atomic(&dir.join("study.json"), &paper_plan(seeds, quick)).unwrap();
}

/// Stages and their wall times, per seed (611 s).
const STAGES: [(&str, f64); 6] = [
    ("test1", 70.0),
    ("lstm_test1_observed_robot_0", 150.0),
    ("lstm_test1_observed_robot_1", 150.0),
    ("test2", 80.0),
    ("test3", 80.0),
    ("test4", 81.0),
];

/// `stages.json`: every stage of every seed done, except where `outcome(seed, stage)` says
/// otherwise (`None`: the stage has not ended, so it has no record).
fn write_stages(
    dir: &Path,
    seeds: &[u64],
    outcome: impl Fn(u64, &str) -> Option<(StageStatus, Option<String>)>,
) {
    let mut stages = Vec::new();
    for &seed in seeds {
        for (stage, secs) in STAGES {
            let Some((status, error)) = outcome(seed, stage) else {
                continue;
            };
            stages.push(StageRecord {
                seed,
                stage: stage.into(),
                status,
                wall_secs: if status == StageStatus::Skipped {
                    0.0
                } else {
                    secs
                },
                error,
            });
        }
    }
    write_json_atomic(&dir.join("stages.json"), &StagesFile::new(stages)).unwrap();
}

fn all_done(_: u64, _: &str) -> Option<(StageStatus, Option<String>)> {
    Some((StageStatus::Done, None))
}

/// Segment collisions with the minimum (`min`) at `at`, and a tie at a later segment.
fn segments_with_optimum(at: usize, min: u64) -> Vec<u64> {
    let mut c = vec![20; 10];
    c[at] = min;
    c[9] = min; // tie: the earliest wins
    c
}

/// Window collisions per seed for each test: test 4 clearly lower, test 2 about the same.
const WINDOWS: [[u64; 3]; 4] = [[100, 110, 120], [101, 108, 121], [70, 80, 85], [50, 52, 61]];

fn full_dir(name: &str) -> PathBuf {
    let dir = temp_dir(name);
    let seeds = [0u64, 1, 2];
    write_paper(&dir, &seeds, false);
    write_stages(&dir, &seeds, all_done);
    // Optimum segments per seed: test1 7, 7, 3 (mode 7 = 700–800, 2/3).
    let optima = [[7usize, 7, 3], [9, 2, 2], [6, 6, 6], [7, 7, 7]];
    for (s, &seed) in seeds.iter().enumerate() {
        for (t, test) in TESTS.iter().enumerate() {
            write_run(
                &dir.join(format!("seed_{seed}/{test}")),
                seed,
                &Run {
                    collisions: segments_with_optimum(optima[t][s], 4 - t as u64),
                    window: WINDOWS[t][s],
                    agent: t != 2, // test3 only has ground-truth rewards
                    status: RunStatus::Completed,
                },
            );
        }
        write_lstm(
            &dir.join(format!("seed_{seed}/lstm/test1-observed")),
            seed,
            &[0, 1],
        );
    }
    dir
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-9
}

#[test]
fn report_of_a_complete_directory() {
    let dir = full_dir("complete");
    let out = write_report(&dir).unwrap();
    let md = fs::read_to_string(&out.markdown).unwrap();
    let json: Value = serde_json::from_str(&fs::read_to_string(&out.json).unwrap()).unwrap();
    let r = &out.report;

    assert!(r.missing.is_empty(), "{:?}", r.missing);
    assert!(!md.contains("NOT the paper's actions"), "{md}");
    assert_eq!(r.seeds, vec![0, 1, 2]);
    let t1 = r.tests[0].summary.as_ref().unwrap();
    assert_eq!(t1.n, 3);
    // Mode of the optimum segments 7, 7, 3 (the tie with segment 9 goes to the earliest).
    assert_eq!(t1.segment_mode.as_deref(), Some("700–800"));
    assert_eq!(t1.segment_mode_count, 2);
    assert_eq!(r.tests[0].seeds[2].segment, Some(3));
    // Rewards on the optimum segment: agent-reported where present.
    let (m7, s7) = segment_reward(7, 0);
    assert!(close(r.tests[0].seeds[0].reward_mean[0].unwrap(), m7));
    assert!(close(r.tests[0].seeds[0].reward_std[0].unwrap(), s7));
    let e = t1.reward_mean[0].as_ref().unwrap();
    let (m3, _) = segment_reward(3, 0);
    assert!(close(e.mean, (2.0 * m7 + m3) / 3.0));
    // Test 3 has only ground-truth rewards.
    assert!(!r.tests[2].seeds[0].agent_reward);
    let (m6, _) = segment_reward(6, 1);
    assert!(close(r.tests[2].seeds[0].reward_mean[1].unwrap(), m6 - 0.2));
    // Window collisions of test 1: 100, 110, 120: mean 110, s = 10, CI = 4.302653 * 10 / sqrt(3).
    let w = t1.window_collisions.as_ref().unwrap();
    assert!(close(w.mean, 110.0));
    assert!((w.ci95.unwrap() - 24.8414).abs() < 1e-3);
    assert!(close(t1.segment_collisions.as_ref().unwrap().mean, 4.0));

    // Comparisons: test4 − test1 = −50, −58, −59: paired t = −55.667 / (4.933 / √3).
    let c4 = r.comparisons.iter().find(|c| c.test == "test4").unwrap();
    assert_eq!(c4.verdict, Verdict::Reduction);
    let paired = c4.window().paired.as_ref().unwrap();
    let d = [-50.0f64, -58.0, -59.0];
    let md_ = d.iter().sum::<f64>() / 3.0;
    let sd = (d.iter().map(|x| (x - md_).powi(2)).sum::<f64>() / 2.0).sqrt();
    assert!(close(paired.t, md_ / (sd / 3f64.sqrt())));
    assert!(paired.p < 0.01);
    assert!(close(
        c4.window().relative_change.unwrap(),
        163.0 / 3.0 / 110.0 - 1.0
    ));
    let mean_rel = (-0.5 + (52.0 / 110.0 - 1.0) + (61.0 / 120.0 - 1.0)) / 3.0;
    assert!(close(c4.mean_relative_change.unwrap(), mean_rel));
    // Wilcoxon on three negative differences: exact two-sided p = 2/8.
    let w4 = &c4.metrics[0];
    assert_eq!(w4.metric, "window_collisions");
    assert!(close(w4.wilcoxon.as_ref().unwrap().p_two_sided, 0.25));
    assert!(close(w4.difference.as_ref().unwrap().mean, md_));
    // Holm over the three comparisons: test4 has the smallest p (×3); test3's adjusted p is
    // raised to it (monotone); test2's stays its own, the largest.
    let p4 = paired.p;
    let c3 = r.comparisons.iter().find(|c| c.test == "test3").unwrap();
    let p3 = c3.metrics[0].paired.as_ref().unwrap().p;
    assert!(p4 < p3 && 2.0 * p3 < 3.0 * p4, "{p4} {p3}");
    assert!(close(w4.holm_t_p.unwrap(), 3.0 * p4));
    assert!(close(c3.metrics[0].holm_t_p.unwrap(), 3.0 * p4));
    assert!(w4.mde80.unwrap() > 0.0 && w4.mde80.unwrap() < 55.0);
    let c2 = r.comparisons.iter().find(|c| c.test == "test2").unwrap();
    assert_eq!(c2.verdict, Verdict::NoSignificantDifference);
    assert!(c2.window().paired.as_ref().unwrap().p > 0.5);
    assert!(c2.welch.is_some());

    // Figures: one per test, trajectories, LSTM losses; all exist and are linked.
    assert_eq!(out.figures.len(), 6);
    for f in &r.figures {
        assert!(dir.join(&f.path).is_file(), "{}", f.path);
        assert!(
            md.contains(&format!("]({})", f.path)),
            "{} not linked",
            f.path
        );
    }

    // The markdown says what a researcher needs.
    for needle in [
        "## Table 1",
        "| paper | 70k–80k | 0.90 | 0.95 | 0.07 | 0.05 | | | 25 | 204 |",
        "| paper | 60k–70k | 0.93 | 0.95 | 0.04 | 0.03 | | | 11 | 91 |",
        "ours (n = 3)",
        "700–800 (2/3)",
        "110.0 ± 24.8",
        "**reproduced**",
        "(3 of the 3 for the window collisions;",
        "**not reproduced**",
        "paired t-test",
        "-58.3 %",
        "LSTM split | chronological 80/20",
        "| **total** | | **30 min 33 s** | |",
        "zenoh: 1.10.2",
        "Self-id R1",
        "99.00 %",
        "Nothing: every run and stage is complete.",
        "## Appendix: each seed",
        "Not the paper's length",
        "| `lstm/test1-observed` | 0 | R1 | 10 | 0.1000 | 0.0800 | 0.0316 | 0.0500 | 0.0600 | 980 |",
    ] {
        assert!(md.contains(needle), "report.md lacks `{needle}`:\n{md}");
    }
    assert!(!md.contains("QUICK RUN"));
    // The plan is read back as written, and each LSTM's outcome record with it.
    assert_eq!(r.config, paper_plan(&[0, 1, 2], false));
    assert_eq!(r.lstm.len(), 6);
    assert_eq!(r.lstm[5].result, Some(lstm_outcome(2, 1)));
    // report.json holds the tables.
    assert_eq!(
        json["tests"][0]["summary"]["window_collisions"]["mean"],
        110.0
    );
    assert_eq!(json["comparisons"][2]["verdict"], "reduction");
    assert_eq!(json["tests"][3]["paper"]["window_collisions"], 85.0);
    fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn report_with_missing_stages_is_still_written() {
    let dir = temp_dir("missing");
    let seeds = [0u64, 1];
    write_paper(&dir, &seeds, true);
    // Seed 1's test3 failed and its test4 was skipped; seed 0's test4 is still running (no
    // record yet).
    write_stages(&dir, &seeds, |seed, stage| match (seed, stage) {
        (1, "test3") => Some((
            StageStatus::Failed,
            Some("robot_0's agent exited with status 1".into()),
        )),
        (1, "test4") => Some((
            StageStatus::Skipped,
            Some("needs seed 1 test3, which did not complete".into()),
        )),
        (0, "test4") => None,
        _ => Some((StageStatus::Done, None)),
    });
    for seed in seeds {
        for (t, test) in TESTS.iter().enumerate() {
            if seed == 1 && (*test == "test3" || *test == "test4") {
                continue; // failed, and never started
            }
            write_run(
                &dir.join(format!("seed_{seed}/{test}")),
                seed,
                &Run {
                    collisions: segments_with_optimum(5, 1),
                    window: WINDOWS[t][seed as usize],
                    agent: true,
                    status: if seed == 0 && *test == "test4" {
                        RunStatus::Running
                    } else {
                        RunStatus::Completed
                    },
                },
            );
        }
    }
    write_lstm(&dir.join("seed_0/lstm/test1-observed"), 0, &[0, 1]);
    write_lstm(&dir.join("seed_1/lstm/test1-observed"), 1, &[0]);

    let out = write_report(&dir).unwrap();
    let md = fs::read_to_string(&out.markdown).unwrap();
    let r = &out.report;
    for needle in [
        "QUICK RUN — NOT the paper's length",
        "INCOMPLETE",
        "`seed_1/test3`: missing (no `summary.json`)",
        "`seed_0/test4`: status `running` at tick 500 of 1000",
        "stage `test3` of seed 1: `failed` (robot_0's agent exited with status 1)",
        "stage `test4` of seed 1: `skipped` (needs seed 1 test3, which did not complete)",
        "`seed_1/lstm/test1-observed/robot_1.safetensors`: missing",
        "| test4 | lstm | metric squared euclidean | ours | **no completed run** |",
        "**cannot be tested** (n = 1 paired seed",
    ] {
        assert!(md.contains(needle), "report.md lacks `{needle}`:\n{md}");
    }
    // The optimum is the one rule's (segment 5, the earliest of the tie with 9) for every run.
    for t in &r.tests {
        for s in &t.seeds {
            assert_eq!(s.segment, Some(5), "{} seed {}", t.spec.name, s.seed);
        }
    }
    // test3 has one completed seed: no CI, and no test possible.
    let t3 = r.tests[2].summary.as_ref().unwrap();
    assert_eq!(t3.n, 1);
    assert_eq!(t3.window_collisions.as_ref().unwrap().ci95, None);
    let c3 = r.comparisons.iter().find(|c| c.test == "test3").unwrap();
    assert_eq!(c3.verdict, Verdict::CannotTest);
    assert!(r.tests[3].summary.is_none());
    // Figures still drawn from what exists (test4's running run included).
    assert!(out.figures.iter().all(|f| f.is_file()));
    assert!(out.figures.iter().any(|f| f.ends_with("reward_test4.png")));
    fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn another_turn_rate_than_the_papers_is_flagged() {
    let dir = full_dir("turn");
    let path = dir.join("study.json");
    let mut paper: StudyPlan = read_json(&path).unwrap();
    for (turn, flagged) in [(0.15, false), (0.5, true)] {
        for v in &mut paper.variants {
            v.turn_radps = turn;
        }
        write_json_atomic(&path, &paper).unwrap();
        let out = write_report(&dir).unwrap();
        let md = fs::read_to_string(&out.markdown).unwrap();
        assert_eq!(
            md.contains("**NOT the paper's actions:**"),
            flagged,
            "{turn}: {md}"
        );
        assert_eq!(md.contains("test1 (±0.5 rad/s)"), flagged, "{turn}");
    }
    fs::remove_dir_all(&dir).unwrap();
}

/// `paper.json` is required: `arena paper` writes it before anything runs.
#[test]
fn a_directory_without_paper_json_is_an_error() {
    let dir = temp_dir("empty");
    let err = format!("{:#}", write_report(&dir).unwrap_err());
    assert!(
        err.contains(&dir.join("study.json").display().to_string()),
        "{err}"
    );
    assert!(!dir.join("report.md").exists());
    assert!(write_report(&dir.join("nope")).is_err());
    fs::remove_dir_all(&dir).unwrap();
}

/// A directory with its `paper.json` and nothing else (`arena paper` killed before any stage
/// ended): the report is written and lists everything as missing.
#[test]
fn report_of_a_directory_with_only_paper_json() {
    let dir = temp_dir("plan-only");
    write_paper(&dir, &[0], false);
    let out = write_report(&dir).unwrap();
    let md = fs::read_to_string(&out.markdown).unwrap();
    for needle in [
        "`stages.json` is missing",
        "`seed_0/test1`: missing (no `summary.json`)",
        "`seed_0/test4`: missing (no `summary.json`)",
        "`seed_0/lstm/test1-observed/robot_0.safetensors`: missing",
        "No figure could be drawn",
    ] {
        assert!(md.contains(needle), "report.md lacks `{needle}`:\n{md}");
    }
    assert!(out.figures.is_empty());
    assert!(out.report.tests.iter().all(|t| t.summary.is_none()));
    fs::remove_dir_all(&dir).unwrap();
}

/// Asserts that `write_report(dir)` fails with an error naming `file` and every one of `words`.
fn assert_refused(dir: &Path, file: &Path, words: &[&str]) {
    let err = format!("{:#}", write_report(dir).unwrap_err());
    assert!(err.contains(&file.display().to_string()), "{err}");
    for w in words {
        assert!(err.contains(w), "error lacks `{w}`: {err}");
    }
}

#[test]
fn a_record_of_another_schema_version_is_refused() {
    let dir = full_dir("version");
    let summary = dir.join("seed_1/test2/summary.json");
    let mut s: RunSummary = read_json(&summary).unwrap();
    let good = s.clone();
    s.schema_version = 999;
    write_json_atomic(&summary, &s).unwrap();
    let expected = format!("schema_version {SCHEMA_VERSION}");
    assert_refused(&dir, &summary, &["schema_version 999", &expected]);
    write_json_atomic(&summary, &good).unwrap();

    // The other records of the directory, one at a time.
    let paper = dir.join("study.json");
    let mut plan: StudyPlan = read_json(&paper).unwrap();
    plan.schema_version = 999;
    write_json_atomic(&paper, &plan).unwrap();
    assert_refused(&dir, &paper, &["schema_version 999"]);
    plan.schema_version = SCHEMA_VERSION;
    write_json_atomic(&paper, &plan).unwrap();

    let stages = dir.join("stages.json");
    let mut file: StagesFile = read_json(&stages).unwrap();
    file.schema_version = 999;
    write_json_atomic(&stages, &file).unwrap();
    assert_refused(&dir, &stages, &["schema_version 999"]);
    file.schema_version = SCHEMA_VERSION;
    write_json_atomic(&stages, &file).unwrap();

    let outcome = dir.join("seed_2/lstm/test1-observed/robot_1.json");
    let mut lstm = lstm_outcome(2, 1);
    lstm.schema_version = 999;
    write_json_atomic(&outcome, &lstm).unwrap();
    assert_refused(&dir, &outcome, &["schema_version 999"]);
    write_json_atomic(&outcome, &lstm_outcome(2, 1)).unwrap();

    // Restored, the directory reports again.
    write_report(&dir).unwrap();
    fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_summary_missing_a_required_field_is_refused() {
    let dir = full_dir("field");
    let summary = dir.join("seed_0/test3/summary.json");
    let s: RunSummary = read_json(&summary).unwrap();
    // The record as serde writes it, less one required field.
    let mut value = serde_json::to_value(&s).unwrap();
    value.as_object_mut().unwrap().remove("ticks_completed");
    write_json_atomic(&summary, &value).unwrap();
    assert_refused(&dir, &summary, &["ticks_completed"]);
    // And without `schema_version` at all.
    let mut value = serde_json::to_value(&s).unwrap();
    value.as_object_mut().unwrap().remove("schema_version");
    write_json_atomic(&summary, &value).unwrap();
    assert_refused(&dir, &summary, &["schema_version missing"]);
    fs::remove_dir_all(&dir).unwrap();
}

/// Decodes a PNG, returning (width, height, RGBA pixels).
fn decode_png(path: &Path) -> (u32, u32, Vec<[u8; 4]>) {
    let bytes = fs::read(path).unwrap();
    assert_eq!(
        &bytes[..8],
        b"\x89PNG\r\n\x1a\n",
        "{} is not a PNG",
        path.display()
    );
    let decoder = png::Decoder::new(std::io::Cursor::new(bytes));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let channels = info.color_type.samples();
    assert_eq!(info.bit_depth, png::BitDepth::Eight);
    let pixels = buf[..info.buffer_size()]
        .chunks(channels)
        .map(|c| match channels {
            3 => [c[0], c[1], c[2], 255],
            4 => [c[0], c[1], c[2], c[3]],
            _ => [c[0], c[0], c[0], 255],
        })
        .collect();
    (info.width, info.height, pixels)
}

#[test]
fn figures_are_valid_non_blank_pngs() {
    let dir = full_dir("figures");
    let out = write_report(&dir).unwrap();
    assert_eq!(out.figures.len(), 6);
    for path in &out.figures {
        let (w, h, pixels) = decode_png(path);
        assert!(w >= 400 && h >= 300, "{}: {w}×{h}", path.display());
        assert_eq!(pixels.len(), (w * h) as usize);
        let mut colours: Vec<[u8; 4]> = pixels.clone();
        colours.sort_unstable();
        colours.dedup();
        assert!(
            colours.len() > 20,
            "{}: only {} colours",
            path.display(),
            colours.len()
        );
        let white = pixels.iter().filter(|p| p[..3] == [255, 255, 255]).count();
        let ink = pixels.len() - white;
        assert!(
            ink * 100 > pixels.len(),
            "{}: only {ink} non-white pixels",
            path.display()
        );
        // The robot colours are drawn (robot 1 red, robot 2 blue) where the figure has robots.
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        if name.starts_with("reward_") || name == "trajectories.png" {
            for c in [
                arena_report::figures::robot_color(0),
                arena_report::figures::robot_color(1),
            ] {
                assert!(
                    pixels.iter().any(|p| p[..3] == [c.0, c.1, c.2]),
                    "{name} lacks colour {c:?}"
                );
            }
        }
        // Text is drawn: dark anti-aliased pixels (grey levels) exist.
        assert!(
            pixels
                .iter()
                .any(|p| p[0] == p[1] && p[1] == p[2] && p[0] > 20 && p[0] < 200),
            "{name}: no grey text pixels"
        );
    }
    fs::remove_dir_all(&dir).unwrap();
}

/// A variant of the synthetic design study.
fn design_variant(name: &str, seeds: &[u64]) -> VariantPlan {
    VariantPlan {
        name: name.into(),
        agents: "rust".into(),
        turn_radps: 0.5,
        anticipation: "none".into(),
        agent_options: BTreeMap::new(),
        world: BTreeMap::new(),
        baseline: None,
        lstm_inputs: None,
        draws: 1,
        seeds: seeds.to_vec(),
        paper_row: None,
        policy: "dqn".into(),
        primary: false,
    }
}

const DESIGN_SEEDS: [u64; 4] = [0, 1, 2, 3];

/// The design study's variants, with their window collisions and wall triggers per seed:
/// two primaries (squared-Euclidean LSTM at k 1 and 3), a secondary hindsight control, a
/// scripted row (`avoid`) and an A/A row (the baseline with draws 2).
fn design_variants() -> Vec<(VariantPlan, [u64; 4], [u64; 4])> {
    let seeds = DESIGN_SEEDS;
    let base = design_variant("baseline", &seeds);
    let lstm = |name: &str, k: Option<&str>, primary: bool| {
        let mut v = design_variant(name, &seeds);
        v.anticipation = "lstm".into();
        v.agent_options
            .insert("metric".into(), "squared_euclidean".into());
        if let Some(k) = k {
            v.agent_options.insert("k".into(), k.into());
        }
        v.baseline = Some("baseline".into());
        v.lstm_inputs = Some("observed".into());
        v.primary = primary;
        v
    };
    let mut hind = lstm("hind", None, false);
    hind.anticipation = "hindsight".into();
    hind.lstm_inputs = None;
    let mut avoid = design_variant("avoid", &seeds);
    avoid.policy = "avoid".into();
    avoid.baseline = Some("baseline".into());
    let mut aa = design_variant("aa", &seeds);
    aa.baseline = Some("baseline".into());
    aa.draws = 2;
    vec![
        (base, [100, 110, 120, 130], [60, 70, 65, 75]),
        (lstm("sqe", None, true), [80, 95, 90, 100], [80, 85, 90, 88]),
        (
            lstm("sqe_k3", Some("3"), true),
            [60, 70, 75, 85],
            [120, 110, 130, 125],
        ),
        (hind, [105, 100, 125, 120], [70, 66, 71, 80]),
        (avoid, [40, 45, 50, 55], [20, 25, 22, 30]),
        (aa, [115, 100, 125, 120], [62, 72, 60, 70]),
    ]
}

/// A study directory with primaries, a scripted row and an A/A row: every run complete, the
/// LSTMs of seed 2 robot 1 no better than constant velocity.
fn design_dir(name: &str) -> PathBuf {
    let dir = temp_dir(name);
    let variants = design_variants();
    let mut plan = paper_plan(&DESIGN_SEEDS, true);
    plan.name = "design".into();
    plan.command = "arena study design.toml --quick --out DIR".into();
    plan.description = "Primaries, a scripted row and an A/A row.".into();
    plan.variants = variants.iter().map(|(v, _, _)| v.clone()).collect();
    write_json_atomic(&dir.join("study.json"), &plan).unwrap();
    let mut stages = Vec::new();
    for &seed in &DESIGN_SEEDS {
        for (i, (v, window, wall)) in variants.iter().enumerate() {
            let run = dir.join(format!("seed_{seed}/{}", v.name));
            write_run(
                &run,
                seed,
                &Run {
                    collisions: segments_with_optimum(3 + i % 4, 1 + i as u64),
                    window: window[seed as usize],
                    agent: v.policy == "dqn",
                    status: RunStatus::Completed,
                },
            );
            let path = run.join("summary.json");
            let mut s: RunSummary = read_json(&path).unwrap();
            s.events.reflex_triggers_wall = wall[seed as usize];
            if v.policy != "dqn" {
                s.self_identification.clear();
            }
            write_json_atomic(&path, &s).unwrap();
            stages.push(StageRecord {
                seed,
                stage: v.name.clone(),
                status: StageStatus::Done,
                wall_secs: 10.0,
                error: None,
            });
        }
        let lstm = dir.join(format!("seed_{seed}/lstm/baseline-observed"));
        write_lstm(&lstm, seed, &[0, 1]);
        if seed == 2 {
            let mut o = lstm_outcome(seed, 1);
            o.test_rmse_m = Some(0.07);
            write_json_atomic(&lstm.join("robot_1.json"), &o).unwrap();
        }
    }
    write_json_atomic(&dir.join("stages.json"), &StagesFile::new(stages)).unwrap();
    dir
}

#[test]
fn a_study_with_primaries_a_scripted_row_and_an_a_a_row() {
    let dir = design_dir("design");
    let out = write_report(&dir).unwrap();
    assert!(out.report.missing.is_empty(), "{:?}", out.report.missing);
    let md = fs::read_to_string(&out.markdown).unwrap();
    let json: Value = serde_json::from_str(&fs::read_to_string(&out.json).unwrap()).unwrap();
    let comparison = |name: &str| -> &Value {
        json["comparisons"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["test"] == name)
            .unwrap_or_else(|| panic!("no comparison of {name}"))
    };
    let window = |name: &str| -> &Value { &comparison(name)["metrics"][0] };

    // Families: the two primaries, and the rest Holm-adjusted among themselves.
    for (name, family) in [
        ("sqe", "primary"),
        ("sqe_k3", "primary"),
        ("hind", "secondary"),
        ("avoid", "secondary"),
        ("aa", "secondary"),
    ] {
        assert_eq!(comparison(name)["family"], family, "{name}");
    }
    let design = &json["design"];
    assert_eq!(design["primaries_declared"], true);
    let primary = &design["families"][0];
    assert_eq!(primary["family"], "primary");
    assert_eq!(primary["comparisons"], serde_json::json!(["sqe", "sqe_k3"]));
    assert_eq!(primary["tested"], 2);
    // 4 pairs: no exact p below 2/16, × 2 = 0.25 — no exact test can pass Holm here.
    assert_eq!(primary["smallest_exact_p"], 0.125);
    assert_eq!(primary["smallest_holm_exact_p"], 0.25);
    assert_eq!(primary["exact_can_reject"], false);
    assert_eq!(design["families"][1]["family"], "secondary");
    assert_eq!(design["families"][1]["tested"], 3);
    // The contrast of the two primaries of one baseline: the later minus the earlier, paired
    // by seed, Holm-adjusted in a family of its own; it does not enter the trade-off figure.
    let contrasts = &design["families"][2];
    assert_eq!(contrasts["family"], "contrast");
    assert_eq!(
        contrasts["comparisons"],
        serde_json::json!(["sqe_k3 − sqe"])
    );
    let contrast = json["comparisons"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["family"] == "contrast")
        .unwrap();
    assert_eq!(
        (&contrast["test"], &contrast["baseline"]),
        (&"sqe_k3".into(), &"sqe".into())
    );
    let difference = contrast["metrics"][0]["paired"]["mean_difference"]
        .as_f64()
        .unwrap();
    assert!(close(difference, (290.0 - 365.0) / 4.0), "{difference}");
    assert_eq!(
        contrast["metrics"][0]["holm_t_p"], contrast["metrics"][0]["paired"]["p"],
        "alone in its family: Holm changes nothing"
    );
    assert_eq!(json["comparisons"].as_array().unwrap().len(), 6);
    assert!(
        md.contains("**sqe_k3 − sqe** (") && md.contains("the **contrasts**"),
        "{md}"
    );
    assert_eq!(design["aa_checks"], serde_json::json!(["aa"]));

    // Holm within the primaries only: the adjusted p of the smaller raw p is twice it.
    let p = |name: &str| window(name)["paired"]["p"].as_f64().unwrap();
    let holm = |name: &str| window(name)["holm_t_p"].as_f64().unwrap();
    let (lo, hi) = if p("sqe") < p("sqe_k3") {
        ("sqe", "sqe_k3")
    } else {
        ("sqe_k3", "sqe")
    };
    assert!(close(holm(lo), 2.0 * p(lo)));
    assert!(close(holm(hi), (2.0 * p(lo)).max(p(hi))));

    // The exact sign-flip test: sqe's differences −20, −15, −30, −30 all negative: 2/16.
    let sf = &window("sqe")["sign_flip"];
    assert_eq!(sf["method"], "exact");
    assert_eq!(sf["assignments"], 16);
    assert_eq!(sf["p_two_sided"], 0.125);
    assert_eq!(window("sqe")["holm_sign_flip_p"], 0.25);
    assert_eq!(
        comparison("sqe")["verdict_exact"],
        "no_significant_difference"
    );
    assert!(window("sqe")["wilcoxon"].is_object());

    // The change has the sign of the difference, with Fieller's interval and a bootstrap one.
    let change = window("sqe")["relative_change"].as_f64().unwrap();
    assert!(close(change, 365.0 / 460.0 - 1.0));
    let ci = &window("sqe")["relative_change_ci95"];
    assert!(ci["lo"].as_f64().unwrap() < change && change < ci["hi"].as_f64().unwrap());
    let boot = &window("sqe")["relative_change_bootstrap"];
    assert_eq!(boot["resamples"], 10_000);
    // The pairing as achieved, and Welch's unpaired test beside the paired one.
    let r = window("sqe")["correlation"].as_f64().unwrap();
    assert!(r > 0.0 && r <= 1.0, "{r}");
    assert!(window("sqe")["variance_removed"].is_number());
    assert_eq!(window("sqe")["welch"]["kind"], "welch");
    assert_eq!(window("sqe")["span"], "window");
    assert_eq!(comparison("sqe")["metrics"][2]["span"], "whole_run");

    // The scripted row: compared like any variant, no reward telemetry, no Cr, no LSTM.
    let avoid = comparison("avoid");
    assert_eq!(avoid["scripted"], true);
    assert_eq!(avoid["verdict"], "reduction");
    assert_eq!(avoid["metrics"][4]["metric"], "mean_reward");
    assert_eq!(avoid["metrics"][4]["seeds"], serde_json::json!([]));
    assert!(avoid["metrics"][4]["paired"].is_null());
    let test = |name: &str| -> &Value {
        json["tests"]
            .as_array()
            .unwrap()
            .iter()
            .find(|t| t["spec"]["name"] == name)
            .unwrap()
    };
    assert_eq!(test("avoid")["summary"]["cr_reports"], 0);
    assert!(test("avoid")["lstm_check"].is_null());
    assert!(test("avoid")["summary"]["mean_reward"].is_null());

    // The A/A row: the baseline's configuration with its own draws.
    let aa = comparison("aa");
    assert_eq!(aa["aa_check"], true);
    assert_eq!(aa["common_draws"], false);
    assert_eq!(comparison("sqe")["aa_check"], false);
    assert_eq!(avoid["aa_check"], false);

    // LSTMs no better than constant velocity, per variant, with seed and robot.
    let check = &test("sqe")["lstm_check"];
    assert_eq!(check["group"], "lstm/baseline-observed");
    assert_eq!(check["checked"], 8);
    assert_eq!(
        check["not_better"],
        serde_json::json!([{"seed": 2, "robot": 1, "test_rmse_m": 0.07, "baseline_rmse_m": 0.06}])
    );
    assert_eq!(
        test("sqe_k3")["lstm_check"]["not_better"]
            .as_array()
            .unwrap()
            .len(),
        1
    );
    assert!(test("hind")["lstm_check"].is_null());
    let flagged: Vec<&Value> = json["lstm"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|l| l["not_better_than_constant_velocity"] == true)
        .collect();
    assert_eq!(flagged.len(), 1);

    // Figures: the trade-off beside the dose–response (k 1 and 3).
    for f in ["figures/tradeoff_baseline.png", "figures/dose_response.png"] {
        assert!(dir.join(f).is_file(), "{f}");
        assert!(md.contains(&format!("]({f})")), "{f} not linked");
    }

    // The markdown says it.
    for needle in [
        "### Design of the comparisons",
        "the **primary** family",
        "the **secondary** family",
        "**no exact test can pass the correction, whatever the data",
        "2/16 = 0.1250, × 2 = 0.2500",
        "**A/A check: the false-positive rate.** aa (draws 2 against baseline's 1",
        "**Scripted policies.** avoid (avoid)",
        "| avoid | – (scripted policy avoid) |",
        "window 400–1k",
        "| whole run |",
        "Change (95 % CI, Fieller)",
        "Sign-flip p (exact)",
        "Welch p (unpaired)",
        "- sqe (`lstm/baseline-observed`): **1** of 8 no better than constant velocity: seed 2 R2",
        "| **no** |",
        "Total collisions (window 400–1k)",
        "Avg reward R1 (opt. seg.)",
        "Wall triggers (whole run)",
        "paired by common random numbers, r = ",
        "aa (vs baseline) has draws of its own",
        "**Welch's unpaired t-test**",
        "the paired t-test remains the primary analysis",
    ] {
        assert!(md.contains(needle), "report.md lacks `{needle}`:\n{md}");
    }
    // No Cr row for the scripted policy.
    let cr = &md
        [md.find("## How often each Cr value occurred").unwrap()..md.find("## Figures").unwrap()];
    assert!(!cr.contains("| avoid |"), "{cr}");

    // Without primaries: one family of all, as before, and said so.
    let path = dir.join("study.json");
    let mut plan: StudyPlan = read_json(&path).unwrap();
    for v in &mut plan.variants {
        v.primary = false;
    }
    write_json_atomic(&path, &plan).unwrap();
    let out = write_report(&dir).unwrap();
    let md = fs::read_to_string(&out.markdown).unwrap();
    let json: Value = serde_json::from_str(&fs::read_to_string(&out.json).unwrap()).unwrap();
    assert_eq!(json["design"]["primaries_declared"], false);
    assert_eq!(json["design"]["families"].as_array().unwrap().len(), 1);
    assert_eq!(json["design"]["families"][0]["family"], "all");
    assert_eq!(json["design"]["families"][0]["tested"], 5);
    assert!(json["comparisons"]
        .as_array()
        .unwrap()
        .iter()
        .all(|c| c["family"] == "all"));
    assert!(md.contains("**one family of all 5 comparisons**"), "{md}");
    fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_complete_report_is_not_replaced_by_an_incomplete_one() {
    let dir = design_dir("keep");
    write_report(&dir).unwrap();
    let (md, json) = (dir.join("report.md"), dir.join("report.json"));
    let before = (fs::read(&md).unwrap(), fs::read(&json).unwrap());
    let figure = dir.join("figures/reward_sqe.png");
    let figure_before = fs::read(&figure).unwrap();
    // A run's records gone (e.g. a checked-in report without them): refused, nothing written.
    let summary = dir.join("seed_1/sqe/summary.json");
    let kept = fs::read(&summary).unwrap();
    fs::remove_file(&summary).unwrap();
    fs::remove_file(dir.join("seed_0/sqe/telemetry.csv")).unwrap();
    fs::remove_file(dir.join("seed_0/sqe/ticks.csv")).unwrap();
    let err = format!("{:#}", write_report(&dir).unwrap_err());
    for w in [
        "not replacing",
        "a complete report",
        "`seed_1/sqe`: missing (no `summary.json`)",
        "nothing was written",
    ] {
        assert!(err.contains(w), "error lacks `{w}`: {err}");
    }
    assert!(err.contains(&json.display().to_string()), "{err}");
    assert_eq!((fs::read(&md).unwrap(), fs::read(&json).unwrap()), before);
    assert_eq!(fs::read(&figure).unwrap(), figure_before);
    // With the complete report moved away, the incomplete one is written.
    fs::rename(&json, dir.join("report.complete.json")).unwrap();
    let out = write_report(&dir).unwrap();
    assert!(!out.report.missing.is_empty());
    // An incomplete report is replaced by a complete one.
    fs::write(&summary, kept).unwrap();
    write_report(&dir).unwrap();
    fs::remove_dir_all(&dir).unwrap();
}

/// The checked-in study report (docs/results/anticipation-8seeds: report.md, report.json,
/// study.json and stages.json, its run records not checked in), in a temporary copy: `arena
/// report` refuses to replace it with the empty one its records on disk would give.
#[test]
fn the_checked_in_study_report_is_kept() {
    let source = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/results/anticipation-8seeds");
    if !source.join("report.json").is_file() {
        eprintln!("{} is not there: nothing to check", source.display());
        return;
    }
    let dir = temp_dir("checked-in");
    for f in ["study.json", "stages.json", "report.json", "report.md"] {
        fs::copy(source.join(f), dir.join(f)).unwrap();
    }
    let before = fs::read(dir.join("report.md")).unwrap();
    let err = format!("{:#}", write_report(&dir).unwrap_err());
    assert!(err.contains("not replacing"), "{err}");
    assert!(err.contains("item(s) missing"), "{err}");
    assert_eq!(fs::read(dir.join("report.md")).unwrap(), before);
    assert!(!dir.join("figures").exists(), "no figure drawn");
    fs::remove_dir_all(&dir).unwrap();
}

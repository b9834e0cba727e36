//! The report written for synthetic `arena paper` directories: every file present, a missing
//! stage, and the figures' PNG files.

use std::fs;
use std::path::{Path, PathBuf};

use arena_report::analysis::Verdict;
use arena_report::write_report;
use serde_json::{json, Value};

const TICKS: u64 = 1000;
const SEGMENT: u64 = 100;
const WINDOW: u64 = 400;

/// A fresh, empty temporary directory.
fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("arena-report-{name}-{}", std::process::id()));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).unwrap();
    dir
}

/// A synthetic run: `collisions[i]` collisions in segment i (split between the robots), the
/// window's collisions given separately, rewards from `reward(segment, robot)`.
struct Run {
    collisions: Vec<u64>,
    window: u64,
    /// Whether the agents reported rewards (else only the ground-truth ones exist).
    agent: bool,
    status: &'static str,
    server_optimum: Option<u64>,
}

fn segment_reward(segment: u64, robot: usize) -> (f64, f64) {
    (
        0.5 + 0.04 * segment as f64 + 0.01 * robot as f64,
        0.1 + 0.01 * robot as f64,
    )
}

fn write_run(dir: &Path, run: &Run) {
    fs::create_dir_all(dir).unwrap();
    let segments: Vec<Value> = run
        .collisions
        .iter()
        .enumerate()
        .map(|(i, &c)| {
            let robots: Vec<Value> = (0..2)
                .map(|k| {
                    let (m, s) = segment_reward(i as u64, k);
                    let mut r = json!({
                        "collisions": if k == 0 { c / 2 } else { c - c / 2 },
                        "wall_triggers": 3, "contacts": 1,
                        "reward_mean": m - 0.2, "reward_std": s + 0.2,
                        "agent_reward_mean": null, "agent_reward_std": null,
                    });
                    if run.agent {
                        r["agent_reward_mean"] = json!(m);
                        r["agent_reward_std"] = json!(s);
                    }
                    r
                })
                .collect();
            json!({
                "segment": i, "start_tick": i as u64 * SEGMENT, "end_tick": (i as u64 + 1) * SEGMENT,
                "complete": true, "collisions": c, "robots": robots,
            })
        })
        .collect();
    let total: u64 = run.collisions.iter().sum();
    let summary = json!({
        "status": run.status, "error": null,
        "ticks_completed": if run.status == "completed" { TICKS } else { TICKS / 2 },
        "ticks_requested": TICKS, "wall_secs": 2.0, "ticks_per_sec": 500.0,
        "startup_secs": 0.01, "steady_ticks_per_sec": 510.0, "clock": "lockstep", "seed": 0,
        "robot_count": 2,
        "events": {"reflex_triggers_robot": total, "reflex_triggers_wall": 60,
                   "contacts_robot_robot": 2, "contacts_robot_wall": 18, "min_robot_distance_m": 0.31},
        "robots": [], "rejected_total": 0, "rejected_unknown_robot": 0, "telemetry_rejected": 0,
        "self_identification": [{"scored": 1000, "correct": 990}, {"scored": 1000, "correct": 1000}],
        "metrics": {
            "segments": segments,
            "optimum_segment": run.server_optimum,
            "window": {"start_tick": WINDOW, "end_tick": TICKS, "collisions": run.window},
        },
    });
    fs::write(dir.join("summary.json"), summary.to_string()).unwrap();
    // Robots circling in opposite corners, rewards oscillating.
    let mut ticks = String::from(
        "tick,robot,x_m,y_m,heading_rad,cmd_linear_mps,cmd_angular_radps,linear_mps,\
         angular_radps,frontal_min_m,reflex,reflex_trigger,contacts,min_robot_distance_m\n",
    );
    let mut telemetry = String::from(
        "tick,robot,reward,cr,action,q_values,k_t,loss,self_index,self_correct,prediction\n",
    );
    for t in 0..TICKS {
        for k in 0..2usize {
            let a = t as f64 * 0.05 * if k == 0 { 1.0 } else { -1.0 };
            let (cx, cy) = if k == 0 { (0.8, 0.8) } else { (1.7, 1.7) };
            let front = 0.3 + 0.5 * (1.0 + (t as f64 * 0.11 + k as f64).sin());
            ticks += &format!(
                "{t},{k},{},{},{a},0.25,0.15,0.25,0.15,{front},drive,,,1.0\n",
                cx + 0.5 * a.cos(),
                cy + 0.5 * a.sin()
            );
            let reward = if t == 0 {
                String::new()
            } else {
                format!("{}", if (t + k as u64) % 7 == 0 { -1.0 } else { 1.0 })
            };
            if run.agent {
                telemetry += &format!("{t},{k},{reward},0.2,1,0.1;0.2;0.3,1,,{k},true,\n");
            }
        }
    }
    fs::write(dir.join("ticks.csv"), ticks).unwrap();
    fs::write(dir.join("telemetry.csv"), telemetry).unwrap();
    fs::write(
        dir.join("config.toml"),
        "[versions]\narena = \"0.1.0\"\n\n[run]\nticks = 1000\nreward_collision_m = 0.225\n\
         reward_near_m = 0.45\n\n[sim]\narena_side_m = 2.5\n",
    )
    .unwrap();
}

fn write_lstm(dir: &Path, robots: &[usize]) {
    fs::create_dir_all(dir).unwrap();
    for &k in robots {
        fs::write(
            dir.join(format!("robot_{k}.safetensors")),
            b"not a real model",
        )
        .unwrap();
        let mut csv = String::from("epoch,train_loss,val_loss,val_rmse_m\n");
        for e in 1..=10 {
            let l = 1.0 / e as f64;
            csv += &format!("{e},{l},{},{}\n", l * 0.8 + 0.01 * k as f64, l.sqrt() * 0.1);
        }
        fs::write(dir.join(format!("robot_{k}.safetensors.losses.csv")), csv).unwrap();
        fs::write(
            dir.join(format!("robot_{k}.json")),
            r#"{"test_rmse_m":0.05,"baseline_rmse_m":0.06,"samples":980,"epochs":10}"#,
        )
        .unwrap();
    }
}

fn write_paper(dir: &Path, seeds: &[u64], quick: bool) {
    let paper = json!({
        "seeds": seeds, "ticks": TICKS, "segment_ticks": SEGMENT, "window_start_tick": WINDOW,
        "quick": quick, "agents": "rust",
        "lstm": {"epochs": 10, "batch_size": 32, "lr": 0.0005, "weight_decay": 1e-5,
                 "val_fraction": 0.2, "early_stopping": null},
        "tests": [
            {"name": "test1", "anticipation": false, "metric": null},
            {"name": "test2", "anticipation": true, "metric": "manhattan"},
            {"name": "test3", "anticipation": true, "metric": "squared_euclidean"},
            {"name": "test4", "anticipation": true, "metric": "squared_euclidean"}
        ],
        "versions": {"arena": "0.1.0", "protocol": 1, "zenoh": "1.10.2", "rapier2d": "0.36.1"},
        "choices": [{"item": "LSTM split", "value": "chronological 80/20"},
                    {"item": "Boltzmann k_t increment", "value": "+1 every 10 000 ticks"}],
    });
    fs::write(dir.join("paper.json"), paper.to_string()).unwrap();
}

fn write_stages(dir: &Path, seeds: &[u64], failed: Option<(u64, &str)>) {
    let mut stages = Vec::new();
    for &s in seeds {
        for (stage, secs) in [
            ("test1", 70.0),
            ("lstm", 300.0),
            ("test2", 80.0),
            ("test3", 80.0),
            ("test4", 81.0),
        ] {
            let status = if failed == Some((s, stage)) {
                "failed"
            } else {
                "done"
            };
            stages.push(json!({"seed": s, "stage": stage, "status": status, "wall_secs": secs}));
        }
    }
    fs::write(dir.join("stages.json"), Value::Array(stages).to_string()).unwrap();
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
    write_stages(&dir, &seeds, None);
    // Optimum segments per seed: test1 7, 7, 3 (mode 7 = 700–800, 2/3).
    let optima = [[7usize, 7, 3], [9, 2, 2], [6, 6, 6], [7, 7, 7]];
    for (s, seed) in seeds.iter().enumerate() {
        for (t, test) in ["test1", "test2", "test3", "test4"].iter().enumerate() {
            let at = optima[t][s];
            write_run(
                &dir.join(format!("seed_{seed}/{test}")),
                &Run {
                    collisions: segments_with_optimum(at, 4 - t as u64),
                    window: WINDOWS[t][s],
                    agent: t != 2, // test3 only has ground-truth rewards
                    status: "completed",
                    server_optimum: Some(at as u64),
                },
            );
        }
        write_lstm(&dir.join(format!("seed_{seed}/lstm")), &[0, 1]);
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
    assert_eq!(c4.verdict, Verdict::Reproduced);
    let paired = c4.paired.as_ref().unwrap();
    let d = [-50.0f64, -58.0, -59.0];
    let md_ = d.iter().sum::<f64>() / 3.0;
    let sd = (d.iter().map(|x| (x - md_).powi(2)).sum::<f64>() / 2.0).sqrt();
    assert!(close(paired.t, md_ / (sd / 3f64.sqrt())));
    assert!(paired.p < 0.01);
    assert!(close(
        c4.ratio_of_means_change.unwrap(),
        163.0 / 3.0 / 110.0 - 1.0
    ));
    let mean_rel = (-0.5 + (52.0 / 110.0 - 1.0) + (61.0 / 120.0 - 1.0)) / 3.0;
    assert!(close(c4.mean_relative_change.unwrap(), mean_rel));
    let c2 = r.comparisons.iter().find(|c| c.test == "test2").unwrap();
    assert_eq!(c2.verdict, Verdict::NotReproduced);
    assert!(c2.paired.as_ref().unwrap().p > 0.5);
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
        "| paper | 70k–80k | 0.90 | 0.95 | 0.07 | 0.05 | 25 | 204 |",
        "| paper | 60k–70k | 0.93 | 0.95 | 0.04 | 0.03 | 11 | 91 |",
        "ours (n = 3)",
        "700–800 (2/3)",
        "110.0 ± 24.8",
        "**reproduced**",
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
    ] {
        assert!(md.contains(needle), "report.md lacks `{needle}`:\n{md}");
    }
    assert!(!md.contains("QUICK RUN"));
    // report.json holds the tables.
    assert_eq!(
        json["tests"][0]["summary"]["window_collisions"]["mean"],
        110.0
    );
    assert_eq!(json["comparisons"][2]["verdict"], "reproduced");
    assert_eq!(json["tests"][3]["paper"]["window_collisions"], 85.0);
    fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn report_with_missing_stages_is_still_written() {
    let dir = temp_dir("missing");
    let seeds = [0u64, 1];
    write_paper(&dir, &seeds, true);
    write_stages(&dir, &seeds, Some((1, "test3")));
    for seed in seeds {
        for (t, test) in ["test1", "test2", "test3", "test4"].iter().enumerate() {
            if seed == 1 && (*test == "test3" || *test == "test4") {
                continue; // failed, and never started
            }
            write_run(
                &dir.join(format!("seed_{seed}/{test}")),
                &Run {
                    collisions: segments_with_optimum(5, 1),
                    window: WINDOWS[t][seed as usize],
                    agent: true,
                    status: if seed == 0 && *test == "test4" {
                        "running"
                    } else {
                        "completed"
                    },
                    // The server disagrees with the recomputed optimum: reported as a note.
                    server_optimum: Some(if *test == "test2" { 9 } else { 5 }),
                },
            );
        }
    }
    write_lstm(&dir.join("seed_0/lstm"), &[0, 1]);
    write_lstm(&dir.join("seed_1/lstm"), &[0]);

    let out = write_report(&dir).unwrap();
    let md = fs::read_to_string(&out.markdown).unwrap();
    let r = &out.report;
    for needle in [
        "QUICK RUN — NOT the paper's length",
        "INCOMPLETE",
        "`seed_1/test3`: missing (no `summary.json`)",
        "`seed_0/test4`: status `running` at tick 500 of 1000",
        "stage `test3` of seed 1: `failed`",
        "`seed_1/lstm/robot_1.safetensors`: missing",
        "| test4 | yes | squared euclidean | ours | **no completed run** |",
        "**cannot be tested** (n = 1 paired seed",
        "the server recorded segment 9 as the optimum",
    ] {
        assert!(md.contains(needle), "report.md lacks `{needle}`:\n{md}");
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
    let path = dir.join("paper.json");
    let mut paper: Value = serde_json::from_str(&fs::read_to_string(&path).unwrap()).unwrap();
    for (turn, flagged) in [(0.15, false), (0.5, true)] {
        paper["turn_radps"] = json!(turn);
        fs::write(&path, paper.to_string()).unwrap();
        let out = write_report(&dir).unwrap();
        let md = fs::read_to_string(&out.markdown).unwrap();
        assert_eq!(
            md.contains("**NOT the paper's actions:**"),
            flagged,
            "{turn}: {md}"
        );
        assert_eq!(md.contains("±0.5 rad/s instead of"), flagged, "{turn}");
    }
    fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn report_of_an_empty_directory() {
    let dir = temp_dir("empty");
    let out = write_report(&dir).unwrap();
    let md = fs::read_to_string(&out.markdown).unwrap();
    assert!(md.contains("`paper.json` is missing"), "{md}");
    assert!(md.contains("`stages.json` is missing"), "{md}");
    assert!(out.figures.is_empty());
    assert!(write_report(&dir.join("nope")).is_err());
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

//! `arena study FILE`: a small study with every kind of variant — LSTM anticipation with both
//! kinds of LSTM inputs, hindsight, another k, world settings — at tiny sizes: its stages, its
//! paired design and its report, from the records.

use std::time::Duration;

use arena_records::{AgentRecord, LstmOutcome, RunStatus, StageStatus, StagesFile, StudyPlan};
use arena_tests::Launch;

const STUDY: &str = r#"
name = "e2e"
description = "Every kind of variant, tiny."
seeds = 2
ticks = 2000
turn_radps = 0.5
[lstm]
epochs = 2

[[variant]]
name = "base"

[[variant]]
name = "sqe"
baseline = "base"
anticipation = "lstm"
agent = { metric = "squared_euclidean" }

[[variant]]
name = "sqe_k3"
baseline = "base"
anticipation = "lstm"
agent = { metric = "squared_euclidean", k = 3 }

[[variant]]
name = "aware"
baseline = "base"
anticipation = "lstm"
agent = { metric = "squared_euclidean", cr_credit = "chosen_action" }

[[variant]]
name = "hindsight"
baseline = "base"
anticipation = "hindsight"
agent = { metric = "euclidean", danger_threshold = 0.33, caution_threshold = 0.555 }

[[variant]]
name = "noisy"
baseline = "base"
world = { "sim.lidar_noise_std_m" = 0.02 }
seeds = 1
"#;

#[test]
fn a_study_runs_shared_stages_once_pairs_its_variants_and_reports_them() {
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("e2e.toml");
    std::fs::write(&file, STUDY).unwrap();
    let out = tmp.path().join("study");
    let mut study = Launch::arena("study")
        .arg(file.display().to_string())
        .jobs(2)
        .quiet()
        .out(&out)
        .start(&out.with_extension("log"))
        .unwrap();
    let status = study.wait(Duration::from_secs(900)).unwrap();
    assert!(status.success(), "{}", study.log_text());

    crate::records::every_record_round_trips(&out);
    let plan: StudyPlan = arena_records::read_json(&out.join("study.json")).unwrap();
    assert_eq!(plan.study_file, STUDY, "the directory says what was asked");
    let stages = arena_records::read_json::<StagesFile>(&out.join("stages.json"))
        .unwrap()
        .stages;
    let names = |seed: u64| -> Vec<&str> {
        stages
            .iter()
            .filter(|s| s.seed == seed)
            .map(|s| s.stage.as_str())
            .collect()
    };
    // One baseline run and one LSTM per robot and kind of inputs per seed, shared.
    assert_eq!(
        names(0),
        [
            "aware",
            "base",
            "hindsight",
            "lstm_base_action_robot_0",
            "lstm_base_action_robot_1",
            "lstm_base_observed_robot_0",
            "lstm_base_observed_robot_1",
            "noisy",
            "sqe",
            "sqe_k3"
        ]
    );
    assert_eq!(names(1).len(), 9, "noisy runs on one seed only");
    assert!(stages.iter().all(|s| s.status == StageStatus::Done));

    // The paired design: on one seed, every variant has the baseline's world seed and the
    // same agent seeds, hence the same initial weights.
    for seed in 0..2u64 {
        let dir = out.join(format!("seed_{seed}"));
        let world = |v: &str| arena_tests::summary(&dir.join(v)).unwrap().seed;
        let agent = |v: &str, robot: usize| -> AgentRecord {
            arena_records::read_json(&dir.join(format!("{v}/robot_{robot}/agent.json"))).unwrap()
        };
        for v in ["sqe", "sqe_k3", "aware", "hindsight", "noisy"] {
            if seed == 1 && v == "noisy" {
                continue;
            }
            assert_eq!(world(v), world("base"), "seed {seed} {v}");
            for robot in 0..2 {
                let (a, b) = (agent(v, robot), agent("base", robot));
                assert_eq!(a.options["seed"], b.options["seed"]);
                assert_eq!(
                    a.hyperparameters["dqn"]["seed"], b.hyperparameters["dqn"]["seed"],
                    "equal initial weights"
                );
            }
        }
        let aware = agent("aware", 0);
        assert_eq!(aware.options["cr_credit"], "chosen_action");
        assert_eq!(agent("hindsight", 1).options["anticipation"], "hindsight");
        assert_eq!(agent("sqe_k3", 0).options["k"], 3.0);
        let outcome: LstmOutcome =
            arena_records::read_json(&dir.join("lstm/base-action/robot_0.json")).unwrap();
        assert_eq!(
            serde_json::to_value(&outcome.settings).unwrap()["inputs"],
            "action"
        );
        for v in ["base", "sqe_k3", "aware", "hindsight"] {
            let s = arena_tests::summary(&dir.join(v)).unwrap();
            assert_eq!((s.status, s.ticks_completed), (RunStatus::Completed, 2000));
        }
    }
    // The world setting reached the noisy variant's server, and only it.
    let config = |v: &str| std::fs::read_to_string(out.join(format!("seed_0/{v}/config.toml")));
    assert!(config("noisy")
        .unwrap()
        .contains("lidar_noise_std_m = 0.02"));
    assert!(!config("base").unwrap().contains("lidar_noise_std_m = 0.02"));
    // Every run's config.toml is TOML, with the seed it ran: a study's seeds are 64-bit hashes,
    // half of them above what a TOML integer holds (written as strings: arena_sim::seed_format).
    for seed in 0..2u64 {
        for v in ["base", "sqe", "hindsight"] {
            let dir = out.join(format!("seed_{seed}/{v}"));
            let text = std::fs::read_to_string(dir.join("config.toml")).unwrap();
            let table: toml::Table = text.parse().unwrap_or_else(|e| panic!("{v}: {e}"));
            // Read back by the world's own reader of the `[sim]` table.
            let sim: arena_sim::SimConfig = table["sim"]
                .clone()
                .try_into()
                .unwrap_or_else(|e| panic!("{v}: {e}"));
            assert_eq!(sim.seed, arena_tests::summary(&dir).unwrap().seed, "{v}");
        }
    }
    // A study writes no run.mcap unless given --mcap.
    assert!(config("base").unwrap().contains("mcap = false"));
    assert!(!out.join("seed_0/base/run.mcap").exists());

    // The report: every variant against its baseline, Holm-corrected, with Cr shares.
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let comparisons = report["comparisons"].as_array().unwrap();
    assert_eq!(comparisons.len(), 5);
    for c in comparisons {
        assert_eq!(c["baseline"], "base");
        assert_eq!(c["metrics"].as_array().unwrap().len(), 5);
    }
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    for needle in [
        "# Arena study: e2e",
        "## Variants against their baselines",
        "(4 of the 5 for the window collisions;", // noisy has one seed: no p
        "Wilcoxon",
        "## How often each Cr value occurred",
        "MDE (80 %)",
        "Std roll. R1",
        "figures/dose_response.png",
        "variant aware",
    ] {
        assert!(md.contains(needle), "report.md lacks `{needle}`:\n{md}");
    }
}

/// A variant whose agents refuse their flags (danger above caution) fails on every seed; the
/// variant listed after it still runs on every seed: a failed agent stops its own run, never
/// the study (it once set the study-wide stop flag, and every later stage was "interrupted").
#[test]
fn a_failed_stage_does_not_stop_the_other_stages() {
    const FAILING: &str = r#"
name = "failing"
seeds = 2
ticks = 300

[[variant]]
name = "base"

[[variant]]
name = "refused"
baseline = "base"
anticipation = "present"
agent = { danger_threshold = 0.9, caution_threshold = 0.1 }

[[variant]]
name = "after"
baseline = "base"
anticipation = "present"
"#;
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("failing.toml");
    std::fs::write(&file, FAILING).unwrap();
    let out = tmp.path().join("study");
    let mut study = Launch::arena("study")
        .arg(file.display().to_string())
        .jobs(1)
        .quiet()
        .out(&out)
        .start(&out.with_extension("log"))
        .unwrap();
    let status = study.wait(Duration::from_secs(300)).unwrap();
    let log = study.log_text();
    assert!(
        !status.success(),
        "a study with failed stages succeeded:\n{log}"
    );
    assert!(log.contains("2 stage(s) failed"), "{log}");
    let stages = arena_records::read_json::<StagesFile>(&out.join("stages.json"))
        .unwrap()
        .stages;
    for seed in 0..2 {
        let status_of = |name: &str| {
            stages
                .iter()
                .find(|s| s.seed == seed && s.stage == name)
                .map(|s| s.status)
        };
        assert_eq!(
            status_of("refused"),
            Some(StageStatus::Failed),
            "seed {seed}"
        );
        assert_eq!(
            status_of("after"),
            Some(StageStatus::Done),
            "seed {seed}: {stages:?}"
        );
    }
}

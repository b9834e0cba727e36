//! `arena paper`: the whole protocol at tiny sizes, its report, and resuming.

use std::time::Duration;

use arena_records::{RunStatus, StageStatus, StagesFile, StudyPlan};
use arena_tests::{Launch, Proc};

/// `arena paper --quick` (3000 ticks, 2 epochs, 2 jobs) in `out`, started; `tag` names it and
/// its log beside `out`.
fn paper(out: &std::path::Path, tag: &str) -> Proc {
    Launch::arena("paper")
        .arg("--quick")
        .ticks(3000)
        .epochs(2)
        .jobs(2)
        .quiet()
        .out(out)
        .name(format!("arena paper ({tag})"))
        .start(&out.with_extension(format!("{tag}.log")))
        .unwrap()
}

#[test]
fn paper_quick_runs_every_stage_once_and_writes_the_report() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("paper");
    let mut first = paper(&out, "first");
    let status = first.wait(Duration::from_secs(600)).unwrap();
    assert!(status.success(), "{}", first.log_text());

    crate::records::every_record_round_trips(&out);
    let stages = arena_records::read_json::<StagesFile>(&out.join("stages.json"))
        .unwrap()
        .stages;
    let names: Vec<&str> = stages.iter().map(|s| s.stage.as_str()).collect();
    assert_eq!(
        names,
        [
            "lstm_test1_observed_robot_0",
            "lstm_test1_observed_robot_1",
            "test1",
            "test2",
            "test3",
            "test4"
        ]
    );
    assert!(
        stages.iter().all(|s| s.status == StageStatus::Done),
        "{stages:?}"
    );
    for test in ["test1", "test2", "test3", "test4"] {
        let summary = arena_tests::summary(&out.join("seed_0").join(test)).unwrap();
        assert_eq!(summary.status, RunStatus::Completed);
        assert_eq!(summary.ticks_completed, 3000);
        assert_eq!(
            summary.metrics.as_ref().unwrap().segments.len(),
            10,
            "ten segments at any length"
        );
    }
    let plan: StudyPlan = arena_records::read_json(&out.join("study.json")).unwrap();
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(plan.quick);
    assert!(plan.choices.len() >= 10, "the open choices are listed");
    // The design is what the plan says: tests with the same draws (1-3) share every random
    // number of the seed — the world seed (spawn poses, noise) and each agent's seed (initial
    // weights, exploration and replay streams) — and test 4, a replicate, has its own.
    let world = |test: &str| {
        arena_tests::summary(&out.join("seed_0").join(test))
            .unwrap()
            .seed
    };
    let agent_seed = |test: &str, robot: usize| {
        let path = out.join(format!("seed_0/{test}/robot_{robot}/agent.json"));
        let record: arena_records::AgentRecord = arena_records::read_json(&path).unwrap();
        // The seed of the initial weights, as the agent reports having used it.
        let weights = record.hyperparameters["dqn"]["seed"].clone();
        assert!(weights.is_u64(), "{path:?}: {weights}");
        (record.options["seed"].clone(), weights)
    };
    assert_eq!(plan.name, "paper");
    for spec in &plan.variants {
        let shares = spec.draws == plan.variants[0].draws;
        assert_eq!(world(&spec.name) == world("test1"), shares, "{}", spec.name);
        for robot in 0..2 {
            assert_eq!(
                agent_seed(&spec.name, robot) == agent_seed("test1", robot),
                shares,
                "{} robot {robot}",
                spec.name
            );
        }
    }
    assert_eq!(
        plan.variants.iter().map(|t| t.draws).collect::<Vec<_>>(),
        [1, 1, 1, 4]
    );
    assert!(
        report.contains("test2 (vs test1) and test3 (vs test1) have their baseline's draws"),
        "{report}"
    );
    assert!(
        report.contains("test4 (vs test1) has draws of its own"),
        "{report}"
    );
    // Tests 3 and 4 repeat one configuration with different draws: they must differ.
    let t3 = std::fs::read(out.join("seed_0/test3/ticks.csv")).unwrap();
    let t4 = std::fs::read(out.join("seed_0/test4/ticks.csv")).unwrap();
    assert!(t3 != t4, "test 4 must not replay test 3");

    assert!(
        report.contains("NOT the paper"),
        "a quick report says so:\n{report}"
    );
    let figures: Vec<_> = std::fs::read_dir(out.join("figures"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert!(figures.len() >= 3, "{figures:?}");
    for figure in &figures {
        let bytes = std::fs::read(figure).unwrap();
        assert!(
            bytes.starts_with(b"\x89PNG\r\n\x1a\n"),
            "{} is not a PNG",
            figure.display()
        );
        let name = figure.file_name().unwrap().to_string_lossy().to_string();
        assert!(
            report.contains(&name),
            "{name} is not embedded in the report"
        );
    }

    // The same command again: nothing is redone.
    let mtime = |p: &std::path::Path| std::fs::metadata(p).unwrap().modified().unwrap();
    let before = [
        mtime(&out.join("seed_0/test1/ticks.csv")),
        mtime(&out.join("seed_0/lstm/test1-observed/robot_0.safetensors")),
    ];
    let mut second = paper(&out, "second");
    assert!(
        second.wait(Duration::from_secs(120)).unwrap().success(),
        "{}",
        second.log_text()
    );
    let after = [
        mtime(&out.join("seed_0/test1/ticks.csv")),
        mtime(&out.join("seed_0/lstm/test1-observed/robot_0.safetensors")),
    ];
    assert_eq!(before, after, "a finished stage was run again");
    let again = arena_records::read_json::<StagesFile>(&out.join("stages.json"))
        .unwrap()
        .stages;
    assert_eq!(again, stages, "stage records unchanged");
    assert!(
        second.log_text().contains("already done"),
        "{}",
        second.log_text()
    );
}

//! The paper's pipeline end to end with Rust agents: a DQN run recording histories, an LSTM
//! trained per robot on them, then DQN runs with LSTM anticipation — reproducible bit for bit.

use std::path::Path;
use std::time::Duration;

use arena_records::RunStatus;
use arena_tests::{summary, Launch, Proc};

/// The DQN `arena run` of this test (3000 ticks, seed 4) in `out`, with `extra` flags, started
/// (its log beside `out`).
fn dqn_run(out: &Path, extra: &[&str]) -> Proc {
    Launch::run()
        .policy("dqn")
        .ticks(3000)
        .seed(4)
        .quiet()
        .out(out)
        .args(extra)
        .name("arena")
        .start(&out.with_extension("log"))
        .unwrap()
}

fn finish(mut proc: Proc) {
    proc.expect_success(Duration::from_secs(300));
}

fn check_learning_run(dir: &Path, anticipating: bool) {
    let s = summary(dir).unwrap();
    assert_eq!(s.status, RunStatus::Completed, "{s:?}");
    assert_eq!(s.ticks_completed, 3000);
    assert_eq!(s.telemetry_rejected, 0, "{s:?}");
    for k in 0..2 {
        // Poses are noiseless by default: self-identification must be perfect.
        assert_eq!(s.self_identification[k].scored, 3000, "{s:?}");
        assert_eq!(s.self_identification[k].correct, 3000, "{s:?}");
    }
    let telemetry = std::fs::read_to_string(dir.join("telemetry.csv")).unwrap();
    let rows: Vec<Vec<&str>> = telemetry
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(rows.len(), 6000, "one telemetry row per tick and robot");
    // Columns: tick,robot,reward,cr,action,q_values,k_t,loss,self_index,self_correct,prediction
    let late: Vec<&Vec<&str>> = rows
        .iter()
        .filter(|r| r[0].parse::<u64>().unwrap() >= 2000)
        .collect();
    assert!(
        late.iter().all(|r| !r[2].is_empty() && !r[7].is_empty()),
        "reward and loss after the warm-up"
    );
    assert!(
        late.iter().all(|r| r[5].split(';').count() == 3),
        "three Q-values"
    );
    let with_cr = late
        .iter()
        .filter(|r| !r[3].is_empty() && !r[10].is_empty())
        .count();
    if anticipating {
        assert_eq!(
            with_cr,
            late.len(),
            "Cr and prediction once the history is full"
        );
    } else {
        assert_eq!(with_cr, 0);
    }
    let segments = std::fs::read_to_string(dir.join("segments.csv")).unwrap();
    assert_eq!(
        segments.lines().count(),
        1 + 2,
        "one (partial) segment per robot"
    );
}

#[test]
fn dqn_then_lstm_then_anticipation_reproducibly() {
    let tmp = tempfile::tempdir().unwrap();
    let base = tmp.path().join("base");
    finish(dqn_run(&base, &[]));
    check_learning_run(&base, false);
    for k in 0..2 {
        let history = base.join(format!("robot_{k}/history.csv"));
        let lines = std::fs::read_to_string(&history).unwrap().lines().count();
        assert_eq!(
            lines, 3001,
            "history of robot {k}: header + one row per tick"
        );
        let model = base.join(format!("robot_{k}/lstm.safetensors"));
        let out = Launch::agent_tool("train-lstm")
            .quiet()
            .epochs(3)
            .seed(1)
            .arg("--data")
            .arg(history.display().to_string())
            .out(&model)
            .output(Duration::from_secs(300))
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success(),
            "train-lstm failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(stdout.contains("test RMSE"), "{stdout}");
        let losses =
            std::fs::read_to_string(base.join(format!("robot_{k}/lstm.safetensors.losses.csv")))
                .unwrap();
        assert_eq!(losses.lines().count(), 1 + 3, "one loss row per epoch");
    }
    let model = format!("{}/robot_{{robot}}/lstm.safetensors", base.display());
    let extra = [
        "--anticipation",
        "lstm",
        "--model",
        &model,
        "--metric",
        "squared_euclidean",
    ];
    let (a, b) = (
        tmp.path().join("anticipation_a"),
        tmp.path().join("anticipation_b"),
    );
    let runs = [dqn_run(&a, &extra), dqn_run(&b, &extra)];
    for run in runs {
        finish(run);
    }
    check_learning_run(&a, true);
    for file in [
        "ticks.csv",
        "telemetry.csv",
        "segments.csv",
        "robot_0/history.csv",
        "robot_1/history.csv",
    ] {
        let (x, y) = (
            std::fs::read(a.join(file)).unwrap(),
            std::fs::read(b.join(file)).unwrap(),
        );
        assert!(
            x == y,
            "{file} differs between two runs with the same seeds"
        );
    }
    let base_ticks = std::fs::read(base.join("ticks.csv")).unwrap();
    assert!(
        base_ticks != std::fs::read(a.join("ticks.csv")).unwrap(),
        "anticipation changed nothing"
    );
}

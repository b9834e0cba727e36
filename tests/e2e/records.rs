//! Every record a real `arena paper` directory holds reads back with its `arena-records` type
//! and, written again by the same type, gives the very bytes on disk: the writers and the
//! readers share one declaration, and nothing is lost or reinterpreted in between.

use std::path::{Path, PathBuf};

use arena_records::{
    read_csv, read_json, write_json_atomic, AgentRecord, CsvRecord, EpochLoss, JsonRecord,
    LstmOutcome, RunSummary, SegmentRow, StagesFile, StudyPlan, TelemetryRow, TickRow,
};

/// Reads `path` as `T`, writes it again beside it and compares the bytes.
fn json_round_trip<T: JsonRecord>(path: &Path) -> T {
    let record: T =
        read_json(path).unwrap_or_else(|e| panic!("{} does not read back: {e}", path.display()));
    let copy = path.with_extension("copy.json");
    write_json_atomic(&copy, &record).unwrap();
    assert_eq!(
        std::fs::read_to_string(&copy).unwrap(),
        std::fs::read_to_string(path).unwrap(),
        "{} changes when written again",
        path.display()
    );
    std::fs::remove_file(copy).unwrap();
    record
}

/// Reads the CSV file at `path` as rows of `T` and writes them again: same bytes.
fn csv_round_trip<T: CsvRecord>(path: &Path) -> Vec<T> {
    let rows: Vec<T> = read_csv(path)
        .unwrap_or_else(|e| panic!("{} does not read back: {e}", path.display()))
        .unwrap_or_else(|| panic!("{} is missing", path.display()));
    let mut bytes = T::header().into_bytes();
    for row in &rows {
        row.write_csv(&mut bytes);
    }
    assert!(
        bytes == std::fs::read(path).unwrap(),
        "{} changes when written again",
        path.display()
    );
    rows
}

/// The LSTM directories (`lstm/<baseline>-<inputs>`) a seed of `plan` has.
fn lstm_groups(plan: &StudyPlan, seed: u64) -> Vec<String> {
    let mut groups: Vec<String> = plan
        .variants
        .iter()
        .filter(|v| v.seeds.contains(&seed))
        .filter_map(|v| v.lstm_dir())
        .collect();
    groups.sort();
    groups.dedup();
    groups
}

/// Checks every record of the study directory `out` (`arena study` or `arena paper`; two
/// robots).
pub fn every_record_round_trips(out: &Path) {
    let plan: StudyPlan = json_round_trip(&out.join("study.json"));
    let stages: StagesFile = json_round_trip(&out.join("stages.json"));
    let expected: usize = plan
        .seeds
        .iter()
        .map(|&s| {
            plan.variants
                .iter()
                .filter(|v| v.seeds.contains(&s))
                .count()
                + 2 * lstm_groups(&plan, s).len()
        })
        .sum();
    assert_eq!(stages.stages.len(), expected);
    for seed in &plan.seeds {
        let seed_dir = out.join(format!("seed_{seed}"));
        for test in plan.variants.iter().filter(|v| v.seeds.contains(seed)) {
            let run: PathBuf = seed_dir.join(&test.name);
            let summary: RunSummary = json_round_trip(&run.join("summary.json"));
            let robots = summary.robot_count;
            let ticks: Vec<TickRow> = csv_round_trip(&run.join("ticks.csv"));
            assert_eq!(ticks.len() as u64, summary.ticks_completed * robots as u64);
            let telemetry: Vec<TelemetryRow> = csv_round_trip(&run.join("telemetry.csv"));
            assert_eq!(
                telemetry.len(),
                ticks.len(),
                "the DQN agents report every tick"
            );
            assert!(
                telemetry
                    .iter()
                    .all(|r| r.telemetry.reward.is_some() || r.telemetry.tick == 0),
                "rewards from tick 1"
            );
            if test.uses_lstm() {
                assert!(telemetry.iter().any(|r| r.telemetry.prediction.is_some()));
            }
            if test.has_anticipation() {
                assert!(telemetry.iter().any(|r| r.telemetry.cr.is_some()));
            }
            // segments.csv is the per-robot view of the summary's segments, row for row.
            let segments: Vec<SegmentRow> = csv_round_trip(&run.join("segments.csv"));
            let metrics = summary
                .metrics
                .as_ref()
                .expect("a finished run has metrics");
            let from_summary: Vec<SegmentRow> =
                metrics.segments.iter().flat_map(SegmentRow::of).collect();
            assert_eq!(segments, from_summary, "{}", run.display());
            assert_eq!(
                metrics.optimum_segment,
                arena_records::optimum_segment(&metrics.segments).map(|i| i as u64)
            );
            for robot in 0..robots {
                let agent: AgentRecord =
                    json_round_trip(&run.join(format!("robot_{robot}/agent.json")));
                assert_eq!(agent.robot, robot);
                assert_eq!(agent.options["policy"], "dqn");
                assert_eq!(agent.options["turn_radps"], test.turn_radps);
                assert!(
                    !agent.hyperparameters.is_empty(),
                    "a learner lists its settings"
                );
            }
        }
        for (group, robot) in lstm_groups(&plan, *seed)
            .into_iter()
            .flat_map(|g| [(g.clone(), 0), (g, 1)])
        {
            let model = seed_dir.join(format!("{group}/robot_{robot}.safetensors"));
            let outcome: LstmOutcome = json_round_trip(&model.with_extension("json"));
            assert_eq!(outcome.settings.epochs, plan.lstm.epochs);
            let losses: Vec<EpochLoss> = csv_round_trip(&PathBuf::from(format!(
                "{}{}",
                model.display(),
                arena_records::LOSSES_FILE_SUFFIX
            )));
            assert_eq!(losses.len() as u64, outcome.epochs_run);
        }
    }
}

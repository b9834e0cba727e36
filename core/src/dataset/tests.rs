use std::f64::consts::PI;

use super::*;

fn row(tick: u64) -> HistoryRow {
    let t = tick as f64;
    HistoryRow::new(
        tick,
        0.25,
        0.15 * (t * 0.3).sin(),
        Pose2::new(0.5 + 0.01 * t, 0.7, 0.1 * t),
        Pose2::new(2.0, 1.0 + 0.001 * t, -0.2 * t),
    )
}

fn write(path: &Path, ticks: impl IntoIterator<Item = u64>) -> Vec<HistoryRow> {
    let mut w = HistoryWriter::create_with(path, 7).unwrap();
    let rows: Vec<HistoryRow> = ticks.into_iter().map(row).collect();
    for r in &rows {
        w.write_row(r).unwrap();
    }
    assert_eq!(w.finish().unwrap(), rows.len() as u64);
    rows
}

#[test]
fn round_trip_is_exact() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("history.csv");
    let mut rows = write(&path, 0..50);
    let mut odd = HistoryRow::new(1000, 1e-7, -123.456_79, Pose2::default(), Pose2::default());
    odd.features[7] = f32::MIN_POSITIVE;
    odd.features[6] = 0.1f32 + f32::EPSILON;
    let mut w = HistoryWriter::create(&path).unwrap();
    for r in rows.iter().chain([&odd]) {
        w.write_row(r).unwrap();
    }
    w.finish().unwrap();
    rows.push(odd);
    let back = read_history_report(&path).unwrap();
    assert_eq!(back.torn_rows, 0);
    assert_eq!(back.rows, rows); // bitwise, through PartialEq on f32
    let text = std::fs::read_to_string(&path).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(HISTORY_HEADER));
    assert!(lines.next().unwrap().starts_with("0,0.25,0,0.5,0.7,0,2,1,"));
}

#[test]
fn headings_are_wrapped_and_target_is_positions() {
    let r = HistoryRow::new(
        3,
        0.1,
        0.0,
        Pose2::new(1.0, 2.0, 3.0 * PI / 2.0),
        Pose2::new(0.3, 0.4, -PI),
    );
    assert!((r.features[4] + std::f32::consts::FRAC_PI_2).abs() < 1e-6);
    assert_eq!(r.features[7], std::f32::consts::PI);
    assert_eq!(r.target(), [1.0, 2.0, 0.3, 0.4]);
}

#[test]
fn flushes_every_n_rows_and_on_drop() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("h.csv");
    let mut w = HistoryWriter::create_with(&path, 3).unwrap();
    assert_eq!(read_history(&path).unwrap(), vec![]);
    for t in 0..4 {
        w.write_row(&row(t)).unwrap();
    }
    // Three rows flushed, the fourth still buffered.
    assert_eq!(read_history(&path).unwrap().len(), 3);
    assert_eq!(w.rows_written(), 4);
    drop(w);
    assert_eq!(read_history(&path).unwrap().len(), 4);
}

#[test]
fn writer_rejects_bad_rows() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("h.csv");
    let mut w = HistoryWriter::create(&path).unwrap();
    w.write_row(&row(5)).unwrap();
    assert!(matches!(
        w.write_row(&row(5)),
        Err(DatasetError::TickOrder {
            previous: 5,
            tick: 5,
            ..
        })
    ));
    let mut bad = row(6);
    bad.features[3] = f32::NAN;
    let err = w.write_row(&bad).unwrap_err();
    assert!(
        matches!(
            err,
            DatasetError::NonFinite {
                column: "self_y_m",
                tick: 6,
                ..
            }
        ),
        "{err}"
    );
    w.write_row(&row(6)).unwrap();
    w.finish().unwrap();
    assert_eq!(read_history(&path).unwrap(), vec![row(5), row(6)]);
}

#[test]
fn torn_last_line_is_skipped_and_counted() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("h.csv");
    let rows = write(&path, 0..10);
    let full = std::fs::read_to_string(&path).unwrap();
    // Cut inside the last row, at every possible byte.
    let last_start = full[..full.len() - 1].rfind('\n').unwrap() + 1;
    for cut in last_start + 1..full.len() {
        std::fs::write(&path, &full[..cut]).unwrap();
        let back = read_history_report(&path).unwrap();
        assert_eq!(back.rows, rows[..9], "cut at {cut}");
        assert_eq!(back.torn_rows, 1);
    }
    // Cut exactly after a newline: nothing torn.
    std::fs::write(&path, &full[..last_start]).unwrap();
    assert_eq!(read_history_report(&path).unwrap().torn_rows, 0);
}

#[test]
fn strict_errors_name_the_line() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("h.csv");
    let check = |text: &str, want_line: usize, want: &str| {
        std::fs::write(&path, text).unwrap();
        match read_history(&path) {
            Err(DatasetError::Row { line, message, .. }) => {
                assert_eq!(line, want_line, "{message}");
                assert!(message.contains(want), "{message}");
            }
            other => panic!("{text:?}: {other:?}"),
        }
    };
    let h = HISTORY_HEADER;
    check(
        &format!("{h}\n0,1,2,3,4,5,6,7,8\n1,1,2\n2,1,2,3,4,5,6,7,8\n"),
        3,
        "expected 9 fields, found 3",
    );
    check(
        &format!("{h}\n0,1,2,3,4,5,6,7,8\n1,1,2,3,x,5,6,7,8\n"),
        3,
        "self_y_m",
    );
    check(&format!("{h}\n-1,1,2,3,4,5,6,7,8\n"), 2, "tick");
    check(&format!("{h}\n0,1,2,3,4,NaN,6,7,8\n"), 2, "not finite");
    check(
        &format!("{h}\n4,1,2,3,4,5,6,7,8\n4,1,2,3,4,5,6,7,8\n"),
        3,
        "ticks must increase",
    );
    check(&format!("{h}\n\n"), 2, "expected 9 fields");
    // Header problems.
    for text in ["", "tick,v_mps", "tick,v\n0,1,2,3,4,5,6,7,8\n"] {
        std::fs::write(&path, text).unwrap();
        assert!(
            matches!(read_history(&path), Err(DatasetError::Header { .. })),
            "{text:?}"
        );
    }
    let missing = dir.path().join("missing.csv");
    let err = read_history(&missing).unwrap_err();
    assert!(matches!(err, DatasetError::Io { .. }));
    assert!(err.to_string().contains("missing.csv"));
    // CRLF files are accepted.
    std::fs::write(&path, format!("{h}\r\n0,1,2,3,4,5,6,7,8\r\n")).unwrap();
    assert_eq!(read_history(&path).unwrap().len(), 1);
}

#[test]
fn windows_never_span_a_gap() {
    // Ticks 0..=24 (25 rows), gap, 30..=50 (21 rows), gap, 60..=70 (11 rows).
    let rows: Vec<HistoryRow> = (0..25).chain(30..51).chain(60..71).map(row).collect();
    let starts = window_starts(&rows, WINDOW_LEN);
    let start_ticks: Vec<u64> = starts.iter().map(|&i| rows[i].tick).collect();
    assert_eq!(start_ticks, vec![0, 1, 2, 3, 4, 30]);
    let w = windows(&rows, WINDOW_LEN);
    assert_eq!(w.len(), 6);
    for win in &w {
        assert_eq!(win.input.len(), WINDOW_LEN);
        let first = rows.iter().position(|r| r.tick == win.start_tick).unwrap();
        for (k, features) in win.input.iter().enumerate() {
            assert_eq!(rows[first + k].tick, win.start_tick + k as u64);
            assert_eq!(*features, rows[first + k].features);
        }
        assert_eq!(win.target, row(win.start_tick + WINDOW_LEN as u64).target());
    }
    assert_eq!(windows(&rows, 1).len(), 24 + 20 + 10);
    assert!(windows(&rows, 0).is_empty());
    assert!(windows(&rows[..20], WINDOW_LEN).is_empty());
    assert_eq!(windows(&rows[..21], WINDOW_LEN).len(), 1);
}

/// Rows with distinct (v, ω) per tick: v = 0.01·tick, ω = −0.001·tick (exact in f32 as written).
fn distinct_rows(ticks: impl IntoIterator<Item = u64>) -> Vec<HistoryRow> {
    ticks
        .into_iter()
        .map(|t| {
            let mut r = row(t);
            r.features[0] = t as f32 * 0.01;
            r.features[1] = -(t as f32) * 0.001;
            r
        })
        .collect()
}

#[test]
fn action_conditioned_windows_shift_the_velocities() {
    // A gap after tick 29: windows never span it, in either kind.
    let rows = distinct_rows((0..30).chain(40..65));
    let observed = windows(&rows, 20);
    let action = action_conditioned_windows(&rows, 20);
    assert_eq!(observed.len(), 10 + 5);
    assert_eq!(action.len(), observed.len());
    assert_eq!(windows_for(&rows, 20, LstmInputs::Observed), observed);
    assert_eq!(windows_for(&rows, 20, LstmInputs::Action), action);
    for (o, a) in observed.iter().zip(&action) {
        assert_eq!((o.start_tick, o.target), (a.start_tick, a.target));
        let start = o.start_tick;
        for (j, (ro, ra)) in o.input.iter().zip(&a.input).enumerate() {
            // Positions and headings unchanged; (v, ω) of the next tick, exactly.
            assert_eq!(ro[2..], ra[2..]);
            let next = start + j as u64 + 1;
            assert_eq!(ra[0], next as f32 * 0.01, "window {start} row {j}");
            assert_eq!(ra[1], -(next as f32) * 0.001, "window {start} row {j}");
            assert_eq!(ro[0], (start + j as u64) as f32 * 0.01);
        }
    }
    // The first window after the gap starts at 40: its last row gets tick 60's velocity.
    let w = action.iter().find(|w| w.start_tick == 40).unwrap();
    assert_eq!(w.input[19][0], 60.0 * 0.01);
    assert_eq!(w.input[0][1], -41.0 * 0.001);
}

#[test]
fn condition_on_action_takes_the_command_last() {
    let rows = distinct_rows(0..20);
    let mut window: Vec<[f32; FEATURE_LEN]> = rows.iter().map(|r| r.features).collect();
    let original = window.clone();
    condition_on_action(&mut window, 0.25, -0.15);
    for j in 0..19 {
        assert_eq!(window[j][0], original[j + 1][0]);
        assert_eq!(window[j][1], original[j + 1][1]);
        assert_eq!(window[j][2..], original[j][2..]);
    }
    assert_eq!((window[19][0], window[19][1]), (0.25f32, -0.15f32));
    assert_eq!(window[19][2..], original[19][2..]);
    // Online conditioning with the target row's velocity is the training conditioning.
    let rows = distinct_rows(0..21);
    let mut online: Vec<[f32; FEATURE_LEN]> = rows[..20].iter().map(|r| r.features).collect();
    condition_on_action(
        &mut online,
        f64::from(rows[20].features[0]),
        f64::from(rows[20].features[1]),
    );
    assert_eq!(action_conditioned_windows(&rows, 20)[0].input, online);
    let mut empty: Vec<[f32; FEATURE_LEN]> = Vec::new();
    condition_on_action(&mut empty, 1.0, 1.0);
}

#[test]
fn lstm_inputs_strings() {
    for k in LstmInputs::ALL {
        assert_eq!(k.as_str().parse::<LstmInputs>(), Ok(k));
        assert_eq!(serde_json::to_string(&k).unwrap(), format!("\"{k}\""));
    }
    assert_eq!(LstmInputs::from_metadata(None), Ok(LstmInputs::Observed));
    assert_eq!(
        LstmInputs::from_metadata(Some("action")),
        Ok(LstmInputs::Action)
    );
    assert!(LstmInputs::from_metadata(Some("commanded")).is_err());
}

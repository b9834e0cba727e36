//! The CSV records of a run directory: one row type per file, its columns declared beside its
//! fields, written and parsed by the same code.
//!
//! Writers append whole lines, flushed together, so a killed writer leaves at worst one torn
//! last line (no final newline): [`read_csv`] skips it. Any other line that does not parse is an
//! error naming the file, the line and the column. Columns are found by name in the header, so
//! a reader accepts extra columns; a missing one is an error. Floats are written in Rust's
//! shortest round-trip form, empty cells are `None`, lists are `;`-separated.

use std::fmt::Display;
use std::io::Write;
use std::path::Path;
use std::str::FromStr;

use arena_protocol::telemetry::Telemetry;

use crate::RecordError;

/// Suffix of the per-epoch loss file beside an LSTM model (`robot_0.safetensors.losses.csv`).
pub const LOSSES_FILE_SUFFIX: &str = ".losses.csv";

/// A row of one CSV file.
pub trait CsvRecord: Sized {
    /// The columns, in the order [`CsvRecord::write_csv`] writes them.
    const COLUMNS: &'static [&'static str];
    /// Appends the row, newline included.
    fn write_csv(&self, out: &mut Vec<u8>);
    /// Parses a row from its cells, given in [`CsvRecord::COLUMNS`] order.
    fn parse(cells: &Cells<'_>) -> Result<Self, CellError>;
    /// The header line, newline included.
    fn header() -> String {
        Self::COLUMNS.join(",") + "\n"
    }
}

/// The cells of one line, in a record's column order.
pub struct Cells<'a> {
    cells: Vec<&'a str>,
}

/// A cell that did not parse: its column index in [`CsvRecord::COLUMNS`].
#[derive(Debug)]
pub struct CellError(usize);

impl<'a> Cells<'a> {
    /// The cell of column `i`, parsed.
    pub fn get<T: FromStr>(&self, i: usize) -> Result<T, CellError> {
        self.cells[i].parse().map_err(|_| CellError(i))
    }
    /// The cell of column `i`, parsed; empty is `None`.
    pub fn opt<T: FromStr>(&self, i: usize) -> Result<Option<T>, CellError> {
        match self.cells[i] {
            "" => Ok(None),
            s => s.parse().map(Some).map_err(|_| CellError(i)),
        }
    }
    /// The `;`-separated list of column `i`.
    pub fn list<T: FromStr>(&self, i: usize) -> Result<Vec<T>, CellError> {
        match self.cells[i] {
            "" => Ok(Vec::new()),
            s => s
                .split(';')
                .map(|x| x.parse().map_err(|_| CellError(i)))
                .collect(),
        }
    }
}

/// Reads every row of the CSV file at `path`; `Ok(None)` if the file does not exist.
pub fn read_csv<T: CsvRecord>(path: &Path) -> Result<Option<Vec<T>>, RecordError> {
    let text = match std::fs::read_to_string(path) {
        Ok(text) => text,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(RecordError::io(path, e)),
    };
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap_or_default().split(',').collect();
    let positions: Vec<usize> = T::COLUMNS
        .iter()
        .map(|&column| {
            header
                .iter()
                .position(|h| *h == column)
                .ok_or_else(|| RecordError::MissingColumn {
                    path: path.to_path_buf(),
                    column,
                })
        })
        .collect::<Result<_, _>>()?;
    let torn_last = !text.is_empty() && !text.ends_with('\n');
    let count = text.lines().count();
    let mut rows = Vec::with_capacity(count.saturating_sub(1));
    for (i, line) in lines.enumerate() {
        let line_number = i + 2;
        let fields: Vec<&str> = line.split(',').collect();
        let last = line_number == count;
        let row = if fields.len() < header.len() {
            Err(CellError(T::COLUMNS.len() - 1))
        } else {
            T::parse(&Cells {
                cells: positions.iter().map(|&p| fields[p]).collect(),
            })
        };
        match row {
            Ok(row) => rows.push(row),
            Err(_) if last && torn_last => break,
            Err(CellError(c)) => {
                return Err(RecordError::BadCell {
                    path: path.to_path_buf(),
                    line: line_number,
                    column: T::COLUMNS[c],
                    value: positions
                        .get(c)
                        .and_then(|&p| fields.get(p))
                        .unwrap_or(&"")
                        .to_string(),
                })
            }
        }
    }
    Ok(Some(rows))
}

fn opt<T: Display>(out: &mut Vec<u8>, value: &Option<T>) {
    if let Some(v) = value {
        let _ = write!(out, "{v}");
    }
}

fn list<T: Display>(out: &mut Vec<u8>, values: &[T]) {
    for (i, v) in values.iter().enumerate() {
        if i > 0 {
            out.push(b';');
        }
        let _ = write!(out, "{v}");
    }
}

/// What a robot met: another robot or a wall (`robot_<k>` or `wall` in the records).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Body {
    /// Robot k.
    Robot(usize),
    /// A wall of the arena.
    Wall,
}

impl Display for Body {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Body::Robot(k) => write!(f, "robot_{k}"),
            Body::Wall => f.write_str("wall"),
        }
    }
}

impl FromStr for Body {
    type Err = ();
    fn from_str(s: &str) -> Result<Self, ()> {
        match s {
            "wall" => Ok(Body::Wall),
            _ => s
                .strip_prefix("robot_")
                .and_then(|k| k.parse().ok())
                .map(Body::Robot)
                .ok_or(()),
        }
    }
}

/// The firmware reflex's state at a tick.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reflex {
    /// Driving as commanded.
    Drive,
    /// Stopped after a trigger.
    Stopped,
    /// Turning on the spot until the front is clear.
    Turning,
}

impl Display for Reflex {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Reflex::Drive => "drive",
            Reflex::Stopped => "stopped",
            Reflex::Turning => "turning",
        })
    }
}

impl FromStr for Reflex {
    type Err = ();
    fn from_str(s: &str) -> Result<Self, ()> {
        match s {
            "drive" => Ok(Reflex::Drive),
            "stopped" => Ok(Reflex::Stopped),
            "turning" => Ok(Reflex::Turning),
            _ => Err(()),
        }
    }
}

/// One row of `ticks.csv`: robot `robot`'s state observed at tick `tick`, the command applied at
/// that tick, and the events of the period `[tick, tick+1)`.
#[derive(Clone, Debug, PartialEq)]
pub struct TickRow {
    /// The tick.
    pub tick: u64,
    /// The robot.
    pub robot: usize,
    /// Position x in the arena frame.
    pub x_m: f64,
    /// Position y in the arena frame.
    pub y_m: f64,
    /// Heading, counter-clockwise from +x.
    pub heading_rad: f64,
    /// Commanded linear speed.
    pub cmd_linear_mps: f64,
    /// Commanded yaw rate.
    pub cmd_angular_radps: f64,
    /// Measured linear speed.
    pub linear_mps: f64,
    /// Measured yaw rate.
    pub angular_radps: f64,
    /// Noiseless minimum distance in the frontal zone.
    pub frontal_min_m: f64,
    /// The reflex's state.
    pub reflex: Reflex,
    /// What triggered the reflex during the period, if it triggered.
    pub reflex_trigger: Option<Body>,
    /// Contact onsets during the period.
    pub contacts: Vec<Body>,
    /// Smallest centre distance between two robots during the period (`inf` with one robot).
    pub min_robot_distance_m: f64,
}

impl CsvRecord for TickRow {
    const COLUMNS: &'static [&'static str] = &[
        "tick",
        "robot",
        "x_m",
        "y_m",
        "heading_rad",
        "cmd_linear_mps",
        "cmd_angular_radps",
        "linear_mps",
        "angular_radps",
        "frontal_min_m",
        "reflex",
        "reflex_trigger",
        "contacts",
        "min_robot_distance_m",
    ];

    fn write_csv(&self, out: &mut Vec<u8>) {
        let _ = write!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{},",
            self.tick,
            self.robot,
            self.x_m,
            self.y_m,
            self.heading_rad,
            self.cmd_linear_mps,
            self.cmd_angular_radps,
            self.linear_mps,
            self.angular_radps,
            self.frontal_min_m,
            self.reflex,
        );
        opt(out, &self.reflex_trigger);
        out.push(b',');
        list(out, &self.contacts);
        let _ = writeln!(out, ",{}", self.min_robot_distance_m);
    }

    fn parse(c: &Cells<'_>) -> Result<Self, CellError> {
        Ok(TickRow {
            tick: c.get(0)?,
            robot: c.get(1)?,
            x_m: c.get(2)?,
            y_m: c.get(3)?,
            heading_rad: c.get(4)?,
            cmd_linear_mps: c.get(5)?,
            cmd_angular_radps: c.get(6)?,
            linear_mps: c.get(7)?,
            angular_radps: c.get(8)?,
            frontal_min_m: c.get(9)?,
            reflex: c.get(10)?,
            reflex_trigger: c.opt(11)?,
            contacts: c.list(12)?,
            min_robot_distance_m: c.get(13)?,
        })
    }
}

/// One row of `telemetry.csv`: what robot `robot`'s agent reported for a tick, and whether its
/// self-identification was right (scored against the server's ground truth of the shuffle).
#[derive(Clone, Debug, PartialEq)]
pub struct TelemetryRow {
    /// The robot.
    pub robot: usize,
    /// What the agent sent (its `tick` is the row's tick).
    pub telemetry: Telemetry,
    /// Whether `telemetry.self_index` was the robot's own pose.
    pub self_correct: Option<bool>,
}

impl TelemetryRow {
    /// Appends the row of (`robot`, `telemetry`, `self_correct`) without building a
    /// [`TelemetryRow`]: the writer's hot path, the very bytes of [`CsvRecord::write_csv`].
    pub fn write_borrowed(
        out: &mut Vec<u8>,
        robot: usize,
        t: &Telemetry,
        self_correct: Option<bool>,
    ) {
        let _ = write!(out, "{},{},", t.tick, robot);
        opt(out, &t.reward);
        out.push(b',');
        opt(out, &t.cr);
        out.push(b',');
        opt(out, &t.action);
        out.push(b',');
        list(out, &t.q_values);
        out.push(b',');
        opt(out, &t.k_t);
        out.push(b',');
        opt(out, &t.loss);
        out.push(b',');
        opt(out, &t.self_index);
        out.push(b',');
        opt(out, &self_correct);
        out.push(b',');
        if let Some(p) = &t.prediction {
            list(out, p);
        }
        out.push(b'\n');
    }
}

impl CsvRecord for TelemetryRow {
    const COLUMNS: &'static [&'static str] = &[
        "tick",
        "robot",
        "reward",
        "cr",
        "action",
        "q_values",
        "k_t",
        "loss",
        "self_index",
        "self_correct",
        "prediction",
    ];

    fn write_csv(&self, out: &mut Vec<u8>) {
        TelemetryRow::write_borrowed(out, self.robot, &self.telemetry, self.self_correct);
    }

    fn parse(c: &Cells<'_>) -> Result<Self, CellError> {
        let prediction: Vec<f64> = c.list(10)?;
        let prediction = match prediction.len() {
            0 => None,
            4 => Some([prediction[0], prediction[1], prediction[2], prediction[3]]),
            _ => return Err(CellError(10)),
        };
        Ok(TelemetryRow {
            robot: c.get(1)?,
            telemetry: Telemetry {
                tick: c.get(0)?,
                reward: c.opt(2)?,
                cr: c.opt(3)?,
                action: c.opt(4)?,
                q_values: c.list(5)?,
                k_t: c.opt(6)?,
                loss: c.opt(7)?,
                self_index: c.opt(8)?,
                prediction,
            },
            self_correct: c.opt(9)?,
        })
    }
}

/// One row of `segments.csv`: one robot's numbers in one segment (the per-robot part of
/// [`crate::Segment`], flattened).
#[derive(Clone, Debug, PartialEq)]
pub struct SegmentRow {
    /// Segment index.
    pub segment: u64,
    /// First tick.
    pub start_tick: u64,
    /// One past the last tick.
    pub end_tick: u64,
    /// False for a last segment cut short.
    pub complete: bool,
    /// The robot.
    pub robot: usize,
    /// The robot's numbers.
    pub numbers: crate::RobotSegment,
}

impl SegmentRow {
    /// The rows of `segment`, one per robot.
    pub fn of(segment: &crate::Segment) -> Vec<SegmentRow> {
        segment
            .robots
            .iter()
            .enumerate()
            .map(|(robot, numbers)| SegmentRow {
                segment: segment.segment,
                start_tick: segment.start_tick,
                end_tick: segment.end_tick,
                complete: segment.complete,
                robot,
                numbers: numbers.clone(),
            })
            .collect()
    }
}

impl CsvRecord for SegmentRow {
    const COLUMNS: &'static [&'static str] = &[
        "segment",
        "start_tick",
        "end_tick",
        "complete",
        "robot",
        "collisions",
        "wall_triggers",
        "contacts",
        "reward_mean",
        "reward_std",
        "agent_reward_mean",
        "agent_reward_std",
        "agent_reward_count",
    ];

    fn write_csv(&self, out: &mut Vec<u8>) {
        let n = &self.numbers;
        let _ = write!(
            out,
            "{},{},{},{},{},{},{},{},",
            self.segment,
            self.start_tick,
            self.end_tick,
            self.complete,
            self.robot,
            n.collisions,
            n.wall_triggers,
            n.contacts
        );
        for v in [
            n.reward_mean,
            n.reward_std,
            n.agent_reward_mean,
            n.agent_reward_std,
        ] {
            opt(out, &v);
            out.push(b',');
        }
        let _ = writeln!(out, "{}", n.agent_reward_count);
    }

    fn parse(c: &Cells<'_>) -> Result<Self, CellError> {
        Ok(SegmentRow {
            segment: c.get(0)?,
            start_tick: c.get(1)?,
            end_tick: c.get(2)?,
            complete: c.get(3)?,
            robot: c.get(4)?,
            numbers: crate::RobotSegment {
                collisions: c.get(5)?,
                wall_triggers: c.get(6)?,
                contacts: c.get(7)?,
                reward_mean: c.opt(8)?,
                reward_std: c.opt(9)?,
                agent_reward_mean: c.opt(10)?,
                agent_reward_std: c.opt(11)?,
                agent_reward_count: c.get(12)?,
            },
        })
    }
}

/// Why an episode ended (`episodes.csv`'s `end`, docs/design.md §4.9).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum EpisodeEnd {
    /// Cut by the time limit `run.episode_ticks`: its last tick's observation said `truncated`
    /// (Gymnasium's `truncated`).
    Truncated,
    /// Ended by a `control/reset` query: its last tick's answer was not applied.
    Reset,
    /// The run ended during it (completed, stopped or failed: `summary.json` says which).
    RunEnd,
}

impl Display for EpisodeEnd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            EpisodeEnd::Truncated => "truncated",
            EpisodeEnd::Reset => "reset",
            EpisodeEnd::RunEnd => "run_end",
        })
    }
}

impl FromStr for EpisodeEnd {
    type Err = ();
    fn from_str(s: &str) -> Result<Self, ()> {
        match s {
            "truncated" => Ok(EpisodeEnd::Truncated),
            "reset" => Ok(EpisodeEnd::Reset),
            "run_end" => Ok(EpisodeEnd::RunEnd),
            _ => Err(()),
        }
    }
}

/// One row of `episodes.csv`: one episode of a run that has more than one, or fixed-length
/// ones (a continuing run without `control/reset` writes no such file). Every tick of
/// `ticks.csv` and `telemetry.csv` belongs to the episode whose `[first_tick, last_tick]`
/// holds it; episodes follow each other without a gap.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct EpisodeRow {
    /// Episode number, from 0 (the `episode` of its observations).
    pub episode: u32,
    /// The world seed it was spawned from (episode 0: the run's `sim.seed`).
    pub seed: u64,
    /// Its first tick: its first observation.
    pub first_tick: u64,
    /// Its last tick: its final observation, whose answer was not applied (the world then
    /// respawned) unless the run ended there.
    pub last_tick: u64,
    /// Why it ended.
    pub end: EpisodeEnd,
}

impl CsvRecord for EpisodeRow {
    const COLUMNS: &'static [&'static str] = &["episode", "seed", "first_tick", "last_tick", "end"];

    fn write_csv(&self, out: &mut Vec<u8>) {
        let _ = writeln!(
            out,
            "{},{},{},{},{}",
            self.episode, self.seed, self.first_tick, self.last_tick, self.end
        );
    }

    fn parse(c: &Cells<'_>) -> Result<Self, CellError> {
        Ok(EpisodeRow {
            episode: c.get(0)?,
            seed: c.get(1)?,
            first_tick: c.get(2)?,
            last_tick: c.get(3)?,
            end: c.get(4)?,
        })
    }
}

impl CsvRecord for crate::EpochLoss {
    const COLUMNS: &'static [&'static str] = &["epoch", "train_loss", "val_loss", "val_rmse_m"];

    fn write_csv(&self, out: &mut Vec<u8>) {
        let _ = write!(out, "{},{},", self.epoch, self.train_loss);
        opt(out, &self.val_loss);
        out.push(b',');
        opt(out, &self.val_rmse_m);
        out.push(b'\n');
    }

    fn parse(c: &Cells<'_>) -> Result<Self, CellError> {
        Ok(crate::EpochLoss {
            epoch: c.get(0)?,
            train_loss: c.get(1)?,
            val_loss: c.opt(2)?,
            val_rmse_m: c.opt(3)?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write_file<T: CsvRecord>(rows: &[T], tail: &str) -> tempfile::NamedTempFile {
        let mut bytes = T::header().into_bytes();
        for r in rows {
            r.write_csv(&mut bytes);
        }
        bytes.extend_from_slice(tail.as_bytes());
        let file = tempfile::NamedTempFile::new().unwrap();
        std::fs::write(file.path(), bytes).unwrap();
        file
    }

    fn tick_row(tick: u64) -> TickRow {
        TickRow {
            tick,
            robot: 1,
            x_m: 0.1 + tick as f64,
            y_m: 2.2,
            heading_rad: -3.0,
            cmd_linear_mps: 0.25,
            cmd_angular_radps: -0.15,
            linear_mps: 0.0,
            angular_radps: 1.0e-17,
            frontal_min_m: 0.2,
            reflex: Reflex::Stopped,
            reflex_trigger: Some(Body::Robot(0)),
            contacts: vec![Body::Wall, Body::Robot(0)],
            min_robot_distance_m: f64::INFINITY,
        }
    }

    #[test]
    fn rows_round_trip_and_a_torn_last_line_is_skipped() {
        let rows = vec![tick_row(0), tick_row(1)];
        let file = write_file(&rows, "2,1,0.5,");
        assert_eq!(read_csv::<TickRow>(file.path()).unwrap().unwrap(), rows);
    }

    #[test]
    fn a_bad_cell_names_the_file_line_and_column() {
        let file = write_file(&[tick_row(0)], "1,1,x,2,3,4,5,6,7,8,drive,,,1\n");
        let err = read_csv::<TickRow>(file.path()).unwrap_err().to_string();
        assert!(err.contains(":3: column `x_m`"), "{err}");
        assert!(err.contains(&file.path().display().to_string()), "{err}");
    }

    #[test]
    fn a_missing_column_is_named() {
        let file = tempfile::NamedTempFile::new().unwrap();
        std::fs::write(file.path(), "epoch,train_loss,val_loss\n1,0.5,0.4\n").unwrap();
        let err = read_csv::<crate::EpochLoss>(file.path())
            .unwrap_err()
            .to_string();
        assert!(err.contains("no `val_rmse_m` column"), "{err}");
    }

    #[test]
    fn telemetry_rows_round_trip() {
        let rows = vec![
            TelemetryRow {
                robot: 0,
                telemetry: Telemetry {
                    tick: 7,
                    reward: Some(-0.5),
                    cr: Some(0.2),
                    action: Some(2),
                    q_values: vec![0.1, -0.2, 0.3],
                    k_t: Some(2.0),
                    loss: None,
                    self_index: Some(1),
                    prediction: Some([1.0, 2.0, 3.0, 4.5]),
                },
                self_correct: Some(true),
            },
            TelemetryRow {
                robot: 1,
                telemetry: Telemetry {
                    tick: 7,
                    ..Telemetry::default()
                },
                self_correct: None,
            },
        ];
        let file = write_file(&rows, "");
        assert_eq!(
            read_csv::<TelemetryRow>(file.path()).unwrap().unwrap(),
            rows
        );
    }

    #[test]
    fn episode_rows_round_trip() {
        let rows = vec![
            EpisodeRow {
                episode: 0,
                seed: 5,
                first_tick: 0,
                last_tick: 9,
                end: EpisodeEnd::Truncated,
            },
            EpisodeRow {
                episode: 1,
                seed: u64::MAX,
                first_tick: 10,
                last_tick: 12,
                end: EpisodeEnd::Reset,
            },
            EpisodeRow {
                episode: 2,
                seed: 7,
                first_tick: 13,
                last_tick: 13,
                end: EpisodeEnd::RunEnd,
            },
        ];
        let file = write_file(&rows, "");
        assert_eq!(read_csv::<EpisodeRow>(file.path()).unwrap().unwrap(), rows);
        assert_eq!(
            EpisodeRow::header(),
            "episode,seed,first_tick,last_tick,end\n"
        );
        let bad = write_file(&rows[..1], "0,5,0,9,ended\n");
        let err = read_csv::<EpisodeRow>(bad.path()).unwrap_err().to_string();
        assert!(err.contains("end"), "{err}");
    }

    #[test]
    fn headers_are_the_declared_columns() {
        assert!(TickRow::header().starts_with("tick,robot,x_m,y_m,heading_rad,"));
        assert_eq!(
            SegmentRow::header(),
            "segment,start_tick,end_tick,complete,robot,collisions,wall_triggers,contacts,\
             reward_mean,reward_std,agent_reward_mean,agent_reward_std,agent_reward_count\n"
        );
    }
}

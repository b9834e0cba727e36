//! Where a lockstep tick's time goes, for the lockstep bench: each phase of the tick timed on the
//! wall clock, tick by tick, and its median over the run ([`TickBreakdown`]).
//!
//! Off unless asked for ([`super::Listening::profile_ticks`]): then one `Instant::now()` per
//! phase and tick, and one row of [`PHASES`] counters per tick kept in a buffer reserved for
//! the whole run up front. It reads the real clock, not the server's [`super::clock`], and
//! changes nothing the run does or records.

use std::time::Instant;

/// A phase of a tick, in the order the breakdown prints them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(super) enum Phase {
    /// `World::step` (or a respawn), which casts the lidar rays too.
    Physics,
    /// Building each robot's observation message from the world.
    Observation,
    /// Encoding the observations (CDR).
    Encoding,
    /// Handing the observations to the link (Zenoh's `put`).
    Publishing,
    /// `<arena>/truth` and its observation copies, and the watchers' counts.
    Truth,
    /// `ticks.csv`, `telemetry.csv`, the summary's counters and the periodic flush.
    Records,
    /// `run.mcap`: the tick's messages and the periodic flush.
    Mcap,
    /// The run metrics (`segments.csv`).
    Metrics,
    /// The rest of the tick's work: bookkeeping between the phases.
    Other,
    /// From publishing the tick's observations to having every robot's command: the agents'
    /// round trip, and the server's handling of what arrives meanwhile.
    Waiting,
}

/// The phases, in order.
pub(super) const PHASES: [Phase; 10] = [
    Phase::Physics,
    Phase::Observation,
    Phase::Encoding,
    Phase::Publishing,
    Phase::Truth,
    Phase::Records,
    Phase::Mcap,
    Phase::Metrics,
    Phase::Other,
    Phase::Waiting,
];

impl Phase {
    /// The phase's name in the breakdown.
    pub(super) fn name(self) -> &'static str {
        match self {
            Phase::Physics => "physics+lidar",
            Phase::Observation => "observation",
            Phase::Encoding => "encoding",
            Phase::Publishing => "publishing",
            Phase::Truth => "truth",
            Phase::Records => "records",
            Phase::Mcap => "mcap",
            Phase::Metrics => "metrics",
            Phase::Other => "other",
            Phase::Waiting => "waiting",
        }
    }
}

/// The per-tick timer: off (the default) or counting.
#[derive(Default)]
pub(super) struct Profile {
    /// Per tick, nanoseconds in each phase (indexed as [`PHASES`]); `None`: off.
    ticks: Option<Vec<[u32; PHASES.len()]>>,
    current: [u64; PHASES.len()],
    /// When the current tick's work began.
    tick_started: Option<Instant>,
}

impl Profile {
    /// Starts counting, with room for `ticks` ticks (no allocation while the run goes).
    pub(super) fn enable(&mut self, ticks: u64) {
        self.ticks = Some(Vec::with_capacity(usize::try_from(ticks).unwrap_or(0)));
    }

    /// Now, if counting: the start of a lap ([`Profile::lap`]).
    pub(super) fn start(&self) -> Option<Instant> {
        self.ticks.as_ref().map(|_| Instant::now())
    }

    /// Adds the time since `lap` to `phase` and starts the next lap.
    pub(super) fn lap(&mut self, phase: Phase, lap: &mut Option<Instant>) {
        if let Some(started) = lap {
            let now = Instant::now();
            self.current[phase as usize] += (now - *started).as_nanos() as u64;
            *started = now;
        }
    }

    /// The tick's work begins (the wait for its commands is over).
    pub(super) fn begin_tick(&mut self) {
        if self.ticks.is_some() {
            self.tick_started = Some(Instant::now());
        }
    }

    /// The tick's work is done: what was not counted in a phase is [`Phase::Other`]; the
    /// time until the next [`Profile::begin_tick`] will be [`Phase::Waiting`].
    pub(super) fn end_tick(&mut self) -> Option<Instant> {
        let started = self.tick_started.take()?;
        let now = Instant::now();
        let total = (now - started).as_nanos() as u64;
        let counted: u64 = self.current.iter().sum();
        self.current[Phase::Other as usize] += total.saturating_sub(counted);
        Some(now)
    }

    /// Closes the row of a tick: its phases, and `waiting` (the wait that preceded it).
    pub(super) fn push(&mut self, waited_ns: u64) {
        let Some(ticks) = &mut self.ticks else {
            return;
        };
        self.current[Phase::Waiting as usize] = waited_ns;
        let row = self.current.map(|ns| u32::try_from(ns).unwrap_or(u32::MAX));
        if ticks.len() < ticks.capacity() {
            ticks.push(row);
        }
        self.current = [0; PHASES.len()];
    }

    /// The medians over the ticks counted, or `None` when off.
    pub(super) fn breakdown(&self) -> Option<TickBreakdown> {
        let ticks = self.ticks.as_ref()?;
        let median = |values: &mut Vec<u32>| -> f64 {
            if values.is_empty() {
                return 0.0;
            }
            values.sort_unstable();
            f64::from(values[values.len() / 2]) / 1_000.0
        };
        let mean = |column: usize| -> f64 {
            let sum: u64 = ticks.iter().map(|row| u64::from(row[column])).sum();
            sum as f64 / ticks.len().max(1) as f64 / 1_000.0
        };
        let phases_us = PHASES
            .iter()
            .map(|&phase| {
                let mut values: Vec<u32> = ticks.iter().map(|row| row[phase as usize]).collect();
                (phase.name(), median(&mut values))
            })
            .collect();
        let means_us = PHASES.iter().map(|&phase| mean(phase as usize)).collect();
        let mut totals: Vec<u32> = ticks
            .iter()
            .map(|row| row.iter().fold(0u32, |a, &b| a.saturating_add(b)))
            .collect();
        let mut work: Vec<u32> = ticks
            .iter()
            .map(|row| {
                row[..Phase::Waiting as usize]
                    .iter()
                    .fold(0u32, |a, &b| a.saturating_add(b))
            })
            .collect();
        Some(TickBreakdown {
            ticks: ticks.len() as u64,
            phases_us,
            means_us,
            work_us: median(&mut work),
            total_us: median(&mut totals),
        })
    }
}

/// Where a lockstep run's ticks went: the median of each phase over the ticks, in µs.
#[derive(Clone, Debug, PartialEq)]
pub struct TickBreakdown {
    /// Ticks counted (every tick after the first, whose wait includes the agents attaching).
    pub ticks: u64,
    /// Each phase's name and median time per tick, µs, in the tick's order, `waiting` last.
    pub phases_us: Vec<(&'static str, f64)>,
    /// Each phase's mean time per tick, µs, in the order of `phases_us`: the means add up to
    /// the mean tick, whose inverse is the run's rate (a median misses the rare slow tick).
    pub means_us: Vec<f64>,
    /// Median of the server's own work per tick (every phase but `waiting`), µs.
    pub work_us: f64,
    /// Median of a whole tick (work and waiting), µs.
    pub total_us: f64,
}

impl std::fmt::Display for TickBreakdown {
    /// One line: each phase's median (and mean), the work's and the whole tick's medians.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for ((name, us), mean) in self.phases_us.iter().zip(&self.means_us) {
            write!(f, "{name} {us:.1} ({mean:.1})  ")?;
        }
        write!(
            f,
            "| work {:.1}  tick {:.1} µs (medians of {} ticks)",
            self.work_us, self.total_us, self.ticks
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_unused_profile_counts_nothing() {
        let mut profile = Profile::default();
        assert!(profile.start().is_none());
        profile.begin_tick();
        assert!(profile.end_tick().is_none());
        profile.push(5);
        assert_eq!(profile.breakdown(), None);
    }

    #[test]
    fn each_phase_is_the_median_of_its_ticks_and_the_rest_is_other() {
        let mut profile = Profile::default();
        profile.enable(3);
        for waited in [30_000, 10_000, 20_000] {
            profile.begin_tick();
            let mut lap = profile.start();
            std::thread::sleep(std::time::Duration::from_millis(2));
            profile.lap(Phase::Physics, &mut lap);
            profile.end_tick();
            profile.push(waited);
        }
        let b = profile.breakdown().unwrap();
        assert_eq!(b.ticks, 3);
        let names: Vec<_> = b.phases_us.iter().map(|(n, _)| *n).collect();
        assert_eq!(names.first(), Some(&"physics+lidar"));
        assert_eq!(b.phases_us.last(), Some(&("waiting", 20.0)));
        assert!(b.phases_us[0].1 >= 2_000.0, "{b}");
        assert_eq!(b.phases_us[1].1, 0.0, "observation: nothing counted");
        assert!(
            b.work_us >= b.phases_us[0].1 && b.total_us >= b.work_us + 10.0,
            "{b}"
        );
    }
}

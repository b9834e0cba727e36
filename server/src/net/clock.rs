//! The tick clock: when each tick is due, measured on an injectable [`TimeSource`].
//!
//! In lockstep a tick is due as soon as every robot has answered, so the clock has nothing to
//! say ([`TickClock::lockstep`]). In real time ([`TickClock::realtime`]) ticks follow a fixed
//! schedule one period apart:
//!
//! - The first tick's *deadline* is one period after [`TickClock::begin_tick`] is first called;
//!   each later tick's deadline is the previous one plus one period. A tick is decided (the world
//!   stepped with the commands received so far) at its deadline, so on-time ticks never drift:
//!   the work of a tick (step, publish, record) eats into the next period instead of delaying it.
//! - A tick is **late** when its deadline has already passed when it begins, i.e. when the
//!   previous tick's work (or the wait for it, if the process was descheduled) ran past the
//!   deadline the schedule gave this tick: its observations went out too late for any agent to
//!   answer in time. Work that ends exactly on the deadline is on time.
//! - After a late tick the schedule **slips, with no catch-up**: the late tick's deadline becomes
//!   one full period after the moment it began, and later ticks follow from there. Ticks are never
//!   skipped (the world never jumps) nor bunched (no burst of zero-length periods to regain the
//!   lost time); the run's wall time grows by the overruns instead. A stall of several periods
//!   counts as one late tick.
//! - [`TickClock::restart`] (after a pause) also starts a full period from now and is not late.
//!
//! The server waits for events in slices bounded by [`TickClock::time_left`]; a loop with nothing
//! else to do calls [`TickClock::wait`], which sleeps on the time source. Every other time the
//! loop measures (the agent timeout, the status period, the watchers' rate, wall times) is read
//! from the same source ([`TickClock::now`]). Tests drive a [`ManualClock`], whose time moves
//! only when told to.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{anyhow, Result};

use crate::config::{ClockMode, RunConfig};

/// Where the clock reads the time and how it sleeps.
pub trait TimeSource {
    /// The current instant.
    fn now(&self) -> Instant;
    /// Blocks until `deadline`; returns at once if it has already passed.
    fn sleep_until(&self, deadline: Instant);
}

/// A boxed time source is one: the loop holds its clock as a `Box<dyn TimeSource + Send>`
/// (the system clock in production, a [`ManualClock`] in its unit tests).
impl<T: TimeSource + ?Sized> TimeSource for Box<T> {
    fn now(&self) -> Instant {
        (**self).now()
    }

    fn sleep_until(&self, deadline: Instant) {
        (**self).sleep_until(deadline)
    }
}

/// The machine's monotonic clock ([`Instant::now`], [`std::thread::sleep`]).
#[derive(Clone, Copy, Debug, Default)]
pub struct SystemClock;

impl TimeSource for SystemClock {
    fn now(&self) -> Instant {
        Instant::now()
    }

    fn sleep_until(&self, deadline: Instant) {
        let left = deadline.saturating_duration_since(Instant::now());
        if !left.is_zero() {
            std::thread::sleep(left);
        }
    }
}

/// A clock for tests: time starts at the instant of [`ManualClock::new`] and moves only by
/// [`ManualClock::advance`] or by sleeping, which jumps straight to the deadline. Clones share
/// the same time, so a test keeps one handle while a [`TickClock`] owns another.
#[derive(Clone, Debug)]
pub struct ManualClock {
    origin: Instant,
    elapsed_nanos: Arc<AtomicU64>,
}

impl ManualClock {
    /// A clock at its origin.
    pub fn new() -> ManualClock {
        ManualClock {
            origin: Instant::now(),
            elapsed_nanos: Arc::new(AtomicU64::new(0)),
        }
    }

    /// Moves the time forward by `by` (work taking that long).
    pub fn advance(&self, by: Duration) {
        self.elapsed_nanos.fetch_add(nanos(by), Ordering::Relaxed);
    }

    /// Time since the origin.
    pub fn elapsed(&self) -> Duration {
        Duration::from_nanos(self.elapsed_nanos.load(Ordering::Relaxed))
    }
}

impl Default for ManualClock {
    fn default() -> Self {
        ManualClock::new()
    }
}

impl TimeSource for ManualClock {
    fn now(&self) -> Instant {
        self.origin + self.elapsed()
    }

    fn sleep_until(&self, deadline: Instant) {
        let target = nanos(deadline.saturating_duration_since(self.origin));
        self.elapsed_nanos.fetch_max(target, Ordering::Relaxed);
    }
}

/// Nanoseconds of `d`, saturating (u64 nanoseconds last 584 years).
fn nanos(d: Duration) -> u64 {
    u64::try_from(d.as_nanos()).unwrap_or(u64::MAX)
}

/// When ticks are due, and how many real-time ticks were late (see the module documentation for
/// the exact rules).
#[derive(Debug)]
pub struct TickClock<T: TimeSource = SystemClock> {
    time: T,
    /// `None` in lockstep.
    period: Option<Duration>,
    /// Deadline of the current tick; `None` before the first tick (and always in lockstep).
    deadline: Option<Instant>,
    late_ticks: u64,
}

impl<T: TimeSource> TickClock<T> {
    /// No pacing: every tick is due at once and none is ever late.
    pub fn lockstep(time: T) -> Self {
        TickClock {
            time,
            period: None,
            deadline: None,
            late_ticks: 0,
        }
    }

    /// Ticks one `period` apart on `time`.
    pub fn realtime(period: Duration, time: T) -> Self {
        TickClock {
            period: Some(period),
            ..TickClock::lockstep(time)
        }
    }

    /// The clock of a run: lockstep, or real time at `run.rate_hz` ticks per second. An error if
    /// the rate gives no representable period.
    pub fn for_run(run: &RunConfig, time: T) -> Result<Self> {
        match run.clock {
            ClockMode::Lockstep => Ok(TickClock::lockstep(time)),
            ClockMode::Realtime => {
                let period = Duration::try_from_secs_f64(1.0 / run.rate_hz)
                    .map_err(|e| anyhow!("run.rate_hz = {} gives no period: {e}", run.rate_hz))?;
                Ok(TickClock::realtime(period, time))
            }
        }
    }

    /// Starts the next tick (the first one, the first time) and sets its deadline. Returns how
    /// far past its deadline a late tick begins (`None` when on time, and always in lockstep).
    pub fn begin_tick(&mut self) -> Option<Duration> {
        let period = self.period?;
        let now = self.time.now();
        let Some(previous) = self.deadline else {
            self.deadline = Some(now + period);
            return None;
        };
        let deadline = previous + period;
        if deadline < now {
            self.late_ticks += 1;
            self.deadline = Some(now + period);
            Some(now - deadline)
        } else {
            self.deadline = Some(deadline);
            None
        }
    }

    /// Gives the current tick a full period from now (after a pause); not counted as late.
    pub fn restart(&mut self) {
        if let Some(period) = self.period {
            self.deadline = Some(self.time.now() + period);
        }
    }

    /// Time until the current tick is due; zero when it is (always, in lockstep or before the
    /// first tick).
    pub fn time_left(&self) -> Duration {
        match self.deadline {
            Some(deadline) => deadline.saturating_duration_since(self.time.now()),
            None => Duration::ZERO,
        }
    }

    /// Sleeps on the time source until the current tick is due (at once in lockstep).
    pub fn wait(&self) {
        if let Some(deadline) = self.deadline {
            self.time.sleep_until(deadline);
        }
    }

    /// The current instant on the clock's time source: every time the loop measures (the
    /// agent timeout, the status period, the run's wall time) is read here.
    pub fn now(&self) -> Instant {
        self.time.now()
    }

    /// The current tick's deadline (`None` in lockstep and before the first tick).
    pub fn deadline(&self) -> Option<Instant> {
        self.deadline
    }

    /// The period between ticks (`None` in lockstep).
    pub fn period(&self) -> Option<Duration> {
        self.period
    }

    /// Late ticks so far.
    pub fn late_ticks(&self) -> u64 {
        self.late_ticks
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PERIOD: Duration = Duration::from_millis(100);

    fn ms(n: u64) -> Duration {
        Duration::from_millis(n)
    }

    /// Runs one tick per entry of `work_ms` the way the real-time loop does: begin the tick,
    /// wait for its deadline in slices of at most 7 ms (the server handles events in between),
    /// note when it is decided, then spend the tick's work. Returns each tick's decision time
    /// (since the manual clock's origin) and whether it was late.
    fn run(clock: &mut TickClock<ManualClock>, work_ms: &[u64]) -> Vec<(Duration, bool)> {
        let time = clock.time.clone();
        work_ms
            .iter()
            .map(|&work| {
                let late = clock.begin_tick().is_some();
                for _ in 0..1_000 {
                    let left = clock.time_left();
                    if left.is_zero() {
                        break;
                    }
                    time.advance(left.min(ms(7)));
                }
                assert!(clock.time_left().is_zero(), "the wait is bounded");
                let decided = time.elapsed();
                time.advance(ms(work));
                (decided, late)
            })
            .collect()
    }

    #[test]
    fn on_time_ticks_are_decided_one_period_apart_without_drift() {
        let time = ManualClock::new();
        let mut clock = TickClock::realtime(PERIOD, time.clone());
        let ticks = run(&mut clock, &[30; 10]);
        for (n, &(decided, late)) in ticks.iter().enumerate() {
            assert_eq!(decided, PERIOD * (n as u32 + 1), "tick {n}");
            assert!(!late, "tick {n}");
        }
        assert_eq!(clock.late_ticks(), 0);
        // The work ate into the next period, it did not push its deadline back.
        clock.begin_tick();
        assert_eq!(clock.time_left(), PERIOD - ms(30));
    }

    #[test]
    fn work_that_ends_exactly_on_the_next_deadline_is_on_time() {
        let time = ManualClock::new();
        let mut clock = TickClock::realtime(PERIOD, time);
        let ticks = run(&mut clock, &[100, 100, 100]);
        let decided: Vec<_> = ticks.iter().map(|t| t.0).collect();
        assert_eq!(decided, [ms(100), ms(200), ms(300)]);
        assert_eq!(clock.late_ticks(), 0);
    }

    #[test]
    fn one_overrun_is_counted_once_and_the_schedule_slips_without_catch_up() {
        let time = ManualClock::new();
        let mut clock = TickClock::realtime(PERIOD, time.clone());
        // Tick 1 is decided at 200 ms and its work ends at 450 ms, past tick 2's deadline (300).
        let ticks = run(&mut clock, &[10, 250, 10, 10]);
        assert_eq!(
            ticks,
            [
                (ms(100), false),
                (ms(200), false),
                // Tick 2 begins late, 150 ms past its deadline, and still gets a full period.
                (ms(550), true),
                // Then the schedule follows from there: no burst to regain the lost time.
                (ms(650), false),
            ]
        );
        assert_eq!(clock.late_ticks(), 1);
    }

    #[test]
    fn a_late_tick_reports_its_overrun_and_gets_a_full_period() {
        let time = ManualClock::new();
        let mut clock = TickClock::realtime(PERIOD, time.clone());
        assert_eq!(clock.begin_tick(), None);
        clock.wait();
        assert_eq!(time.elapsed(), ms(100));
        time.advance(ms(230));
        assert_eq!(
            clock.begin_tick(),
            Some(ms(130)),
            "deadline was 200 ms, now 330 ms"
        );
        assert_eq!(clock.time_left(), PERIOD);
        assert_eq!(clock.deadline(), Some(time.now() + PERIOD));
    }

    #[test]
    fn a_stall_of_many_periods_is_one_late_tick_and_no_tick_is_skipped() {
        let time = ManualClock::new();
        let mut clock = TickClock::realtime(PERIOD, time);
        let ticks = run(&mut clock, &[10, 1_000, 10, 10]);
        let decided: Vec<_> = ticks.iter().map(|t| t.0).collect();
        assert_eq!(decided, [ms(100), ms(200), ms(1_300), ms(1_400)]);
        assert_eq!(clock.late_ticks(), 1);
    }

    #[test]
    fn restart_after_a_pause_gives_a_full_period_and_is_not_late() {
        let time = ManualClock::new();
        let mut clock = TickClock::realtime(PERIOD, time.clone());
        clock.begin_tick();
        time.advance(ms(5_000)); // paused for 5 s
        clock.restart();
        assert_eq!(clock.time_left(), PERIOD);
        clock.wait();
        assert_eq!(time.elapsed(), ms(5_100));
        assert_eq!(
            run(&mut clock, &[10, 10]),
            [(ms(5_200), false), (ms(5_300), false)]
        );
        assert_eq!(clock.late_ticks(), 0);
    }

    #[test]
    fn lockstep_neither_paces_nor_counts_late_ticks() {
        let time = ManualClock::new();
        let mut clock = TickClock::lockstep(time.clone());
        assert_eq!(clock.period(), None);
        for _ in 0..5 {
            assert_eq!(clock.begin_tick(), None);
            assert_eq!(clock.time_left(), Duration::ZERO);
            clock.wait();
            time.advance(ms(10_000)); // however slow a tick is
        }
        assert_eq!(time.elapsed(), ms(50_000), "waiting took no time");
        assert_eq!(clock.deadline(), None);
        assert_eq!(clock.late_ticks(), 0);
    }

    #[test]
    fn a_manual_clock_sleeps_forward_only() {
        let time = ManualClock::new();
        time.advance(ms(50));
        time.sleep_until(time.now() - ms(20));
        assert_eq!(
            time.elapsed(),
            ms(50),
            "a past deadline does not move the time back"
        );
        time.sleep_until(time.now() + ms(20));
        assert_eq!(time.elapsed(), ms(70));
        let other = time.clone();
        other.advance(ms(1));
        assert_eq!(time.elapsed(), ms(71), "clones share the time");
    }

    #[test]
    fn the_system_clock_never_wakes_before_the_deadline() {
        let mut clock = TickClock::realtime(ms(20), SystemClock);
        let started = Instant::now();
        for _ in 0..3 {
            clock.begin_tick();
            clock.wait();
            assert!(clock.time_left().is_zero());
        }
        // Three deadlines 20 ms apart; only a lower bound, since a busy machine may sleep longer.
        assert!(started.elapsed() >= ms(60), "{:?}", started.elapsed());
        SystemClock.sleep_until(started); // in the past: returns at once
    }

    #[test]
    fn a_run_gets_the_clock_of_its_mode() {
        let mut run = RunConfig::default();
        assert_eq!(
            TickClock::for_run(&run, SystemClock).unwrap().period(),
            None
        );
        run.clock = ClockMode::Realtime;
        run.rate_hz = 40.0;
        let clock = TickClock::for_run(&run, SystemClock).unwrap();
        assert_eq!(clock.period(), Some(ms(25)));
        run.rate_hz = 1e-300;
        let err = TickClock::for_run(&run, SystemClock)
            .unwrap_err()
            .to_string();
        assert!(err.contains("rate_hz"), "{err}");
    }
}

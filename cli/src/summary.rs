//! What `serve` and `run` print when a run ends: its counters, its segments and where its
//! records are.

use arena_server::net::Outcome;

/// Prints `outcome` on standard output.
pub fn print(outcome: &Outcome) {
    let s = &outcome.summary;
    println!(
        "{}: {} ticks in {:.1} s ({:.0} ticks/s); collisions (robot-caused reflex triggers): {}, \
         wall triggers: {}, contacts robot-robot/robot-wall: {}/{}, rejected commands: {}",
        s.status,
        s.ticks_completed,
        s.wall_secs,
        s.ticks_per_sec,
        s.events.reflex_triggers_robot,
        s.events.reflex_triggers_wall,
        s.events.contacts_robot_robot,
        s.events.contacts_robot_wall,
        s.rejected_total
    );
    if let Some(m) = &s.metrics {
        let fmt = |v: Option<f64>| v.map(|x| format!("{x:+.3}")).unwrap_or_else(|| "-".into());
        println!("segment  ticks            collisions  per robot: collisions / reward mean ± std (agent's)");
        for seg in &m.segments {
            let robots: Vec<String> = seg
                .robots
                .iter()
                .map(|r| {
                    let (mean, std, _) = r.reward();
                    format!(
                        "{} / {} ± {}",
                        r.collisions,
                        fmt(mean),
                        fmt(std).trim_start_matches('+')
                    )
                })
                .collect();
            println!(
                "{:>7}{} {:>6}..{:<8} {:>10}  {}",
                seg.segment,
                if m.optimum_segment == Some(seg.segment) {
                    "*"
                } else {
                    " "
                },
                seg.start_tick,
                seg.end_tick,
                seg.collisions,
                robots.join("   ")
            );
        }
        match m.window.collisions {
            Some(c) => println!(
                "collisions from tick {} to {}: {c}  (* = optimum segment)",
                m.window.start_tick, m.window.end_tick
            ),
            None => println!(
                "collisions from tick {}: none recorded (the run ended at tick {})  (* = optimum segment)",
                m.window.start_tick, m.window.end_tick
            ),
        }
    }
    let ids: Vec<String> = s
        .self_identification
        .iter()
        .enumerate()
        .filter(|(_, id)| id.scored > 0)
        .map(|(k, id)| {
            format!(
                "robot {k} {:.2} %",
                100.0 * id.correct as f64 / id.scored as f64
            )
        })
        .collect();
    if !ids.is_empty() {
        println!("self-identification accuracy: {}", ids.join(", "));
    }
    println!("records: {}", outcome.dir.display());
}

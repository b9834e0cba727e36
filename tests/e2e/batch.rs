//! The batched in-process mode (arena-step's `Batch`) against a real lockstep `arena serve`: the
//! same seed, episode length and actions give the same observations — poses, scans, odometry,
//! episode flags — and so the same rewards, bit for bit.

use std::collections::BTreeMap;
use std::time::Duration;

use arena_agent_rs::policy::{Policy, RandomTurns};
use arena_core::RewardConfig;
use arena_protocol::cdr::CdrMessage;
use arena_protocol::msg::{LaserScan, Odometry, PoseArray};
use arena_records::{read_csv, TickRow};
use arena_sim::{Command, SimConfig};
use arena_step::{Batch, BatchConfig};
use arena_tests::{Launch, LOOPBACK_ANY_PORT};

const SEED: u64 = 11;
const TICKS: u64 = 30;
const EPISODE_TICKS: u64 = 10;
const SPEED_MPS: f64 = 0.25;
const TURN_RADPS: f64 = 0.5;

/// The agents' seeds: robot r's random policy is seeded `AGENT_SEED + r`.
const AGENT_SEED: u64 = 100;

#[test]
fn the_batch_agrees_with_a_lockstep_server_bit_for_bit() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let mut server = Launch::serve()
        .listen(LOOPBACK_ANY_PORT)
        .ticks(TICKS)
        .seed(SEED)
        .episode_ticks(EPISODE_TICKS)
        .out(&out)
        .start(&tmp.path().join("server.log"))
        .unwrap();
    let endpoint = server
        .listening_endpoints(Duration::from_secs(30))
        .unwrap()
        .remove(0);
    let mut agents: Vec<_> = (0..2)
        .map(|robot| {
            Launch::random_agent(robot, AGENT_SEED + robot as u64, &endpoint)
                .args(["--speed-mps", &SPEED_MPS.to_string()])
                .args(["--turn-radps", &TURN_RADPS.to_string()])
                .start(&tmp.path().join(format!("agent_{robot}.log")))
                .unwrap()
        })
        .collect();
    let status = server.wait(Duration::from_secs(120)).unwrap();
    assert!(status.success(), "server failed: {}", server.log_text());
    for agent in &mut agents {
        let status = agent.wait(Duration::from_secs(20)).unwrap();
        assert!(
            status.success(),
            "{} failed: {}",
            agent.name,
            agent.log_text()
        );
    }

    // The server's observations, from run.mcap: (tick, topic) → message bytes.
    let bytes = std::fs::read(out.join("run.mcap")).unwrap();
    let mut recorded: BTreeMap<(u64, String), Vec<u8>> = BTreeMap::new();
    for message in mcap::MessageStream::new(&bytes).unwrap() {
        let m = message.unwrap();
        recorded.insert(
            (u64::from(m.sequence), m.channel.topic.clone()),
            m.data.to_vec(),
        );
    }
    let rows: Vec<TickRow> = read_csv(&out.join("ticks.csv")).unwrap().unwrap();

    // The batch: another arena first (seed 5), so that the one compared runs on the second of
    // two threads beside an independent arena.
    let mut batch = Batch::new(
        BatchConfig::new(SimConfig::default(), EPISODE_TICKS),
        &[5, SEED],
        2,
    )
    .unwrap();
    let mut policies: Vec<RandomTurns> = (0..4)
        .map(|row| RandomTurns::with_turn(SPEED_MPS, TURN_RADPS, AGENT_SEED + row % 2))
        .collect();
    let reward = RewardConfig::default();
    let mut respawns = 0;
    for tick in 0..TICKS {
        let arena = batch.arena(1);
        assert_eq!(arena.world().tick(), tick);
        for robot in 0..2 {
            let obs = arena.observation(robot);
            let topic = |what: &str| (tick, format!("/robot_{robot}/{what}"));
            let scan = LaserScan::decode(&recorded[&topic("scan")]).unwrap();
            let odom = Odometry::decode(&recorded[&topic("odom")]).unwrap();
            let poses = PoseArray::decode(&recorded[&topic("poses")]).unwrap();
            assert_eq!(
                (obs.scan.encode(), obs.odom.encode(), obs.poses.encode()),
                (scan.encode(), odom.encode(), poses.encode()),
                "tick {tick}, robot {robot}: the observation differs"
            );
            let row = rows
                .iter()
                .find(|r| (r.tick, r.robot) == (tick, robot))
                .unwrap();
            let truth = arena.world().truth(robot).pose;
            assert_eq!(
                (
                    truth.x_m.to_bits(),
                    truth.y_m.to_bits(),
                    truth.heading_rad.to_bits()
                ),
                (
                    row.x_m.to_bits(),
                    row.y_m.to_bits(),
                    row.heading_rad.to_bits()
                ),
                "tick {tick}, robot {robot}: the ground-truth pose differs"
            );
            assert_eq!(
                obs.truncated,
                (tick + 1) % EPISODE_TICKS == 0,
                "tick {tick}: the final observation of an episode says truncated"
            );
            if tick > 0 {
                // The reward of the action of tick − 1, from this tick's recorded scan; none
                // (0) at the first tick of an episode, after a respawn.
                let expected = if tick % EPISODE_TICKS == 0 {
                    0.0
                } else {
                    reward.reward_for_scan(&scan.ranges)
                };
                assert_eq!(
                    batch.rewards()[2 + robot].to_bits(),
                    expected.to_bits(),
                    "tick {tick}, robot {robot}: the reward differs"
                );
            }
        }
        let mut commands = Vec::new();
        for (row, policy) in policies.iter_mut().enumerate() {
            let obs = batch.arena(row / 2).observation(row % 2);
            let action = policy.decide(obs).unwrap().action;
            commands.push(Command {
                linear_mps: action.linear_mps,
                angular_radps: action.angular_radps,
            });
        }
        // The commands the server recorded are those the batch applies.
        for robot in 0..2 {
            let row = rows
                .iter()
                .find(|r| (r.tick, r.robot) == (tick, robot))
                .unwrap();
            assert_eq!(
                (row.cmd_linear_mps, row.cmd_angular_radps),
                (
                    commands[2 + robot].linear_mps,
                    commands[2 + robot].angular_radps
                ),
                "tick {tick}, robot {robot}"
            );
        }
        let episode = batch.arena(1).episode().0;
        if tick + 1 < TICKS {
            batch.step(&commands).unwrap();
            respawns += u32::from(batch.arena(1).episode().0 != episode);
        }
    }
    assert_eq!(respawns, 2, "two episode boundaries in 30 ticks of 10");
    // The robots moved and turned: the comparison is not of a standing world.
    let turns: Vec<f64> = rows.iter().map(|r| r.cmd_angular_radps).collect();
    assert!(turns.contains(&TURN_RADPS) && turns.contains(&-TURN_RADPS));
}

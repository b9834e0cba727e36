//! `agent-tick-bench OBS_FILE LSTM_MODEL [WARMUP_TICKS]`: the Rust agent's per-tick compute on
//! recorded observations (`[u32 LE length][CDR bytes]` records, one robot's ticks in order), the
//! same inputs `agent-py/bench/bench_agent.py` gives the Python agent. Prints one JSON object of
//! medians in µs: the whole tick (`Learner::decide` with LSTM anticipation, training every tick
//! after a 32-transition warm-up) and its parts (core, act, train, LSTM inference).

use std::time::Instant;

use arena_agent_rs::learner::{Learner, LearnerConfig};
use arena_agent_rs::policy::Policy;
use arena_core::{
    build_state, nearest_other, AnticipationConfig, BoltzmannPolicy, HistoryRow, IdentifyConfig,
    Pose2, ReplayBuffer, RewardConfig, RollingHistory, SelfIdentifier, StateConfig,
};
use arena_nn::{Dqn, DqnConfig, DqnSample, LstmPredictor, Window, WINDOW};
use arena_protocol::msg::{Observation, Pose};
use arena_protocol::CdrMessage;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn pose2(p: &Pose) -> Pose2 {
    Pose2::new(p.position.x, p.position.y, p.orientation.yaw_rad())
}

fn us(start: Instant) -> f64 {
    start.elapsed().as_secs_f64() * 1e6
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        eprintln!("usage: agent-tick-bench OBS_FILE LSTM_MODEL [WARMUP_TICKS]");
        std::process::exit(2);
    }
    let bytes = std::fs::read(&args[1]).expect("read the observation file");
    let warmup: usize = args
        .get(3)
        .map_or(100, |s| s.parse().expect("WARMUP_TICKS"));
    let mut observations = Vec::new();
    let mut at = 0;
    while at + 4 <= bytes.len() {
        let n = u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap()) as usize;
        observations.push(Observation::decode(&bytes[at + 4..at + 4 + n]).expect("decode"));
        at += 4 + n;
    }

    // The whole tick, as the agent runs it.
    let mut learner = Learner::new(LearnerConfig {
        seed: 1,
        warmup_steps: 32,
        model: Some(args[2].clone().into()),
        ..LearnerConfig::default()
    })
    .expect("learner");
    let mut tick_us = Vec::new();
    for (i, obs) in observations.iter().enumerate() {
        let start = Instant::now();
        let d = Policy::decide(&mut learner, obs).expect("decide");
        std::hint::black_box(d);
        if i >= warmup {
            tick_us.push(us(start));
        }
    }

    // Its parts, on the same observations.
    let lstm = LstmPredictor::load(&args[2]).expect("lstm");
    let mut dqn = Dqn::new(DqnConfig::default()).expect("dqn");
    let mut identifier = SelfIdentifier::new(IdentifyConfig::default());
    let (state_config, reward_config) = (StateConfig::default(), RewardConfig::default());
    let boltzmann = BoltzmannPolicy::default();
    let anticipation = AnticipationConfig::default();
    let mut replay = ReplayBuffer::new(10_000).unwrap();
    let mut history = RollingHistory::new(WINDOW);
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut previous = None;
    let (mut core_us, mut act_us, mut train_us, mut lstm_us) = (vec![], vec![], vec![], vec![]);
    for (i, obs) in observations.iter().enumerate() {
        let start = Instant::now();
        let scan = &obs.scan.ranges;
        let poses: Vec<Pose2> = obs.poses.poses.iter().map(pose2).collect();
        let me = identifier
            .identify(pose2(&obs.odom.pose.pose), scan, &poses)
            .expect("identify");
        let twist = &obs.odom.twist.twist;
        let state =
            build_state(&state_config, twist.linear.x, scan, &poses, me.self_index).expect("state");
        let other = nearest_other(&poses, me.self_index).map_or(me.self_pose, |j| poses[j]);
        history.push(&HistoryRow::new(
            obs.tick,
            twist.linear.x,
            twist.angular.z,
            me.self_pose,
            other,
        ));
        let reward = reward_config.reward_for_scan(scan);
        let core = us(start);
        let start = Instant::now();
        let window: Option<Window> = history.window().map(|w| w.try_into().unwrap());
        let cr = window.map_or(0.0, |w| anticipation.cr_from_prediction(lstm.predict(&w)));
        let lstm_t = us(start);
        let start = Instant::now();
        if let Some((s, a)) = previous {
            replay.push(DqnSample {
                state: s,
                action: a,
                reward: reward as f32,
                cr: cr as f32,
                next_state: state,
            });
        }
        let train_t = if replay.len() >= 32 {
            let batch = replay.sample(32, &mut rng);
            dqn.train_step(&batch).expect("train");
            Some(us(start))
        } else {
            None
        };
        let start = Instant::now();
        let q = dqn.q_values(&state);
        let choice = boltzmann.choose(&q, i as u64, &mut rng);
        let act = us(start);
        previous = Some((state, choice.action));
        if i >= warmup {
            core_us.push(core);
            act_us.push(act);
            lstm_us.push(lstm_t);
            if let Some(t) = train_t {
                train_us.push(t);
            }
        }
    }
    println!(
        "{{\"ticks\": {}, \"tick_us\": {:.2}, \"core_us\": {:.2}, \"act_us\": {:.2}, \
         \"train_us\": {:.2}, \"lstm_us\": {:.2}}}",
        tick_us.len(),
        median(tick_us),
        median(core_us),
        median(act_us),
        median(train_us),
        median(lstm_us)
    );
}

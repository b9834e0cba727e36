//! The paper's learning agent: DQN with a Boltzmann policy, optionally with the LSTM
//! anticipation term Cr in its Bellman target. Everything that is not a neural network comes
//! from `arena-core` (shared with the Python agent); the networks from `arena-nn`.
//!
//! One tick, for observation t:
//! observe → identify self → state s_t → reward R_t (of a_{t−1}, from this scan) → history row →
//! (anticipation with a full 20-step history) predict positions at t+1 → Cr_t → store
//! (s_{t−1}, a_{t−1}, R_t, Cr_t, s_t) → one training step after the warm-up → act a_t.
//!
//! That is the default variant (`lstm` + `previous_action`). The others
//! (`arena_core::anticipation`'s table): `hindsight` takes Cr from this tick's observed positions
//! instead of a prediction; `chosen_action` credits the Cr to the transition of the action it is
//! about — with `lstm`, predicted after a_t is chosen from the window conditioned on a_t. The
//! shared `arena_core::CrLedger` decides which transition is stored when and with which Cr; a
//! training step follows every transition stored.

use std::collections::BTreeMap;
use std::path::PathBuf;

use anyhow::{Context, Result};
use arena_core::{
    build_state, condition_on_action, derive_seed, AnticipationConfig, BoltzmannPolicy, CrCredit,
    CrLedger, CrSource, HistoryRow, HistoryWriter, IdentifyConfig, LstmInputs, Pose2, ReplayBuffer,
    RewardConfig, RollingHistory, SeedPurpose, SelfIdentifier, State, StateConfig,
};
use arena_nn::{
    Dqn, DqnConfig, DqnSample, LstmPredictor, Window, N_ACTIONS, N_FEATURES, N_OUTPUTS, STATE_DIM,
    WINDOW,
};
use arena_protocol::msg::{Observation, Pose};
use arena_protocol::telemetry::Telemetry;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::policy::{Action, Decision, DecisionInputs, Policy};

/// Everything a learning agent is configured with (the paper's values by default).
#[derive(Clone, Debug)]
pub struct LearnerConfig {
    /// The agent's seed. The initial weights and the policy's draws with the replay sampling
    /// each get their own seed derived from it (`SeedPurpose::DqnWeights` and
    /// `SeedPurpose::Policy`, see `arena_core::seed`), as in the Python agent.
    pub seed: u64,
    /// DQN hyper-parameters.
    pub dqn: DqnConfig,
    /// Transitions stored before training starts.
    pub warmup_steps: usize,
    /// Replay buffer capacity.
    pub buffer_capacity: usize,
    /// k_t = 1 + ⌊t / period⌋.
    pub kt_period_steps: u64,
    /// Forward speed of every action (m/s).
    pub linear_mps: f64,
    /// Turn rate of the two turning actions (rad/s): the actions are `[−turn, 0, +turn]`.
    pub turn_radps: f64,
    /// State normalisation and pose order.
    pub state: StateConfig,
    /// Reward thresholds.
    pub reward: RewardConfig,
    /// Cr source, credit, metric, thresholds and weight: used with a model (`source` `lstm`)
    /// or, without one, with a model-free source (`hindsight`, `present`,
    /// `constant_velocity`); else there is no anticipation (Cr 0).
    pub anticipation: AnticipationConfig,
    /// The LSTM predictor, for anticipation (`source` `lstm`; not loaded for `hindsight`). Its
    /// inputs (the file's `"inputs"` metadata) must be `observed` for `previous_action`,
    /// `action` for `chosen_action`.
    pub model: Option<PathBuf>,
    /// Start from these DQN weights instead of a fresh initialisation.
    pub load_model: Option<PathBuf>,
    /// Write the DQN weights here when the run ends.
    pub save_model: Option<PathBuf>,
    /// Record the 8 LSTM features per tick to this CSV (the LSTM's training data).
    pub record: Option<PathBuf>,
}

impl LearnerConfig {
    /// Whether Cr is computed at all: with a model (`lstm`) or with a model-free source.
    pub fn anticipates(&self) -> bool {
        !self.anticipation.source.needs_model() || self.model.is_some()
    }
}

impl Default for LearnerConfig {
    fn default() -> Self {
        LearnerConfig {
            seed: 0,
            dqn: DqnConfig::default(),
            warmup_steps: 1000,
            buffer_capacity: 10_000,
            kt_period_steps: arena_core::DEFAULT_KT_PERIOD_STEPS,
            linear_mps: arena_core::LINEAR_MPS,
            turn_radps: arena_core::TURN_RADPS,
            state: StateConfig::default(),
            reward: RewardConfig::default(),
            anticipation: AnticipationConfig::default(),
            model: None,
            load_model: None,
            save_model: None,
            record: None,
        }
    }
}

/// The DQN agent of one robot.
pub struct Learner {
    config: LearnerConfig,
    dqn: Dqn,
    lstm: Option<LstmPredictor>,
    /// What the loaded LSTM's (v, ω) inputs mean.
    lstm_inputs: LstmInputs,
    ledger: CrLedger<DqnSample>,
    identifier: SelfIdentifier,
    boltzmann: BoltzmannPolicy,
    replay: ReplayBuffer<DqnSample>,
    history: RollingHistory,
    recorder: Option<HistoryWriter>,
    rng: ChaCha8Rng,
    previous: Option<(State, usize)>,
    last_probabilities: Vec<f64>,
    last_draw: f64,
    decisions: u64,
    last_tick: Option<u64>,
    /// The previous tick's history row in this episode (the constant-velocity predictor's).
    previous_row: Option<HistoryRow>,
    /// The episode of the last observation (docs/design.md §4.9).
    episode: Option<u32>,
}

/// `value` as the JSON a record holds: through its text, so that an `f32` is the number it
/// prints as (`0.9`), not its binary widening (`0.8999999761581421`).
fn record_value(value: &impl serde::Serialize) -> serde_json::Value {
    serde_json::to_string(value)
        .ok()
        .and_then(|text| serde_json::from_str(&text).ok())
        .unwrap_or(serde_json::Value::Null)
}

/// Refuses an LSTM whose inputs do not fit the credit rule: `previous_action` predicts from the
/// observed window (`observed` models), `chosen_action` from the window conditioned on the
/// action (`action` models, `train-lstm --inputs action`).
pub fn check_lstm_inputs(
    credit: CrCredit,
    inputs: LstmInputs,
    path: &std::path::Path,
) -> Result<()> {
    let needed = match credit {
        CrCredit::PreviousAction => LstmInputs::Observed,
        CrCredit::ChosenAction => LstmInputs::Action,
    };
    if inputs != needed {
        anyhow::bail!(
            "--cr-credit {credit} needs an LSTM trained with --inputs {needed}, but {} was \
             trained with --inputs {inputs} (train-lstm --inputs {needed})",
            path.display()
        );
    }
    Ok(())
}

fn pose2(p: &Pose) -> Pose2 {
    Pose2::new(p.position.x, p.position.y, p.orientation.yaw_rad())
}

impl Learner {
    /// Builds the agent: fresh or loaded DQN, optional LSTM, optional history recorder.
    pub fn new(config: LearnerConfig) -> Result<Learner> {
        let mut dqn_config = config.dqn;
        dqn_config.seed = derive_seed(config.seed, SeedPurpose::DqnWeights, 0);
        dqn_config.anticipation_weight = config.anticipation.k as f32;
        let dqn = match &config.load_model {
            Some(path) => Dqn::load(path, dqn_config)
                .with_context(|| format!("cannot load DQN {}", path.display()))?,
            None => Dqn::new(dqn_config).context("cannot build the DQN")?,
        };
        config
            .anticipation
            .validate()
            .map_err(|e| anyhow::anyhow!("anticipation: {e}"))?;
        let a = config.anticipation;
        let (lstm, lstm_inputs) = match (&config.model, a.source) {
            (Some(path), CrSource::Lstm) => {
                let lstm = LstmPredictor::load(path)
                    .with_context(|| format!("cannot load LSTM {}", path.display()))?;
                let inputs =
                    LstmInputs::from_metadata(lstm.metadata().get("inputs").map(String::as_str))
                        .map_err(|e| anyhow::anyhow!("LSTM {}: {e}", path.display()))?;
                check_lstm_inputs(a.credit, inputs, path)?;
                (Some(lstm), inputs)
            }
            _ => (None, LstmInputs::Observed),
        };
        let ledger = if config.anticipates() {
            CrLedger::new(a.source, a.credit)
        } else {
            CrLedger::new(CrSource::Lstm, CrCredit::PreviousAction)
        };
        let recorder = match &config.record {
            Some(path) => {
                if let Some(dir) = path.parent() {
                    std::fs::create_dir_all(dir)
                        .with_context(|| format!("cannot create {}", dir.display()))?;
                }
                Some(
                    HistoryWriter::create(path)
                        .with_context(|| format!("cannot create {}", path.display()))?,
                )
            }
            None => None,
        };
        let identify = IdentifyConfig {
            arena_side_m: config.state.arena_side_m,
            range_max_m: config.state.range_max_m,
            ..IdentifyConfig::default()
        };
        Ok(Learner {
            identifier: SelfIdentifier::new(identify),
            boltzmann: BoltzmannPolicy {
                period_steps: config.kt_period_steps,
            },
            replay: ReplayBuffer::new(config.buffer_capacity.max(1))
                .map_err(|e| anyhow::anyhow!("{e}"))?,
            history: RollingHistory::new(WINDOW),
            rng: ChaCha8Rng::seed_from_u64(derive_seed(config.seed, SeedPurpose::Policy, 0)),
            recorder,
            dqn,
            lstm,
            lstm_inputs,
            ledger,
            config,
            previous: None,
            last_probabilities: Vec::new(),
            last_draw: 0.0,
            decisions: 0,
            last_tick: None,
            previous_row: None,
            episode: None,
        })
    }

    /// At the first observation of a new episode (the world respawned): no transition spans
    /// the boundary, self-identification bootstraps again (the odometry restarted), the LSTM
    /// window starts empty and the Cr held or pending is dropped. The weights, the replay
    /// buffer and k_t's count carry on. Returns whether this observation starts an episode
    /// after another.
    fn begin_episode_if_new(&mut self, obs: &Observation) -> bool {
        let new = self.episode.is_some_and(|e| e != obs.episode);
        if new {
            self.previous = None;
            self.identifier.reset();
            self.history.clear();
            self.previous_row = None;
            self.ledger.end_episode();
        }
        self.episode = Some(obs.episode);
        new
    }

    fn decide(&mut self, obs: &Observation) -> Result<Decision> {
        let episode_start = self.begin_episode_if_new(obs);
        let scan = &obs.scan.ranges;
        let odom = pose2(&obs.odom.pose.pose);
        let twist = &obs.odom.twist.twist;
        let poses: Vec<Pose2> = obs.poses.poses.iter().map(pose2).collect();
        let me = self.identifier.identify(odom, scan, &poses)?;
        let state = build_state(
            &self.config.state,
            twist.linear.x,
            scan,
            &poses,
            me.self_index,
        )?;
        let other = arena_core::nearest_other(&poses, me.self_index)
            .map(|i| poses[i])
            .unwrap_or(me.self_pose);
        let row = HistoryRow::new(
            obs.tick,
            twist.linear.x,
            twist.angular.z,
            me.self_pose,
            other,
        );
        if self.last_tick.is_some_and(|t| t + 1 != obs.tick) {
            self.history.clear();
        }
        self.last_tick = Some(obs.tick);
        self.history.push(&row);
        // No row at an episode's first tick (after the first episode): the dataset's windows
        // never span a tick gap, so none spans a respawn.
        if let (Some(recorder), false) = (&mut self.recorder, episode_start) {
            recorder.write_row(&row)?;
        }
        let mut telemetry = Telemetry {
            tick: obs.tick,
            self_index: Some(me.self_index),
            ..Telemetry::default()
        };
        // Cr before the action: the LSTM's (lstm + previous_action) or a model-free source's
        // (hindsight, present, constant_velocity); after it, conditioned on a_t (lstm +
        // chosen_action), below.
        let mut cr_now = None;
        let previous_row = self.previous_row.replace(row);
        if self.ledger.cr_before_action() {
            if !self.ledger.source().needs_model() {
                cr_now = self
                    .config
                    .anticipation
                    .cr_model_free(&row, previous_row.as_ref());
                telemetry.cr = cr_now;
            } else if let (Some(lstm), Some(window)) = (&self.lstm, self.history.window()) {
                let window: Window = window
                    .try_into()
                    .map_err(|_| anyhow::anyhow!("history window is not {WINDOW} rows"))?;
                let prediction = lstm.predict(&window);
                let cr = self.config.anticipation.cr_from_prediction(prediction);
                cr_now = Some(cr);
                telemetry.cr = Some(cr);
                telemetry.prediction = Some(prediction.map(f64::from));
            }
        }
        let formed = self.previous.map(|(prev_state, prev_action)| {
            let reward = self.config.reward.reward_for_scan(scan);
            telemetry.reward = Some(reward);
            DqnSample {
                state: prev_state,
                action: prev_action,
                reward: reward as f32,
                cr: 0.0,
                next_state: state,
            }
        });
        if let Some((mut sample, cr)) = self.ledger.settle(cr_now, formed) {
            sample.cr = cr as f32;
            self.replay.push(sample);
            if self.replay.len() >= self.config.warmup_steps.max(1) {
                let batch = self
                    .replay
                    .sample(self.config.dqn.batch_size, &mut self.rng);
                telemetry.loss = Some(f64::from(self.dqn.train_step(&batch)?));
            }
        }
        let q = self.dqn.q_values(&state);
        let choice = self.boltzmann.choose(&q, self.decisions, &mut self.rng);
        self.decisions += 1;
        self.previous = Some((state, choice.action));
        self.last_probabilities = choice.probabilities;
        self.last_draw = choice.draw;
        telemetry.action = Some(choice.action);
        telemetry.q_values = q.iter().map(|&v| f64::from(v)).collect();
        telemetry.k_t = Some(choice.k_t);
        let angular_radps =
            arena_core::action_angular_radps_with(choice.action, self.config.turn_radps)
                .ok_or_else(|| anyhow::anyhow!("action {} out of range", choice.action))?;
        if self.ledger.cr_after_action() {
            let mut cr = None;
            if let (Some(lstm), Some(window)) = (&self.lstm, self.history.window()) {
                let mut window: Window = window
                    .try_into()
                    .map_err(|_| anyhow::anyhow!("history window is not {WINDOW} rows"))?;
                // The commanded velocity of a_t as the last row's (see condition_on_action).
                condition_on_action(&mut window, self.config.linear_mps, angular_radps);
                let prediction = lstm.predict(&window);
                let value = self.config.anticipation.cr_from_prediction(prediction);
                cr = Some(value);
                telemetry.cr = Some(value);
                telemetry.prediction = Some(prediction.map(f64::from));
            }
            self.ledger.after_action(cr);
        }
        Ok(Decision {
            action: Action {
                linear_mps: self.config.linear_mps,
                angular_radps,
            },
            telemetry: Some(telemetry),
        })
    }
}

impl Policy for Learner {
    fn decide(&mut self, obs: &Observation) -> Result<Decision> {
        Learner::decide(self, obs)
    }

    /// The settings in force (after loading: the DQN's width is the file's), grouped by the
    /// component that uses them; each group is that component's configuration as serialised
    /// by the shared crates, so the Python agent reports the same keys from the same types.
    fn hyperparameters(&self) -> BTreeMap<String, serde_json::Value> {
        let c = &self.config;
        let dqn_config = self.dqn.config();
        let mut dqn = record_value(dqn_config);
        let h = dqn_config.hidden;
        dqn["layer_sizes"] = serde_json::json!([STATE_DIM, h, h, h, N_ACTIONS]);
        let actions: Vec<f64> = (0..N_ACTIONS)
            .filter_map(|i| arena_core::action_angular_radps_with(i, c.turn_radps))
            .collect();
        let mut out = BTreeMap::from([
            ("dqn".to_string(), dqn),
            ("state".to_string(), record_value(&c.state)),
            ("reward".to_string(), record_value(&c.reward)),
            (
                "identify".to_string(),
                record_value(self.identifier.config()),
            ),
            ("boltzmann".to_string(), record_value(&self.boltzmann)),
            ("warmup_steps".to_string(), c.warmup_steps.max(1).into()),
            ("buffer_capacity".to_string(), self.replay.capacity().into()),
            ("linear_mps".to_string(), c.linear_mps.into()),
            ("turn_radps".to_string(), c.turn_radps.into()),
            ("actions_radps".to_string(), actions.into()),
        ]);
        if c.anticipates() {
            out.insert("anticipation".into(), record_value(&c.anticipation));
        }
        if let Some(lstm) = &self.lstm {
            let l = lstm.config();
            out.insert(
                "lstm".into(),
                serde_json::json!({
                    "hidden": l.hidden,
                    "layers": l.layers,
                    "window": WINDOW,
                    "features": N_FEATURES,
                    "outputs": N_OUTPUTS,
                    "inputs": self.lstm_inputs.as_str(),
                }),
            );
        }
        out
    }

    fn last_inputs(&self) -> Option<DecisionInputs> {
        self.previous.map(|(state, _)| DecisionInputs {
            state: state.to_vec(),
            probabilities: self.last_probabilities.clone(),
            draw: self.last_draw,
        })
    }

    fn finish(&mut self) -> Result<()> {
        if let Some(recorder) = self.recorder.take() {
            let rows = recorder.finish()?;
            tracing::info!("history: {rows} rows recorded");
        }
        if let Some(path) = &self.config.save_model {
            if let Some(dir) = path.parent() {
                std::fs::create_dir_all(dir)?;
            }
            self.dqn
                .save(path)
                .with_context(|| format!("cannot save DQN {}", path.display()))?;
            tracing::info!("DQN saved to {}", path.display());
        }
        let stats = self.identifier.stats();
        tracing::info!(
            "{} decisions; self-identification: {} calls, {} bootstraps",
            self.decisions,
            stats.calls,
            stats.bootstraps
        );
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use arena_core::ScanModel;
    use arena_protocol::msg::{Pose, PoseArray};

    use super::*;

    /// Separations of the other robot from me, cycling tick after tick (clear at tick 0, so the
    /// self-identification bootstraps cleanly), and their Euclidean Cr (`caution_cr` 0.1, so
    /// that no Cr is the 0 of a transition without one).
    const SEPARATIONS: [(f64, f64); 3] = [(1.0, 0.2), (0.2, -0.2), (0.3, 0.1)];

    /// Observation `tick`: I stand still at (1, 1.25) (odometry 0), the other robot stands
    /// `SEPARATIONS[tick % 3]` to my right; the pose list alternates its order.
    fn observation(tick: u64) -> Observation {
        let me = Pose2::new(1.0, 1.25, 0.0);
        let other = Pose2::new(1.0 + SEPARATIONS[tick as usize % 3].0, 1.25, 0.0);
        let mut obs = Observation {
            tick,
            ..Observation::default()
        };
        obs.scan.ranges = ScanModel::default()
            .expected_scan(me, &[other], 360)
            .into_iter()
            .map(|r| r as f32)
            .collect();
        obs.odom.pose.pose = Pose::planar(0.0, 0.0, 0.0);
        let (a, b) = if tick.is_multiple_of(2) {
            (other, me)
        } else {
            (me, other)
        };
        obs.poses = PoseArray {
            poses: vec![
                Pose::planar(a.x_m, a.y_m, a.heading_rad),
                Pose::planar(b.x_m, b.y_m, b.heading_rad),
            ],
            ..PoseArray::default()
        };
        obs
    }

    fn fixture_lstm() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("nn/tests/fixtures/lstm_torch.safetensors")
    }

    /// Each tick's telemetry Cr, each tick's state, the stored transitions' (Cr, next state).
    type Driven = (Vec<Option<f64>>, Vec<State>, Vec<(f32, State)>);

    /// Drives a learner (no training: a huge warm-up) over `ticks` observations.
    fn drive(source: CrSource, credit: CrCredit, model: Option<PathBuf>, ticks: u64) -> Driven {
        let mut learner = Learner::new(LearnerConfig {
            warmup_steps: 1_000_000,
            anticipation: AnticipationConfig {
                source,
                credit,
                caution_cr: 0.1,
                ..AnticipationConfig::default()
            },
            model,
            ..LearnerConfig::default()
        })
        .unwrap();
        let (mut crs, mut states) = (Vec::new(), Vec::new());
        for t in 0..ticks {
            let decision = learner.decide(&observation(t)).unwrap();
            let telemetry = decision.telemetry.unwrap();
            assert_eq!(telemetry.self_index, Some(usize::from(t.is_multiple_of(2))));
            crs.push(telemetry.cr);
            states.push(learner.previous.unwrap().0);
        }
        let stored = learner
            .replay
            .iter()
            .map(|s| (s.cr, s.next_state))
            .collect();
        (crs, states, stored)
    }

    fn hindsight_cr(tick: usize) -> f64 {
        SEPARATIONS[tick % 3].1
    }

    #[test]
    fn hindsight_for_the_previous_action_is_a_tick_late() {
        let (crs, states, stored) = drive(CrSource::Hindsight, CrCredit::PreviousAction, None, 9);
        // Cr every tick, from the observed positions.
        assert_eq!(
            crs,
            (0..9).map(|t| Some(hindsight_cr(t))).collect::<Vec<_>>()
        );
        // Transition k is a_k's, formed at tick k + 1, stored at k + 2 with tick k + 2's Cr; the
        // last one (a_7's) is still held.
        assert_eq!(stored.len(), 7);
        for (k, (cr, next)) in stored.iter().enumerate() {
            assert_eq!(*next, states[k + 1], "transition {k}");
            assert_eq!(*cr, hindsight_cr(k + 2) as f32, "transition {k}");
        }
    }

    #[test]
    fn hindsight_for_the_chosen_action_is_the_next_observation() {
        let (crs, states, stored) = drive(CrSource::Hindsight, CrCredit::ChosenAction, None, 9);
        assert_eq!(
            crs,
            (0..9).map(|t| Some(hindsight_cr(t))).collect::<Vec<_>>()
        );
        assert_eq!(stored.len(), 8);
        for (k, (cr, next)) in stored.iter().enumerate() {
            assert_eq!(*next, states[k + 1], "transition {k}");
            assert_eq!(*cr, hindsight_cr(k + 1) as f32, "transition {k}");
        }
    }

    #[test]
    fn lstm_cr_goes_to_the_previous_or_the_chosen_action() {
        let ticks = 26;
        let (crs, states, stored) = drive(
            CrSource::Lstm,
            CrCredit::PreviousAction,
            Some(fixture_lstm()),
            ticks,
        );
        // Predicted from tick 19 (a full window) on, before the action: transition k (formed at
        // tick k + 1) gets tick k + 1's Cr, 0 before.
        assert!(crs
            .iter()
            .enumerate()
            .all(|(t, c)| c.is_some() == (t >= 19)));
        assert_eq!(stored.len(), ticks as usize - 1);
        for (k, (cr, next)) in stored.iter().enumerate() {
            assert_eq!(*next, states[k + 1]);
            assert_eq!(*cr, crs[k + 1].unwrap_or(0.0) as f32, "transition {k}");
        }
        assert_eq!(stored[17].0, 0.0);
        assert_ne!(stored[18].0, 0.0, "no Cr value is 0");

        // chosen_action: an action model (the fixture's weights, marked so).
        let dir = tempfile::tempdir().unwrap();
        let action_model = dir.path().join("action.safetensors");
        let mut lstm = LstmPredictor::load(fixture_lstm()).unwrap();
        lstm.set_metadata("inputs", "action");
        lstm.save(&action_model).unwrap();
        let (crs, states, stored) = drive(
            CrSource::Lstm,
            CrCredit::ChosenAction,
            Some(action_model.clone()),
            ticks,
        );
        // Predicted after the action from tick 19 on; transition k (a_k's) gets tick k's Cr.
        assert!(crs
            .iter()
            .enumerate()
            .all(|(t, c)| c.is_some() == (t >= 19)));
        assert_eq!(stored.len(), ticks as usize - 1);
        for (k, (cr, next)) in stored.iter().enumerate() {
            assert_eq!(*next, states[k + 1]);
            assert_eq!(*cr, crs[k].unwrap_or(0.0) as f32, "transition {k}");
        }
        assert_eq!(stored[18].0, 0.0, "a_18 was chosen without a full window");
        assert_ne!(stored[19].0, 0.0);

        // Each credit refuses the other kind of model.
        let refuse = |credit, model: PathBuf, needed: &str| {
            let err = Learner::new(LearnerConfig {
                anticipation: AnticipationConfig {
                    credit,
                    ..AnticipationConfig::default()
                },
                model: Some(model),
                ..LearnerConfig::default()
            })
            .err()
            .expect("refused");
            assert!(
                err.to_string()
                    .contains(&format!("needs an LSTM trained with --inputs {needed}")),
                "{err}"
            );
        };
        refuse(CrCredit::PreviousAction, action_model, "observed");
        refuse(CrCredit::ChosenAction, fixture_lstm(), "action");
    }
}

//! What every Arena agent shares, whatever its language: self-identification, the state vector,
//! the reward, the anticipation term, the Boltzmann policy, the replay buffer, the history
//! dataset, the derivation of every seed, and the ORCA baseline policy ([`orca`]). Pure: no
//! neural network, no Zenoh, no protocol types (plain `f64`/`f32` slices and small structs in,
//! values out); I/O only in [`dataset`].
//!
//! # Frames and units
//! Arena frame: the square `[0, side]²` (side 2.5 m), x right, y up, headings counter-clockwise
//! from +x in radians. Odometry is in the robot's own odom frame (origin = its spawn pose). A
//! scan is 360 ranges, ray `i` at `i`° counter-clockwise from the heading, clamped to
//! `[0.12, 3.5]` m; the frontal zone is −70°..+70° ([`zones`]).
//!
//! # One tick of an agent
//! Each tick (one simulated second) an agent, in this order:
//! 1. **observes**: scan, odometry pose and twist, the anonymous shuffled pose list;
//! 2. **identifies itself** in the list: [`SelfIdentifier::identify`];
//! 3. builds the **state** `s_t`: [`build_state`] (pose 1 = itself, pose 2 = the nearest other,
//!    or the received order);
//! 4. computes **R_{t−1}** for its previous action from *this* observation's scan:
//!    [`RewardConfig::reward_for_scan`];
//! 5. if anticipating and its [`RollingHistory`] holds a full 20-tick window: **predicts**
//!    `(x1, y1, x2, y2)` with the LSTM (outside this crate) and computes **Cr** with
//!    [`AnticipationConfig::cr_from_prediction`] (else Cr = 0) — the default variant; the
//!    others (hindsight Cr, action-aware credit) are in [`anticipation`], routed by
//!    [`CrLedger`];
//! 6. **stores the transition** `(s_{t−1}, a_{t−1}, R_{t−1}, Cr, s_t)` in its [`ReplayBuffer`]
//!    (and appends the tick's [`HistoryRow`] to its [`RollingHistory`] and [`HistoryWriter`]);
//! 7. **trains** on a sampled batch with target `R + k·Cr + γ·max Q(s′)` (outside this crate);
//! 8. **acts**: [`BoltzmannPolicy::choose`] over Q(s_t, ·), sending angular speed
//!    [`ACTIONS_RADPS`]`[a_t]` at [`LINEAR_MPS`].
//!
//! # Example
//! ```
//! use arena_core::*;
//! use rand::SeedableRng;
//!
//! let mut me = SelfIdentifier::new(IdentifyConfig::default());
//! let model = ScanModel::default();
//! let (mine, other) = (Pose2::new(0.6, 0.8, 0.3), Pose2::new(1.9, 1.7, -2.0));
//! let scan: Vec<f32> = model.expected_scan(mine, &[other], 360).iter().map(|&r| r as f32).collect();
//! let poses = [other, mine]; // anonymous and shuffled
//!
//! let id = me.identify(Pose2::default(), &scan, &poses)?; // first call: bootstrap from the scan
//! assert_eq!(id.self_index, 1);
//! let s_t = build_state(&StateConfig::default(), 0.25, &scan, &poses, id.self_index)?;
//! let reward = RewardConfig::default().reward_for_scan(&scan); // R of the previous action
//! let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
//! let q = [0.1f32, 0.3, -0.2]; // from the DQN
//! let choice = BoltzmannPolicy::default().choose(&q, 0, &mut rng);
//! let omega_radps = ACTIONS_RADPS[choice.action];
//! # let _ = (s_t, reward, omega_radps);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! # Determinism
//! Nothing here reads a clock or an unseeded RNG: sampling functions take the caller's `Rng`, so
//! a seeded [`rand_chacha::ChaCha8Rng`] reproduces every draw. Every seed that a user does not
//! type comes from [`derive_seed`] (the tree of seeds is in [`seed`]).

#![warn(missing_docs)]

pub mod anticipation;
pub mod dataset;
pub mod expected_scan;
pub mod history;
pub mod identify;
pub mod orca;
pub mod policy;
pub mod pose;
pub mod replay;
pub mod reward;
pub mod seed;
pub mod state;
pub mod zones;

pub use anticipation::{
    AnticipationConfig, AnticipationConfigError, CrCredit, CrLedger, CrSource, Metric,
    ParseCrCreditError, ParseCrSourceError, ParseMetricError,
};
pub use dataset::{
    action_conditioned_windows, condition_on_action, read_history, read_history_report,
    window_starts, windows, windows_for, DatasetError, HistoryFile, HistoryRow, HistoryWriter,
    LstmInputs, ParseLstmInputsError, Window, DEFAULT_FLUSH_EVERY_ROWS, FEATURE_LEN,
    HISTORY_HEADER, TARGET_LEN, WINDOW_LEN,
};
pub use expected_scan::ScanModel;
pub use history::RollingHistory;
pub use identify::{
    Identification, IdentifyConfig, IdentifyError, IdentifyStats, Method, SelfIdentifier,
};
pub use orca::{
    action_for_velocity, estimate_velocities, orca_lines, orca_velocity, period_from_stamp,
    wall_lines, OrcaAgent, OrcaConfig, OrcaConfigError, OrcaDecision, OrcaGeometry, OrcaInput,
    OrcaLine, OrcaPolicy,
};
pub use policy::{
    action_angular_radps, action_angular_radps_with, boltzmann_probabilities, k_t, sample_action,
    sample_action_with_draw, BoltzmannPolicy, Choice, ACTIONS_RADPS, DEFAULT_KT_PERIOD_STEPS,
    LINEAR_MPS, N_ACTIONS, TURN_RADPS,
};
pub use pose::{wrap_angle_rad, Pose2};
pub use replay::{ReplayBuffer, Transition, ZeroCapacityError};
pub use reward::RewardConfig;
pub use seed::{agent_seed, derive_seed, splitmix64, ParseSeedPurposeError, SeedPurpose};
pub use state::{
    build_state, nearest_other, state_poses, ParsePoseOrderError, PoseOrder, State, StateConfig,
    StateError, STATE_LEN,
};
pub use zones::{
    frontal_min_m, frontal_min_with, ray_angle_deg, zone_minima, zone_minima_with, zone_of_ray,
    Zone, FRONTAL_HALF_ANGLE_DEG,
};

//! The Q-network: initialisation, Bellman targets and losses, learning a small deterministic
//! task, target-network syncing, save/load and determinism.

use arena_nn::simd::Isa;
use arena_nn::{Dqn, DqnConfig, DqnLoss, DqnSample, NnError, N_ACTIONS, STATE_DIM};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn random_state(rng: &mut ChaCha8Rng) -> [f32; STATE_DIM] {
    std::array::from_fn(|_| rng.random::<f32>())
}

fn random_batch(rng: &mut ChaCha8Rng, n: usize) -> Vec<DqnSample> {
    (0..n)
        .map(|_| DqnSample {
            state: random_state(rng),
            action: rng.random_range(0..N_ACTIONS),
            reward: [1.0, -0.2, -1.0][rng.random_range(0..3)],
            cr: [0.2, 0.0, -0.2][rng.random_range(0..3)],
            next_state: random_state(rng),
        })
        .collect()
}

fn argmax(q: &[f32; N_ACTIONS]) -> usize {
    (0..N_ACTIONS).fold(0, |b, a| if q[a] > q[b] { a } else { b })
}

#[test]
fn init_has_pytorch_names_shapes_and_bounds() {
    let dqn = Dqn::new(DqnConfig::default()).unwrap();
    let t = dqn.named_tensors();
    let names: Vec<&str> = t.iter().map(|t| t.name.as_str()).collect();
    assert_eq!(
        names,
        [
            "net.0.weight",
            "net.0.bias",
            "net.2.weight",
            "net.2.bias",
            "net.4.weight",
            "net.4.bias",
            "net.6.weight",
            "net.6.bias"
        ]
    );
    let shapes: Vec<Vec<usize>> = t.iter().map(|x| x.shape.clone()).collect();
    assert_eq!(
        shapes,
        [
            vec![50, 11],
            vec![50],
            vec![50, 50],
            vec![50],
            vec![50, 50],
            vec![50],
            vec![3, 50],
            vec![3]
        ]
    );
    for x in &t {
        let name = &x.name;
        let fan_in = if name.starts_with("net.0") {
            11.0
        } else {
            50.0f32
        };
        let bound = 1.0 / fan_in.sqrt();
        let v = &x.values;
        assert!(
            v.iter().all(|w| w.abs() <= bound),
            "{name} outside ±{bound}"
        );
        // Roughly uniform: the largest magnitude comes near the bound.
        let max = v.iter().fold(0f32, |m, w| m.max(w.abs()));
        assert!(
            max > 0.8 * bound || v.len() < 10,
            "{name}: max {max}, bound {bound}"
        );
    }
}

#[test]
fn same_seed_same_weights_other_seed_other_weights() {
    let s = random_state(&mut ChaCha8Rng::seed_from_u64(9));
    let a = Dqn::new(DqnConfig {
        seed: 3,
        ..DqnConfig::default()
    })
    .unwrap();
    let b = Dqn::new(DqnConfig {
        seed: 3,
        ..DqnConfig::default()
    })
    .unwrap();
    let c = Dqn::new(DqnConfig {
        seed: 4,
        ..DqnConfig::default()
    })
    .unwrap();
    assert_eq!(
        a.q_values(&s).map(f32::to_bits),
        b.q_values(&s).map(f32::to_bits)
    );
    assert_ne!(a.q_values(&s), c.q_values(&s));
}

#[test]
fn loss_is_the_bellman_error_of_the_taken_action() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let batch = random_batch(&mut rng, 16);
    for (loss, k) in [
        (DqnLoss::Mse, 1.0),
        (DqnLoss::Huber, 1.0),
        (DqnLoss::Mse, 0.5),
    ] {
        let cfg = DqnConfig {
            loss,
            anticipation_weight: k,
            ..DqnConfig::default()
        };
        let mut dqn = Dqn::new(cfg).unwrap();
        let want: f32 = batch
            .iter()
            .map(|s| {
                let q_next = dqn.target_q_values(&s.next_state);
                let y = s.reward + k * s.cr + 0.9 * q_next.iter().copied().fold(f32::MIN, f32::max);
                let d = dqn.q_values(&s.state)[s.action] - y;
                match loss {
                    DqnLoss::Mse => d * d,
                    DqnLoss::Huber if d.abs() < 1.0 => 0.5 * d * d,
                    DqnLoss::Huber => d.abs() - 0.5,
                }
            })
            .sum::<f32>()
            / batch.len() as f32;
        let got = dqn.train_step(&batch).unwrap();
        assert!((got - want).abs() < 1e-5, "{loss:?} k {k}: {got} vs {want}");
    }
}

/// A 4-state chain with one-hot states: action 0 moves left (reward 0), 1 stays (reward 0.1),
/// 2 moves right (reward 0; from the last state: reward 1 and back to the first). Greedy on the
/// immediate reward would stay; the optimal policy with γ = 0.9 is "right" everywhere.
fn chain_step(s: usize, a: usize) -> (f32, usize) {
    match a {
        0 => (0.0, s.saturating_sub(1)),
        1 => (0.1, s),
        _ if s == 3 => (1.0, 0),
        _ => (0.0, s + 1),
    }
}

fn one_hot(s: usize) -> [f32; STATE_DIM] {
    let mut x = [0f32; STATE_DIM];
    x[s] = 1.0;
    x
}

/// Q* by value iteration (the hand computation the network is checked against).
fn chain_q_star(gamma: f32) -> [[f32; N_ACTIONS]; 4] {
    let mut q = [[0f32; N_ACTIONS]; 4];
    for _ in 0..2000 {
        let v: Vec<f32> = q
            .iter()
            .map(|r| r.iter().copied().fold(f32::MIN, f32::max))
            .collect();
        for (s, row) in q.iter_mut().enumerate() {
            for (a, x) in row.iter_mut().enumerate() {
                let (r, s2) = chain_step(s, a);
                *x = r + gamma * v[s2];
            }
        }
    }
    q
}

#[test]
fn learns_the_optimal_policy_of_a_chain() {
    let q_star = chain_q_star(0.9);
    for (s, row) in q_star.iter().enumerate() {
        assert_eq!(argmax(row), 2, "state {s}: {row:?}");
        assert!(
            row[1] > chain_step(s, 2).0,
            "immediate reward favours staying"
        );
    }
    let mut dqn = Dqn::new(DqnConfig {
        // the paper's lr 0.0075 (default); value propagates by one target sync at a time
        target_sync_steps: 50,
        seed: 1,
        ..DqnConfig::default()
    })
    .unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut learned_at = None;
    for step in 1..=4000 {
        let batch: Vec<DqnSample> = (0..32)
            .map(|_| {
                let (s, a) = (rng.random_range(0..4), rng.random_range(0..N_ACTIONS));
                let (reward, s2) = chain_step(s, a);
                DqnSample {
                    state: one_hot(s),
                    action: a,
                    reward,
                    cr: 0.0,
                    next_state: one_hot(s2),
                }
            })
            .collect();
        dqn.train_step(&batch).unwrap();
        let close = (0..4).all(|s| {
            let q = dqn.q_values(&one_hot(s));
            argmax(&q) == 2 && (0..N_ACTIONS).all(|a| (q[a] - q_star[s][a]).abs() < 0.1)
        });
        if close {
            learned_at = Some(step);
            break;
        }
    }
    let step = learned_at.expect("did not reach Q* ± 0.1 with the optimal policy in 4000 steps");
    eprintln!("chain learned after {step} train steps");
}

#[test]
fn anticipation_term_changes_the_learned_preference() {
    // One state, γ = 0: action 0 has reward 0 but Cr = 0.5, action 1 reward 0.3 and Cr 0.
    // With k = 1 action 0 is better (0.5 > 0.3); with k = 0 action 1 (0 < 0.3).
    let s = one_hot(0);
    let batch: Vec<DqnSample> = (0..32)
        .map(|i| DqnSample {
            state: s,
            action: i % 2,
            reward: if i % 2 == 0 { 0.0 } else { 0.3 },
            cr: if i % 2 == 0 { 0.5 } else { 0.0 },
            next_state: s,
        })
        .collect();
    for (k, best) in [(1.0, 0), (0.0, 1)] {
        let mut dqn = Dqn::new(DqnConfig {
            gamma: 0.0,
            anticipation_weight: k,
            target_sync_steps: 0,
            lr: 1e-3,
            ..DqnConfig::default()
        })
        .unwrap();
        for _ in 0..500 {
            dqn.train_step(&batch).unwrap();
        }
        let q = dqn.q_values(&s);
        assert!(q[best] > q[1 - best], "k {k}: {q:?}");
        let want = if k == 1.0 { [0.5, 0.3] } else { [0.0, 0.3] };
        assert!(
            (q[0] - want[0]).abs() < 0.02 && (q[1] - want[1]).abs() < 0.02,
            "k {k}: {q:?}"
        );
    }
}

#[test]
fn target_network_syncs_every_n_steps() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let s = random_state(&mut rng);
    let mut dqn = Dqn::new(DqnConfig {
        target_sync_steps: 5,
        ..DqnConfig::default()
    })
    .unwrap();
    let initial = dqn.q_values(&s);
    for step in 1..=12 {
        dqn.train_step(&random_batch(&mut rng, 32)).unwrap();
        let (q, t) = (dqn.q_values(&s), dqn.target_q_values(&s));
        match step {
            1..=4 => assert_eq!(t, initial, "step {step}"),
            5 | 10 => assert_eq!(t, q, "step {step}"),
            _ => assert_ne!(t, q, "step {step}"),
        }
    }
    assert_eq!(dqn.train_steps(), 12);

    let mut no_target = Dqn::new(DqnConfig {
        target_sync_steps: 0,
        ..DqnConfig::default()
    })
    .unwrap();
    for _ in 0..3 {
        no_target.train_step(&random_batch(&mut rng, 32)).unwrap();
        assert_eq!(no_target.target_q_values(&s), no_target.q_values(&s));
    }
}

#[test]
fn same_seed_same_training_bit_for_bit() {
    let run = || {
        let mut dqn = Dqn::new(DqnConfig {
            seed: 11,
            target_sync_steps: 10,
            ..DqnConfig::default()
        })
        .unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(12);
        let losses: Vec<u32> = (0..50)
            .map(|_| {
                dqn.train_step(&random_batch(&mut rng, 32))
                    .unwrap()
                    .to_bits()
            })
            .collect();
        let probe = random_state(&mut rng);
        (losses, dqn.q_values(&probe).map(f32::to_bits))
    };
    assert_eq!(run(), run());
}

/// Every weight's bits after `steps` train steps on batches of varying sizes (1 to 64: full and
/// partly filled 16-lane vectors), from `seed`, on `isa`.
fn weights_after_training(seed: u64, loss: DqnLoss, isa: Isa, steps: usize) -> Vec<Vec<f32>> {
    let mut dqn = Dqn::new(DqnConfig {
        seed,
        loss,
        target_sync_steps: 7,
        ..DqnConfig::default()
    })
    .unwrap();
    dqn.set_isa(isa);
    let mut rng = ChaCha8Rng::seed_from_u64(seed + 100);
    let sizes = [32, 1, 5, 16, 17, 33, 48, 64];
    for i in 0..steps {
        dqn.train_step(&random_batch(&mut rng, sizes[i % sizes.len()]))
            .unwrap();
    }
    dqn.named_tensors().into_iter().map(|t| t.values).collect()
}

#[test]
fn same_seed_gives_bit_identical_weights_after_training() {
    for loss in [DqnLoss::Mse, DqnLoss::Huber] {
        let isa = Isa::detect();
        let a = weights_after_training(5, loss, isa, 40);
        let b = weights_after_training(5, loss, isa, 40);
        let bits =
            |w: &[Vec<f32>]| -> Vec<u32> { w.iter().flatten().map(|x| x.to_bits()).collect() };
        assert_eq!(bits(&a), bits(&b), "{loss:?}");
        let c = weights_after_training(6, loss, isa, 40);
        assert_ne!(bits(&a), bits(&c), "{loss:?}: another seed");
    }
}

#[test]
fn every_instruction_set_path_trains_alike() {
    let reference = weights_after_training(9, DqnLoss::Mse, Isa::Portable, 20);
    for isa in Isa::ALL.into_iter().filter(|i| i.is_available()) {
        let got = weights_after_training(9, DqnLoss::Mse, isa, 20);
        let worst = got
            .iter()
            .flatten()
            .zip(reference.iter().flatten())
            .map(|(a, b)| (a - b).abs())
            .fold(0f32, f32::max);
        eprintln!(
            "{}: max |Δw| vs portable after 20 steps {worst:e}",
            isa.name()
        );
        assert!(worst < 1e-4, "{}: {worst:e}", isa.name());
    }
}

#[test]
fn save_then_load_gives_identical_outputs() {
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let mut dqn = Dqn::new(DqnConfig {
        hidden: 24,
        ..DqnConfig::default()
    })
    .unwrap();
    for _ in 0..20 {
        dqn.train_step(&random_batch(&mut rng, 32)).unwrap();
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("dqn.safetensors");
    dqn.save(&path).unwrap();
    let loaded = Dqn::load(&path, DqnConfig::default()).unwrap();
    assert_eq!(
        loaded.config().hidden,
        24,
        "hidden width comes from the file"
    );
    for _ in 0..20 {
        let s = random_state(&mut rng);
        assert_eq!(
            dqn.q_values(&s).map(f32::to_bits),
            loaded.q_values(&s).map(f32::to_bits)
        );
        assert_eq!(loaded.target_q_values(&s), loaded.q_values(&s));
    }
    for (a, b) in dqn
        .named_tensors()
        .iter()
        .zip(loaded.named_tensors().iter())
    {
        assert_eq!(a, b);
    }
}

#[test]
fn bad_inputs_and_files_are_errors() {
    let mut dqn = Dqn::new(DqnConfig::default()).unwrap();
    assert!(matches!(
        dqn.train_step(&[]),
        Err(NnError::InvalidArgument(_))
    ));
    let mut bad = random_batch(&mut ChaCha8Rng::seed_from_u64(1), 2);
    bad[1].action = 3;
    assert!(matches!(
        dqn.train_step(&bad),
        Err(NnError::InvalidArgument(_))
    ));

    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.safetensors");
    assert!(matches!(
        Dqn::load(&missing, DqnConfig::default()),
        Err(NnError::Io { .. })
    ));
    let garbage = dir.path().join("garbage.safetensors");
    std::fs::write(&garbage, b"not a model").unwrap();
    assert!(matches!(
        Dqn::load(&garbage, DqnConfig::default()),
        Err(NnError::BadModelFile { .. })
    ));
    // An LSTM file is not a DQN file.
    let lstm = dir.path().join("lstm.safetensors");
    arena_nn::LstmPredictor::new(Default::default())
        .unwrap()
        .save(&lstm)
        .unwrap();
    let err = Dqn::load(&lstm, DqnConfig::default()).unwrap_err();
    assert!(err.to_string().contains("net.0.weight"), "{err}");
}

//! Micro-benchmarks of the agent's hot paths, single-threaded: `cargo bench -p arena-nn`.
//! Prints the median (and min) over several repetitions, in µs.

use std::hint::black_box;
use std::time::Instant;

use arena_nn::{
    Dqn, DqnConfig, DqnSample, LstmConfig, LstmPredictor, TrainConfig, Window, STATE_DIM, WINDOW,
};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Runs `f` `reps` times per sample, `samples` samples; returns (median, min) µs per call.
fn time(samples: usize, reps: usize, mut f: impl FnMut()) -> (f64, f64) {
    for _ in 0..reps {
        f();
    }
    let mut t: Vec<f64> = (0..samples)
        .map(|_| {
            let start = Instant::now();
            for _ in 0..reps {
                f();
            }
            start.elapsed().as_secs_f64() * 1e6 / reps as f64
        })
        .collect();
    t.sort_by(f64::total_cmp);
    (t[t.len() / 2], t[0])
}

/// Whether the bench `key` was selected (no arguments: all; else any argument is a substring).
fn selected(key: &str) -> bool {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-'))
        .collect();
    args.is_empty() || args.iter().any(|a| key.contains(a.as_str()))
}

fn report(name: &str, target_us: f64, (median, min): (f64, f64)) {
    let ok = if median <= target_us { "ok" } else { "OVER" };
    println!(
        "{name:<34} median {median:>10.2} µs  (min {min:>10.2})  target ≤ {target_us} µs  {ok}"
    );
}

fn main() {
    println!("SIMD path: {}", arena_nn::simd::Isa::detect().name());
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut state = || -> [f32; STATE_DIM] { std::array::from_fn(|_| rng.random::<f32>()) };
    let batch: Vec<DqnSample> = (0..32)
        .map(|i| DqnSample {
            state: state(),
            action: i % 3,
            reward: 1.0,
            cr: 0.2,
            next_state: state(),
        })
        .collect();
    let s = state();

    let mut dqn = Dqn::new(DqnConfig::default()).expect("dqn");
    if selected("dqn_act") {
        report(
            "DQN act (q_values)",
            10.0,
            time(51, 2000, || {
                black_box(dqn.q_values(black_box(&s)));
            }),
        );
    }
    if selected("dqn_train") {
        report(
            "DQN train step (batch 32, target)",
            300.0,
            time(51, 50, || {
                black_box(dqn.train_step(black_box(&batch)).expect("train"));
            }),
        );
    }
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let mut window =
        || -> Window { std::array::from_fn(|_| std::array::from_fn(|_| rng.random::<f32>())) };
    let windows: Vec<Window> = (0..32).map(|_| window()).collect();
    let targets: Vec<[f32; 4]> = windows
        .iter()
        .map(|w| {
            [
                w[WINDOW - 1][2],
                w[WINDOW - 1][3],
                w[WINDOW - 1][5],
                w[WINDOW - 1][6],
            ]
        })
        .collect();
    let mut lstm = LstmPredictor::new(LstmConfig::default()).expect("lstm");
    let w0 = windows[0];
    if selected("lstm_predict") {
        report(
            "LSTM inference (one 20x8 window)",
            400.0,
            time(51, 200, || {
                black_box(lstm.predict(black_box(&w0)));
            }),
        );
    }
    if selected("lstm_eval") {
        report(
            "LSTM eval forward (batch 32)",
            15000.0,
            time(21, 20, || {
                black_box(lstm.evaluate(&windows, &targets).expect("eval"));
            }),
        );
    }
    // One `train_batch` = forward with dropout, backward, Adam step, weight copy for inference.
    let mut opt = lstm.optimizer(&TrainConfig::default()).expect("optimizer");
    let mut dropout_rng = ChaCha8Rng::seed_from_u64(3);
    if selected("lstm_train") {
        report(
            "LSTM train step (batch 32)",
            15000.0,
            time(21, 5, || {
                black_box(
                    lstm.train_batch(&mut opt, &windows, &targets, Some(&mut dropout_rng))
                        .expect("train"),
                );
            }),
        );
    }
}

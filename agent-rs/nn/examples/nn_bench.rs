//! The Rust half of `agent-py/bench/bench_nn.py` (Rust against PyTorch on the same inputs and
//! the same initial weights). One run times, call by call, on one thread:
//!
//! * `lstm_train`: `LstmPredictor::train_batch` on batches of 32 windows (dropout 0.3 from a
//!   `ChaCha8Rng`, backward, Adam lr 5e-4 with L2 1e-5),
//! * `dqn_train`: `Dqn::train_step` on batches of 32 transitions,
//! * `lstm_infer`: `LstmPredictor::predict` of one window,
//!
//! each after `--warmup` untimed calls, and prints one JSON object: the ISA path, the per-call
//! times in µs, and the first losses and the prediction (which the script compares with
//! PyTorch's: both sides must compute the same thing).
//!
//! ```text
//! cargo run --release -p arena-nn --example nn_bench -- --inputs inputs.safetensors \
//!     --lstm lstm.safetensors --dqn dqn.safetensors [--lstm-steps 200] [--dqn-steps 1000] \
//!     [--infer-steps 2000] [--warmup 10] [--seed 0]
//! cargo run --release -p arena-nn --example nn_bench -- --info     # {"isa": ...} only
//! ```
//!
//! The inputs file is safetensors (little-endian, as `bench_nn.py` writes it): `lstm_windows`
//! f32 `[K, 32, 20, 8]` and `lstm_targets` f32 `[K, 32, 4]` (raw values; the model's statistics
//! standardise them), `dqn_state` and `dqn_next_state` f32 `[K, 32, 11]`, `dqn_action` i64
//! `[K, 32]`, `dqn_reward` and `dqn_cr` f32 `[K, 32]`, `infer_window` f32 `[20, 8]`. Step `i`
//! uses batch `i mod K` (warm-up calls included).

use std::hint::black_box;
use std::path::PathBuf;
use std::time::Instant;

use arena_nn::simd::Isa;
use arena_nn::{
    Dqn, DqnConfig, DqnSample, LstmPredictor, TrainConfig, Window, N_FEATURES, N_OUTPUTS,
    STATE_DIM, WINDOW,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use safetensors::{Dtype, SafeTensors};

const BATCH: usize = 32;

struct Args {
    inputs: PathBuf,
    lstm: PathBuf,
    dqn: PathBuf,
    lstm_steps: usize,
    dqn_steps: usize,
    infer_steps: usize,
    warmup: usize,
    seed: u64,
}

fn usage(message: &str) -> ! {
    eprintln!(
        "nn_bench: {message}\nusage: nn_bench --info | --inputs F --lstm F --dqn F \
         [--lstm-steps N] [--dqn-steps N] [--infer-steps N] [--warmup N] [--seed S]"
    );
    std::process::exit(2)
}

fn parse_args() -> Option<Args> {
    let mut it = std::env::args().skip(1);
    let (mut inputs, mut lstm, mut dqn) = (None, None, None);
    let mut a = Args {
        inputs: PathBuf::new(),
        lstm: PathBuf::new(),
        dqn: PathBuf::new(),
        lstm_steps: 200,
        dqn_steps: 1000,
        infer_steps: 2000,
        warmup: 10,
        seed: 0,
    };
    while let Some(flag) = it.next() {
        if flag == "--info" {
            return None;
        }
        const FLAGS: [&str; 8] = [
            "--inputs",
            "--lstm",
            "--dqn",
            "--lstm-steps",
            "--dqn-steps",
            "--infer-steps",
            "--warmup",
            "--seed",
        ];
        if !FLAGS.contains(&flag.as_str()) {
            usage(&format!("unknown flag {flag}"));
        }
        let value = it
            .next()
            .unwrap_or_else(|| usage(&format!("{flag} needs a value")));
        let number = || -> u64 {
            value
                .parse()
                .unwrap_or_else(|_| usage(&format!("{flag} {value}: not a number")))
        };
        match flag.as_str() {
            "--inputs" => inputs = Some(PathBuf::from(&value)),
            "--lstm" => lstm = Some(PathBuf::from(&value)),
            "--dqn" => dqn = Some(PathBuf::from(&value)),
            "--lstm-steps" => a.lstm_steps = number() as usize,
            "--dqn-steps" => a.dqn_steps = number() as usize,
            "--infer-steps" => a.infer_steps = number() as usize,
            "--warmup" => a.warmup = number() as usize,
            "--seed" => a.seed = number(),
            _ => unreachable!("checked above"),
        }
    }
    a.inputs = inputs.unwrap_or_else(|| usage("--inputs is required"));
    a.lstm = lstm.unwrap_or_else(|| usage("--lstm is required"));
    a.dqn = dqn.unwrap_or_else(|| usage("--dqn is required"));
    if a.warmup == 0 {
        usage("--warmup must be at least 1 (the first call's loss is the check)");
    }
    Some(a)
}

/// The tensor `name` as f32 values (from f32 or i64 data), with its shape.
fn tensor(file: &SafeTensors<'_>, name: &str) -> (Vec<f32>, Vec<usize>) {
    let t = file
        .tensor(name)
        .unwrap_or_else(|e| panic!("inputs: {name}: {e}"));
    let values = match t.dtype() {
        Dtype::F32 => t
            .data()
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
            .collect(),
        Dtype::I64 => t
            .data()
            .chunks_exact(8)
            .map(|b| i64::from_le_bytes(b.try_into().unwrap()) as f32)
            .collect(),
        d => panic!("inputs: {name}: dtype {d:?}, expected F32 or I64"),
    };
    (values, t.shape().to_vec())
}

fn window(v: &[f32]) -> Window {
    std::array::from_fn(|t| std::array::from_fn(|k| v[t * N_FEATURES + k]))
}

/// `n` calls of `f`, each timed, in µs.
fn time_calls(n: usize, mut f: impl FnMut()) -> Vec<f64> {
    (0..n)
        .map(|_| {
            let start = Instant::now();
            f();
            start.elapsed().as_secs_f64() * 1e6
        })
        .collect()
}

fn main() {
    let Some(a) = parse_args() else {
        println!("{}", serde_json::json!({ "isa": Isa::detect().name() }));
        return;
    };
    let bytes = std::fs::read(&a.inputs).unwrap_or_else(|e| panic!("{:?}: {e}", a.inputs));
    let file = SafeTensors::deserialize(&bytes).expect("inputs: safetensors");

    // LSTM batches.
    let (w, shape) = tensor(&file, "lstm_windows");
    assert_eq!(
        shape[1..],
        [BATCH, WINDOW, N_FEATURES],
        "lstm_windows shape"
    );
    let (y, _) = tensor(&file, "lstm_targets");
    let lstm_batches: Vec<(Vec<Window>, Vec<[f32; N_OUTPUTS]>)> = (0..shape[0])
        .map(|k| {
            let windows = (0..BATCH)
                .map(|b| {
                    let at = (k * BATCH + b) * WINDOW * N_FEATURES;
                    window(&w[at..at + WINDOW * N_FEATURES])
                })
                .collect();
            let targets = (0..BATCH)
                .map(|b| {
                    let at = (k * BATCH + b) * N_OUTPUTS;
                    y[at..at + N_OUTPUTS].try_into().unwrap()
                })
                .collect();
            (windows, targets)
        })
        .collect();

    // DQN batches.
    let (s, shape) = tensor(&file, "dqn_state");
    assert_eq!(shape[1..], [BATCH, STATE_DIM], "dqn_state shape");
    let (s2, _) = tensor(&file, "dqn_next_state");
    let (act, _) = tensor(&file, "dqn_action");
    let (r, _) = tensor(&file, "dqn_reward");
    let (cr, _) = tensor(&file, "dqn_cr");
    let dqn_batches: Vec<Vec<DqnSample>> = (0..shape[0])
        .map(|k| {
            (0..BATCH)
                .map(|b| {
                    let i = k * BATCH + b;
                    let at = i * STATE_DIM;
                    DqnSample {
                        state: s[at..at + STATE_DIM].try_into().unwrap(),
                        action: act[i] as usize,
                        reward: r[i],
                        cr: cr[i],
                        next_state: s2[at..at + STATE_DIM].try_into().unwrap(),
                    }
                })
                .collect()
        })
        .collect();
    let (iw, shape) = tensor(&file, "infer_window");
    assert_eq!(shape, [WINDOW, N_FEATURES], "infer_window shape");
    let infer_window = window(&iw);

    // (a) LSTM training step.
    let mut lstm = LstmPredictor::load(&a.lstm).expect("lstm model");
    let mut opt = lstm.optimizer(&TrainConfig::default()).expect("optimizer");
    let mut dropout = ChaCha8Rng::seed_from_u64(a.seed);
    let mut i = 0usize;
    let mut lstm_step = |lstm: &mut LstmPredictor| {
        let (bw, by) = &lstm_batches[i % lstm_batches.len()];
        i += 1;
        lstm.train_batch(&mut opt, bw, by, Some(&mut dropout))
            .expect("lstm train")
    };
    let lstm_first_loss = lstm_step(&mut lstm);
    for _ in 1..a.warmup {
        black_box(lstm_step(&mut lstm));
    }
    let lstm_train_us = time_calls(a.lstm_steps, || {
        black_box(lstm_step(&mut lstm));
    });

    // (b) DQN training step.
    let mut dqn = Dqn::load(&a.dqn, DqnConfig::default()).expect("dqn model");
    let mut j = 0usize;
    let mut dqn_step = |dqn: &mut Dqn| {
        let batch = &dqn_batches[j % dqn_batches.len()];
        j += 1;
        dqn.train_step(black_box(batch)).expect("dqn train")
    };
    let dqn_first_loss = dqn_step(&mut dqn);
    for _ in 1..a.warmup {
        black_box(dqn_step(&mut dqn));
    }
    let dqn_train_us = time_calls(a.dqn_steps, || {
        black_box(dqn_step(&mut dqn));
    });

    // (c) LSTM inference of one window (the initial weights: a fresh load).
    let model = LstmPredictor::load(&a.lstm).expect("lstm model");
    let prediction = model.predict(&infer_window);
    for _ in 0..a.warmup {
        black_box(model.predict(black_box(&infer_window)));
    }
    let lstm_infer_us = time_calls(a.infer_steps, || {
        black_box(model.predict(black_box(&infer_window)));
    });

    println!(
        "{}",
        serde_json::json!({
            "isa": lstm.isa().name(),
            "lstm_train_us": lstm_train_us,
            "dqn_train_us": dqn_train_us,
            "lstm_infer_us": lstm_infer_us,
            "lstm_first_loss": lstm_first_loss,
            "dqn_first_loss": dqn_first_loss,
            "prediction": prediction,
        })
    );
}

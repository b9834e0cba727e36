//! The LSTM predictor: learning synthetic circular trajectories, save/load, determinism, the
//! chronological split and the normalisation, early stopping, file errors.

use arena_nn::{
    EpochReport, LstmConfig, LstmPredictor, NnError, Normalization, TrainConfig, Window,
    N_FEATURES, N_OUTPUTS, WINDOW,
};

/// Two robots on circles: robot 1 around (1.0, 1.25), r 0.5, 0.5 rad/step; robot 2 around
/// (1.5, 1.2), r 0.4, −0.6 rad/step. Rows are (v, ω, x1, y1, θ1, x2, y2, θ2) in time order.
fn circles(steps: usize) -> Vec<[f32; N_FEATURES]> {
    let (w1, w2) = (0.5f64, -0.6f64);
    (0..steps)
        .map(|t| {
            let (a1, a2) = (0.3 + w1 * t as f64, 2.0 + w2 * t as f64);
            let wrap = |a: f64| {
                (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
            };
            [
                (0.5 * w1) as f32,
                w1 as f32,
                (1.0 + 0.5 * a1.cos()) as f32,
                (1.25 + 0.5 * a1.sin()) as f32,
                wrap(a1 + std::f64::consts::FRAC_PI_2) as f32,
                (1.5 + 0.4 * a2.cos()) as f32,
                (1.2 + 0.4 * a2.sin()) as f32,
                wrap(a2 - std::f64::consts::FRAC_PI_2) as f32,
            ]
        })
        .collect()
}

/// Windows of 20 rows and the (x1, y1, x2, y2) of the row after each.
fn dataset(rows: &[[f32; N_FEATURES]]) -> (Vec<Window>, Vec<[f32; N_OUTPUTS]>) {
    (0..rows.len() - WINDOW)
        .map(|i| {
            let w: Window = std::array::from_fn(|t| rows[i + t]);
            let n = rows[i + WINDOW];
            (w, [n[2], n[3], n[5], n[6]])
        })
        .unzip()
}

/// RMSE over all four coordinates of the constant-velocity guess p(t+1) = 2 p(t) − p(t−1).
fn constant_velocity_rmse(windows: &[Window], targets: &[[f32; N_OUTPUTS]]) -> f32 {
    let mut se = 0f64;
    for (w, y) in windows.iter().zip(targets) {
        let (now, before) = (w[WINDOW - 1], w[WINDOW - 2]);
        for (j, col) in [2, 3, 5, 6].into_iter().enumerate() {
            let guess = 2.0 * now[col] - before[col];
            se += ((guess - y[j]) as f64).powi(2);
        }
    }
    (se / (windows.len() * N_OUTPUTS) as f64).sqrt() as f32
}

fn quick_config() -> TrainConfig {
    TrainConfig {
        epochs: 12,
        lr: 5e-3,
        seed: 3,
        ..TrainConfig::default()
    }
}

#[test]
fn learns_circles_well_below_constant_velocity() {
    let (windows, targets) = dataset(&circles(1220));
    let mut model = LstmPredictor::new(LstmConfig {
        seed: 1,
        ..LstmConfig::default()
    })
    .unwrap();
    let mut seen = Vec::new();
    let report = model
        .train(&windows, &targets, &quick_config(), |r: &EpochReport| {
            seen.push(*r)
        })
        .unwrap();
    assert_eq!((report.n_train, report.n_val), (960, 240));
    assert_eq!(seen, report.epochs);
    let n_train = report.n_train;
    let cv = constant_velocity_rmse(&windows[n_train..], &targets[n_train..]);
    let rmse = report.final_val_rmse.unwrap();
    eprintln!(
        "LSTM validation RMSE {rmse:.4} m vs constant velocity {cv:.4} m; train loss {:?}",
        report
            .epochs
            .iter()
            .map(|e| e.train_loss)
            .collect::<Vec<_>>()
    );
    assert!(rmse < 0.25 * cv, "LSTM {rmse} vs constant velocity {cv}");
    let first = report.epochs.first().unwrap();
    let last = report.epochs.last().unwrap();
    assert!(last.train_loss < 0.2 * first.train_loss);
    assert_eq!(last.val_rmse, report.final_val_rmse);

    // The inference path agrees with the training kernels' forward pass used for validation.
    let (val_w, val_y) = (&windows[n_train..], &targets[n_train..]);
    let mut se = 0f64;
    for (w, y) in val_w.iter().zip(val_y) {
        let p = model.predict(w);
        se += (0..N_OUTPUTS)
            .map(|j| ((p[j] - y[j]) as f64).powi(2))
            .sum::<f64>();
    }
    let predict_rmse = (se / (val_w.len() * N_OUTPUTS) as f64).sqrt() as f32;
    assert!(
        (predict_rmse - rmse).abs() < 1e-5,
        "{predict_rmse} vs {rmse}"
    );
}

#[test]
fn split_is_chronological_and_statistics_come_from_the_training_part() {
    let (windows, targets) = dataset(&circles(120));
    let mut model = LstmPredictor::new(LstmConfig::default()).unwrap();
    let cfg = TrainConfig {
        epochs: 1,
        ..quick_config()
    };
    let report = model.train(&windows, &targets, &cfg, |_| {}).unwrap();
    assert_eq!((report.n_train, report.n_val), (80, 20));
    let want = Normalization::fit(&windows[..80], &targets[..80]).unwrap();
    assert_eq!(model.normalization(), &want);
    // Population statistics of x1 over the first window's rows, by hand.
    let rows = circles(120);
    let x1: Vec<f64> = rows[..20].iter().map(|r| r[2] as f64).collect();
    let mean = x1.iter().sum::<f64>() / 20.0;
    let std = (x1.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / 20.0).sqrt();
    let one = Normalization::fit(&windows[..1], &targets[..1]).unwrap();
    assert!((one.input_mean[2] as f64 - mean).abs() < 1e-6);
    assert!((one.input_std[2] as f64 - std).abs() < 1e-6);
    assert_eq!(one.input_std[0], 1.0, "a constant feature gets std 1");
}

#[test]
fn same_seed_same_training_bit_for_bit() {
    let (windows, targets) = dataset(&circles(180));
    let run = |train_seed: u64| {
        let mut model = LstmPredictor::new(LstmConfig {
            seed: 5,
            ..LstmConfig::default()
        })
        .unwrap();
        let cfg = TrainConfig {
            epochs: 2,
            seed: train_seed,
            ..quick_config()
        };
        let report = model.train(&windows, &targets, &cfg, |_| {}).unwrap();
        let losses: Vec<u32> = report
            .epochs
            .iter()
            .map(|e| e.train_loss.to_bits())
            .collect();
        (losses, model.predict(&windows[0]).map(f32::to_bits))
    };
    let a = run(1);
    assert_eq!(a, run(1));
    assert_ne!(a, run(2), "the training seed drives shuffling and dropout");
}

#[test]
fn save_then_load_gives_identical_outputs() {
    let (windows, targets) = dataset(&circles(150));
    let mut model = LstmPredictor::new(LstmConfig {
        hidden: 16,
        ..LstmConfig::default()
    })
    .unwrap();
    model
        .train(
            &windows,
            &targets,
            &TrainConfig {
                epochs: 1,
                ..quick_config()
            },
            |_| {},
        )
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("lstm.safetensors");
    model.save(&path).unwrap();
    let loaded = LstmPredictor::load(&path).unwrap();
    assert!(loaded.metadata().is_empty(), "{:?}", loaded.metadata());
    model.set_metadata("inputs", "action");
    let tagged = dir.path().join("tagged.safetensors");
    model.save(&tagged).unwrap();
    let reloaded = LstmPredictor::load(&tagged).unwrap();
    assert_eq!(
        reloaded.metadata().get("inputs").map(String::as_str),
        Some("action")
    );
    assert_eq!(reloaded.metadata().len(), 1, "\"format\" is not echoed");
    // The same model writes the same bytes, whatever order its metadata map iterates in (the
    // safetensors crate takes a HashMap, whose order differs between maps and processes).
    model.set_metadata("zone", "z");
    let bytes = |k: usize| {
        let path = dir.path().join(format!("again_{k}.safetensors"));
        model.save(&path).unwrap();
        std::fs::read(&path).unwrap()
    };
    let first = bytes(0);
    for k in 1..16 {
        assert!(bytes(k) == first, "save {k} wrote other bytes");
    }
    assert_eq!(
        LstmPredictor::load(dir.path().join("again_0.safetensors"))
            .unwrap()
            .metadata()
            .len(),
        2
    );
    assert_eq!(loaded.config().hidden, 16);
    assert_eq!(loaded.config().layers, 2);
    assert_eq!(loaded.normalization(), model.normalization());
    for w in windows.iter().step_by(7) {
        assert_eq!(
            model.predict(w).map(f32::to_bits),
            loaded.predict(w).map(f32::to_bits)
        );
    }
    let names: Vec<String> = loaded.named_tensors().into_iter().map(|t| t.name).collect();
    assert_eq!(
        names,
        [
            "lstm.weight_ih_l0",
            "lstm.weight_hh_l0",
            "lstm.bias_ih_l0",
            "lstm.bias_hh_l0",
            "lstm.weight_ih_l1",
            "lstm.weight_hh_l1",
            "lstm.bias_ih_l1",
            "lstm.bias_hh_l1",
            "head.weight",
            "head.bias",
            "norm.input_mean",
            "norm.input_std",
            "norm.target_mean",
            "norm.target_std"
        ]
    );
}

#[test]
fn default_shapes_are_pytorchs() {
    let model = LstmPredictor::new(LstmConfig::default()).unwrap();
    let shapes: Vec<(String, Vec<usize>)> = model
        .named_tensors()
        .into_iter()
        .map(|t| (t.name, t.shape))
        .collect();
    let want: Vec<(&str, Vec<usize>)> = vec![
        ("lstm.weight_ih_l0", vec![200, 8]),
        ("lstm.weight_hh_l0", vec![200, 50]),
        ("lstm.bias_ih_l0", vec![200]),
        ("lstm.bias_hh_l0", vec![200]),
        ("lstm.weight_ih_l1", vec![200, 50]),
        ("lstm.weight_hh_l1", vec![200, 50]),
        ("lstm.bias_ih_l1", vec![200]),
        ("lstm.bias_hh_l1", vec![200]),
        ("head.weight", vec![4, 50]),
        ("head.bias", vec![4]),
        ("norm.input_mean", vec![8]),
        ("norm.input_std", vec![8]),
        ("norm.target_mean", vec![4]),
        ("norm.target_std", vec![4]),
    ];
    for ((n, s), (wn, ws)) in shapes.iter().zip(&want) {
        assert_eq!((n.as_str(), s), (*wn, ws));
    }
    let bound = 1.0 / 50f32.sqrt();
    for t in model.named_tensors().iter().take(10) {
        assert!(t.values.iter().all(|x| x.abs() <= bound), "{}", t.name);
    }
}

#[test]
fn dropout_only_acts_in_training() {
    let (windows, targets) = dataset(&circles(100));
    let run = |p: f32| {
        let mut model = LstmPredictor::new(LstmConfig::default()).unwrap();
        let before = model.predict(&windows[0]);
        model.set_dropout(p).unwrap();
        assert_eq!(
            model.predict(&windows[0]),
            before,
            "eval mode ignores dropout"
        );
        let cfg = TrainConfig {
            epochs: 1,
            ..quick_config()
        };
        model
            .train(&windows, &targets, &cfg, |_| {})
            .unwrap()
            .epochs[0]
            .train_loss
    };
    assert_ne!(run(0.0), run(0.3));
}

#[test]
fn early_stopping_restores_the_best_epoch() {
    let (windows, targets) = dataset(&circles(200));
    let mut model = LstmPredictor::new(LstmConfig::default()).unwrap();
    // A learning rate far too high makes the validation loss bounce.
    let cfg = TrainConfig {
        epochs: 40,
        lr: 0.2,
        early_stopping_patience: Some(2),
        ..quick_config()
    };
    let report = model.train(&windows, &targets, &cfg, |_| {}).unwrap();
    assert!(report.stopped_early, "{:?}", report.epochs);
    let best = report
        .epochs
        .iter()
        .min_by(|a, b| a.val_loss.unwrap().total_cmp(&b.val_loss.unwrap()))
        .unwrap();
    assert_eq!(report.final_epoch, best.epoch);
    assert_eq!(report.epochs.len(), best.epoch + 2);
    assert!((report.final_val_rmse.unwrap() - best.val_rmse.unwrap()).abs() < 1e-6);
}

#[test]
fn bad_inputs_and_files_are_errors() {
    let (windows, targets) = dataset(&circles(60));
    let mut model = LstmPredictor::new(LstmConfig::default()).unwrap();
    let cfg = quick_config();
    let err = model.train(&windows, &targets[1..], &cfg, |_| {});
    assert!(matches!(err, Err(NnError::InvalidArgument(_))));
    let err = model.train(&[], &[], &cfg, |_| {});
    assert!(matches!(err, Err(NnError::InvalidArgument(_))));
    assert!(LstmPredictor::new(LstmConfig {
        dropout: 1.0,
        ..LstmConfig::default()
    })
    .is_err());

    let dir = tempfile::tempdir().unwrap();
    assert!(matches!(
        LstmPredictor::load(dir.path().join("missing.safetensors")),
        Err(NnError::Io { .. })
    ));
    // A DQN file lacks the LSTM tensors.
    let dqn = dir.path().join("dqn.safetensors");
    arena_nn::Dqn::new(Default::default())
        .unwrap()
        .save(&dqn)
        .unwrap();
    let err = LstmPredictor::load(&dqn).unwrap_err();
    assert!(matches!(err, NnError::BadModelFile { .. }), "{err}");
    // Truncated file.
    let good = dir.path().join("good.safetensors");
    model.save(&good).unwrap();
    let bytes = std::fs::read(&good).unwrap();
    let cut = dir.path().join("cut.safetensors");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    assert!(matches!(
        LstmPredictor::load(&cut),
        Err(NnError::BadModelFile { .. })
    ));
}

/// Every instruction-set path this CPU has — among them the portable one, which runs on any CPU —
/// trains to the same weights and predictions as the portable path, up to rounding (the FMA
/// paths round `a·b + c` once, the portable path twice), over 30 steps with dropout and over
/// every batch width (a full batch, and 20 windows: padding lanes).
#[test]
fn every_instruction_set_path_agrees_with_the_portable_fallback() {
    use arena_nn::simd::Isa;
    use rand::SeedableRng;
    let (windows, targets) = dataset(&circles(140));
    let run = |isa: Isa| {
        let mut model = LstmPredictor::new(LstmConfig {
            seed: 3,
            ..LstmConfig::default()
        })
        .unwrap();
        assert_eq!(model.set_isa(isa), isa, "{isa:?} is available");
        let config = quick_config();
        let mut opt = model.optimizer(&config).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let mut losses = Vec::new();
        for step in 0..30 {
            let n = if step % 3 == 2 { 20 } else { 32 };
            let at = (step * 7) % (windows.len() - n);
            losses.push(
                model
                    .train_batch(
                        &mut opt,
                        &windows[at..at + n],
                        &targets[at..at + n],
                        Some(&mut rng),
                    )
                    .unwrap(),
            );
        }
        let params: Vec<f32> = model
            .named_tensors()
            .into_iter()
            .flat_map(|t| t.values)
            .collect();
        let predictions: Vec<f32> = windows
            .iter()
            .step_by(9)
            .flat_map(|w| model.predict(w))
            .collect();
        (losses, params, predictions)
    };
    let (l0, p0, y0) = run(Isa::Portable);
    let max_delta = |a: &[f32], b: &[f32]| {
        assert_eq!(a.len(), b.len());
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0f32, f32::max)
    };
    let mut checked = 0;
    for isa in Isa::ALL
        .into_iter()
        .filter(|i| i.is_available() && *i != Isa::Portable)
    {
        let (l, p, y) = run(isa);
        let (dl, dp, dy) = (max_delta(&l, &l0), max_delta(&p, &p0), max_delta(&y, &y0));
        eprintln!("{isa:?} vs portable: losses {dl:e}, weights {dp:e}, predictions {dy:e}");
        // Weights: Adam normalises every update, so rounding differences in a gradient near zero
        // show up at the scale of lr (5e-4 here) rather than of the gradient; 1e-4 allows for
        // that and still catches any wrong term (which moves weights by ~lr every step).
        assert!(
            dl < 1e-5 && dp < 1e-4 && dy < 1e-4,
            "{isa:?}: {dl:e} {dp:e} {dy:e}"
        );
        checked += 1;
    }
    // On this project's machines (x86-64 with AVX-512) both fast paths are compared.
    if cfg!(target_arch = "x86_64") && Isa::Avx2.is_available() {
        assert!(checked >= 1);
    }
}

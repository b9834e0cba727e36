//! Files written by PyTorch (`fixtures/make_fixtures.py`) load and reproduce PyTorch's outputs.

use std::path::PathBuf;

use arena_nn::simd::Isa;
use arena_nn::{
    Adam, AdamConfig, Dqn, DqnConfig, DqnSample, LstmPredictor, NamedTensor, TrainConfig, Window,
    N_OUTPUTS, STATE_DIM, WINDOW,
};
use serde_json::Value;

const TOL: f32 = 1e-5;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(name)
}

fn expected() -> Value {
    let text = std::fs::read_to_string(fixture("expected.json")).expect("expected.json");
    serde_json::from_str(&text).expect("valid json")
}

fn floats(v: &Value) -> Vec<f32> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number") as f32)
        .collect()
}

fn states(v: &Value) -> Vec<[f32; STATE_DIM]> {
    floats(v)
        .chunks_exact(STATE_DIM)
        .map(|c| c.try_into().expect("11"))
        .collect()
}

fn windows(v: &Value) -> Vec<Window> {
    floats(v)
        .chunks_exact(WINDOW * 8)
        .map(|w| std::array::from_fn(|t| std::array::from_fn(|j| w[t * 8 + j])))
        .collect()
}

fn assert_close(what: &str, got: &[f32], want: &[f32], tol: f32) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    let worst = got
        .iter()
        .zip(want)
        .map(|(g, w)| (g - w).abs())
        .fold(0f32, f32::max);
    eprintln!("{what}: max delta {worst:e}");
    assert!(
        worst <= tol,
        "{what}: max |Δ| = {worst:e} > {tol:e}\n got {got:?}\nwant {want:?}"
    );
}

#[test]
fn adam_l2_matches_pytorch() {
    let e = &expected()["adam"];
    let p0 = floats(&e["param0"]);
    let mut p = p0.clone();
    let mut opt = Adam::new(
        p.len(),
        AdamConfig {
            lr: e["lr"].as_f64().unwrap(),
            weight_decay: e["weight_decay"].as_f64().unwrap(),
            ..AdamConfig::default()
        },
    );
    for (k, (g, want)) in e["grads"]
        .as_array()
        .unwrap()
        .iter()
        .zip(e["params"].as_array().unwrap())
        .enumerate()
    {
        opt.step(&mut p, &floats(g));
        assert_close(&format!("adam step {}", k + 1), &p, &floats(want), 1e-6);
    }
}

#[test]
fn dqn_forward_matches_pytorch() {
    let e = &expected()["dqn_forward"];
    let dqn = Dqn::load(fixture("dqn_torch.safetensors"), DqnConfig::default()).unwrap();
    let got: Vec<f32> = states(&e["states"])
        .iter()
        .flat_map(|s| dqn.q_values(s))
        .collect();
    assert_close("q-values", &got, &floats(&e["q"]), TOL);
}

#[test]
fn dqn_train_steps_match_pytorch() {
    let root = expected();
    let e = &root["dqn_train"];
    let mut dqn = Dqn::load(fixture("dqn_torch.safetensors"), DqnConfig::default()).unwrap();
    let (s, s2) = (states(&e["state"]), states(&e["next_state"]));
    let (r, cr) = (floats(&e["reward"]), floats(&e["cr"]));
    let batch: Vec<DqnSample> = (0..s.len())
        .map(|i| DqnSample {
            state: s[i],
            action: e["action"][i].as_u64().unwrap() as usize,
            reward: r[i],
            cr: cr[i],
            next_state: s2[i],
        })
        .collect();
    let losses: Vec<f32> = (0..3).map(|_| dqn.train_step(&batch).unwrap()).collect();
    assert_close("losses", &losses, &floats(&e["losses"]), TOL);
    let got: Vec<f32> = states(&root["dqn_forward"]["states"])
        .iter()
        .flat_map(|s| dqn.q_values(s))
        .collect();
    assert_close("q-values after 3 steps", &got, &floats(&e["q_after"]), TOL);
}

#[test]
fn lstm_forward_matches_pytorch() {
    let e = &expected()["lstm_forward"];
    let model = LstmPredictor::load(fixture("lstm_torch.safetensors")).unwrap();
    assert_eq!(model.config().hidden, 50);
    assert_eq!(model.config().layers, 2);
    let got: Vec<f32> = windows(&e["windows"])
        .iter()
        .flat_map(|w| model.predict(w))
        .collect();
    assert_close("predictions", &got, &floats(&e["predictions"]), TOL);
}

#[test]
fn lstm_train_steps_match_pytorch() {
    let root = expected();
    let e = &root["lstm_train"];
    let mut model = LstmPredictor::load(fixture("lstm_torch.safetensors")).unwrap();
    let w = windows(&e["windows"]);
    let y: Vec<[f32; N_OUTPUTS]> = floats(&e["targets"])
        .chunks_exact(N_OUTPUTS)
        .map(|c| c.try_into().unwrap())
        .collect();
    let mut opt = model.optimizer(&TrainConfig::default()).unwrap();
    let losses: Vec<f32> = (0..2)
        .map(|_| model.train_batch(&mut opt, &w, &y, None).unwrap())
        .collect();
    assert_close("losses", &losses, &floats(&e["losses"]), TOL);
    let got: Vec<f32> = windows(&root["lstm_forward"]["windows"])
        .iter()
        .flat_map(|w| model.predict(w))
        .collect();
    assert_close(
        "predictions after 2 steps",
        &got,
        &floats(&e["predictions_after"]),
        TOL,
    );
}

/// The `lstm_masked` case of make_fixtures.py: the dropout masks PyTorch used (one set per Adam
/// step, multipliers in Rust's `[t][unit][window]` order), decoded from their hex keep bits.
fn masked_case_masks(e: &Value) -> Vec<Vec<f32>> {
    let scale = e["scale"].as_f64().unwrap() as f32;
    e["masks_hex"]
        .as_array()
        .unwrap()
        .iter()
        .map(|h| {
            h.as_str()
                .unwrap()
                .chars()
                .flat_map(|c| {
                    let d = c.to_digit(16).expect("hex digit");
                    (0..4).rev().map(move |k| ((d >> k) & 1) as f32 * scale)
                })
                .collect()
        })
        .collect()
}

fn targets4(v: &Value) -> Vec<[f32; N_OUTPUTS]> {
    floats(v)
        .chunks_exact(N_OUTPUTS)
        .map(|c| c.try_into().unwrap())
        .collect()
}

/// The float32 tensor `name` of lstm_masked_torch.safetensors.
fn torch_result(file: &safetensors::SafeTensors<'_>, name: &str, shape: &[usize]) -> Vec<f32> {
    let t = file.tensor(name).unwrap_or_else(|e| panic!("{name}: {e}"));
    assert_eq!(t.dtype(), safetensors::Dtype::F32, "{name}");
    assert_eq!(t.shape(), shape, "{name}: shape");
    t.data()
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes(b.try_into().unwrap()))
        .collect()
}

/// Every instruction-set path this CPU can run.
fn isas() -> Vec<Isa> {
    Isa::ALL.into_iter().filter(|i| i.is_available()).collect()
}

/// Compares every network tensor (not the `norm.*` statistics) with `prefix.<name>` of the
/// PyTorch results; returns the largest difference.
fn compare_tensors(
    what: &str,
    file: &safetensors::SafeTensors<'_>,
    prefix: &str,
    got: &[NamedTensor],
) -> f32 {
    let mut worst = 0f32;
    let mut n = 0;
    for t in got.iter().filter(|t| !t.name.starts_with("norm.")) {
        let want = torch_result(file, &format!("{prefix}.{}", t.name), &t.shape);
        assert_close(&format!("{what} {}", t.name), &t.values, &want, TOL);
        worst = t
            .values
            .iter()
            .zip(&want)
            .map(|(g, w)| (g - w).abs())
            .fold(worst, f32::max);
        n += 1;
    }
    assert_eq!(
        n, 10,
        "{what}: 10 tensors (2 layers × 4, head weight and bias)"
    );
    worst
}

/// The `lstm_masked` fixture: its expectations, batch, per-step masks and PyTorch's results
/// (`lstm_masked_torch.safetensors`, the bytes).
struct MaskedCase {
    expected: Value,
    windows: Vec<Window>,
    targets: Vec<[f32; N_OUTPUTS]>,
    masks: Vec<Vec<f32>>,
    results: Vec<u8>,
}

impl MaskedCase {
    fn read() -> Self {
        let expected = expected()["lstm_masked"].clone();
        Self {
            windows: windows(&expected["windows"]),
            targets: targets4(&expected["targets"]),
            masks: masked_case_masks(&expected),
            results: std::fs::read(fixture("lstm_masked_torch.safetensors")).unwrap(),
            expected,
        }
    }
}

#[test]
fn lstm_masked_gradients_match_pytorch() {
    let case = MaskedCase::read();
    let (e, w, y, masks) = (&case.expected, &case.windows, &case.targets, &case.masks);
    let file = safetensors::SafeTensors::deserialize(&case.results).unwrap();
    assert_eq!(w.len(), 8);
    assert_eq!(masks[0].len(), WINDOW * 50 * w.len());
    let want_loss = floats(&e["losses"])[0];
    for isa in isas() {
        let mut model = LstmPredictor::load(fixture("lstm_torch.safetensors")).unwrap();
        assert_eq!(model.set_isa(isa), isa);
        let (loss, grads) = model.gradients(w, y, Some(&masks[0])).unwrap();
        let name = isa.name();
        assert_close(&format!("{name} masked loss"), &[loss], &[want_loss], TOL);
        let worst = compare_tensors(&format!("{name} gradient"), &file, "grad", &grads);
        eprintln!("{name}: gradients with dropout masks, max delta over all tensors {worst:e}");
    }
    // The masks matter: without them the gradients are far from PyTorch's masked ones.
    let mut model = LstmPredictor::load(fixture("lstm_torch.safetensors")).unwrap();
    let (_, grads) = model.gradients(w, y, None).unwrap();
    let off = max_delta(&file, "grad", &grads);
    eprintln!("without the masks the gradients differ by up to {off:e}");
    assert!(
        off > 100.0 * TOL,
        "the fixture's masks change the gradients by only {off:e}"
    );
}

/// The largest difference between the network tensors and `prefix.<name>` of the results.
fn max_delta(file: &safetensors::SafeTensors<'_>, prefix: &str, got: &[NamedTensor]) -> f32 {
    got.iter()
        .filter(|t| !t.name.starts_with("norm."))
        .flat_map(|t| {
            let want = torch_result(file, &format!("{prefix}.{}", t.name), &t.shape);
            t.values
                .iter()
                .zip(want)
                .map(|(g, w)| (g - w).abs())
                .collect::<Vec<_>>()
        })
        .fold(0f32, f32::max)
}

#[test]
fn lstm_masked_adam_steps_match_pytorch() {
    let case = MaskedCase::read();
    let (e, w, y, masks) = (&case.expected, &case.windows, &case.targets, &case.masks);
    let file = safetensors::SafeTensors::deserialize(&case.results).unwrap();
    let want_losses = floats(&e["losses"]);
    let steps = e["adam"]["steps"].as_u64().unwrap() as usize;
    assert!(steps >= 10 && masks.len() == steps && want_losses.len() == steps);
    let config = TrainConfig::default();
    assert_eq!(config.lr, e["adam"]["lr"].as_f64().unwrap());
    assert_eq!(
        config.weight_decay,
        e["adam"]["weight_decay"].as_f64().unwrap()
    );
    for isa in isas() {
        let mut model = LstmPredictor::load(fixture("lstm_torch.safetensors")).unwrap();
        assert_eq!(model.set_isa(isa), isa);
        let mut opt = model.optimizer(&config).unwrap();
        let losses: Vec<f32> = masks
            .iter()
            .map(|m| model.train_batch_with_masks(&mut opt, w, y, m).unwrap())
            .collect();
        let name = isa.name();
        assert_close(&format!("{name} masked losses"), &losses, &want_losses, TOL);
        let worst = compare_tensors(
            &format!("{name} after {steps} steps"),
            &file,
            "after",
            &model.named_tensors(),
        );
        eprintln!("{name}: weights after {steps} masked Adam steps, max delta {worst:e}");
    }
    // The steps moved the weights far more than the tolerance.
    let start = LstmPredictor::load(fixture("lstm_torch.safetensors")).unwrap();
    let moved = max_delta(&file, "after", &start.named_tensors());
    eprintln!("the weights moved by up to {moved:e} in {steps} steps");
    assert!(moved > 100.0 * TOL, "the weights moved by only {moved:e}");
}

//! Files written by PyTorch (`fixtures/make_fixtures.py`) load and reproduce PyTorch's outputs.

use std::path::PathBuf;

use arena_nn::{
    Adam, AdamConfig, Dqn, DqnConfig, DqnSample, LstmPredictor, TrainConfig, Window, N_OUTPUTS,
    STATE_DIM, WINDOW,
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

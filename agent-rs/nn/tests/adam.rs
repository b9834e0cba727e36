//! The L2 Adam against a step-by-step hand computation (the PyTorch comparison is in
//! `pytorch_parity.rs`).

use arena_nn::{Adam, AdamConfig};

/// PyTorch's `torch.optim.Adam` update with L2 weight decay, written out in f64.
fn reference(p0: &[f64], grads: &[Vec<f64>], lr: f64, wd: f64) -> Vec<Vec<f64>> {
    let (b1, b2, eps) = (0.9f64, 0.999f64, 1e-8f64);
    let mut p = p0.to_vec();
    let mut m = vec![0.0; p.len()];
    let mut v = vec![0.0; p.len()];
    let mut out = Vec::new();
    for (t, g) in grads.iter().enumerate() {
        let t = (t + 1) as i32;
        for j in 0..p.len() {
            let g = g[j] + wd * p[j]; // L2: the decay goes through the moments
            m[j] = b1 * m[j] + (1.0 - b1) * g;
            v[j] = b2 * v[j] + (1.0 - b2) * g * g;
            let m_hat = m[j] / (1.0 - b1.powi(t));
            let v_hat = v[j] / (1.0 - b2.powi(t));
            p[j] -= lr * m_hat / (v_hat.sqrt() + eps);
        }
        out.push(p.clone());
    }
    out
}

/// Runs our Adam with the gradients `g_k` and returns θ after each step.
fn ours(p0: &[f64], grads: &[Vec<f64>], lr: f64, wd: f64) -> Vec<Vec<f64>> {
    let mut p: Vec<f32> = p0.iter().map(|&x| x as f32).collect();
    let mut opt = Adam::new(
        p.len(),
        AdamConfig {
            lr,
            weight_decay: wd,
            ..AdamConfig::default()
        },
    );
    grads
        .iter()
        .map(|g| {
            let g: Vec<f32> = g.iter().map(|&x| x as f32).collect();
            opt.step(&mut p, &g);
            p.iter().map(|&x| x as f64).collect()
        })
        .collect()
}

#[test]
fn two_steps_by_hand() {
    // p0 = [1, −2], lr 0.1, wd 0.5, g1 = [0.5, 1], g2 = [−1, 0.25].
    // Step 1: g' = g + wd·p = [1, 0]; m = [0.1, 0]; v = [0.001, 0]; m̂ = [1, 0]; v̂ = [1, 0];
    //         θ = [1 − 0.1·1/(1 + 1e−8), −2 − 0] = [0.9, −2].
    // Step 2: g' = [−1 + 0.45, 0.25 − 1] = [−0.55, −0.75];
    //         m = 0.9·[0.1, 0] + 0.1·g' = [0.035, −0.075];
    //         v = 0.999·[0.001, 0] + 0.001·[0.3025, 0.5625] = [0.0013015, 0.0005625];
    //         m̂ = m / 0.19 = [0.18421053, −0.39473684]; v̂ = v / 0.001999 = [0.65107554, 0.28139070];
    //         θ −= 0.1·m̂/√v̂ = [0.02282947, −0.07441411] → [0.87717053, −1.92558589].
    let grads = vec![vec![0.5, 1.0], vec![-1.0, 0.25]];
    let got = ours(&[1.0, -2.0], &grads, 0.1, 0.5);
    let want = [[0.9, -2.0], [0.877_170_53, -1.925_585_89]];
    for (g, w) in got.iter().zip(&want) {
        for (a, b) in g.iter().zip(w) {
            assert!((a - b).abs() < 1e-6, "got {g:?}, want {w:?}");
        }
    }
}

#[test]
fn many_steps_match_the_reference() {
    let p0 = [0.3, -0.7, 1.5, 0.0, -2.5];
    let grads: Vec<Vec<f64>> = (0..20)
        .map(|t| {
            (0..5)
                .map(|j| ((t * 7 + j * 3) % 11) as f64 / 5.0 - 1.0)
                .collect()
        })
        .collect();
    for wd in [0.0, 1e-5, 0.1] {
        let got = ours(&p0, &grads, 0.01, wd);
        let want = reference(&p0, &grads, 0.01, wd);
        for (step, (g, w)) in got.iter().zip(&want).enumerate() {
            for (a, b) in g.iter().zip(w) {
                assert!(
                    (a - b).abs() < 2e-6,
                    "wd {wd} step {step}: got {g:?}, want {w:?}"
                );
            }
        }
    }
}

#[test]
fn weight_decay_is_l2_not_decoupled() {
    // With a zero gradient, L2 Adam still moves θ by about lr (the decay is normalised by √v̂),
    // whereas decoupled AdamW would move it by lr·wd·θ only.
    let got = ours(&[2.0], &[vec![0.0]], 0.01, 0.1);
    assert!((got[0][0] - (2.0 - 0.01)).abs() < 1e-6, "{got:?}");
}

#[test]
fn steps_count_and_the_learning_rate_can_change() {
    let mut opt = Adam::new(2, AdamConfig::default());
    let mut p = [1f32, 2.0];
    opt.step(&mut p, &[1.0, 1.0]);
    assert_eq!(opt.steps(), 1);
    opt.set_learning_rate(0.5);
    assert_eq!(opt.config().lr, 0.5);
    opt.reset();
    assert_eq!(opt.steps(), 0);
}

#[test]
fn defaults_are_pytorchs() {
    let c = AdamConfig::default();
    assert_eq!(
        (c.lr, c.beta1, c.beta2, c.eps, c.weight_decay),
        (1e-3, 0.9, 0.999, 1e-8, 0.0)
    );
}

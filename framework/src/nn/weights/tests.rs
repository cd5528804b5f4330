use super::*;
use rand::{rngs::StdRng, Rng, SeedableRng};

/// The public two-thread workspaces split every matmul of width ≥ 64 by output
/// columns; each output is the same dot product, so inference, the traced forward,
/// the parameter gradients and the input gradient are the bits of one thread. At the
/// paper's width (512 × 512 hidden layers).
#[test]
fn two_thread_workspaces_give_the_bits_of_one() {
    let shape = MlpShape {
        input: 37,
        hidden: vec![512, 512],
        output: 3,
        nets: 2,
        layer_norm: false,
    };
    let mut rng = StdRng::seed_from_u64(11);
    let w = MlpWeights::init(shape, None, &mut rng).unwrap();
    let batch = 9;
    let x: Vec<f32> = (0..batch * 37).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let dy: Vec<f32> = (0..batch * 2 * 3)
        .map(|_| rng.gen_range(-1.0..1.0))
        .collect();
    let run = |threads: usize| {
        let y = w
            .forward(&x, batch, &mut Workspace::with_threads(threads))
            .unwrap()
            .to_vec();
        let mut tr = TrainWorkspace::with_threads(threads);
        let yt = w.forward_traced(&x, batch, &mut tr).unwrap().to_vec();
        let mut grads = vec![0.0f32; w.params().len()];
        let mut dx = vec![0.0f32; batch * 30];
        w.backward_traced(&x, &mut tr, &dy, Some(&mut grads), Some((5..35, &mut dx)))
            .unwrap();
        (y, yt, grads, dx)
    };
    assert!(
        Workspace::with_threads(2).par.two(),
        "no second thread to test"
    );
    let (one, two) = (run(1), run(2));
    assert_eq!(one.0, one.1, "inference and the traced forward agree");
    assert!(one.2.iter().any(|&g| g != 0.0) && one.3.iter().any(|&g| g != 0.0));
    let bits = |v: &[f32]| v.iter().map(|a| a.to_bits()).collect::<Vec<_>>();
    for (a, b, what) in [
        (&one.0, &two.0, "inference"),
        (&one.1, &two.1, "traced forward"),
        (&one.2, &two.2, "parameter gradients"),
        (&one.3, &two.3, "input gradient"),
    ] {
        assert_eq!(bits(a), bits(b), "{what}");
    }
}

/// The LayerNorm backward pass (parameter and input gradients of an ensemble with
/// `Linear → LayerNorm → ReLU` hidden layers) against central differences of
/// `L = Σ dy ⊙ f(x)`.
#[test]
fn layer_norm_gradients_match_central_differences() {
    for ln in [false, true] {
        fd_check(ln);
    }
}

fn fd_check(layer_norm: bool) {
    let shape = MlpShape {
        input: 5,
        hidden: vec![12, 7],
        output: 2,
        nets: 2,
        layer_norm,
    };
    let mut rng = StdRng::seed_from_u64(5);
    let net = MlpWeights::init(shape, None, &mut rng).unwrap();
    let batch = 4;
    let x: Vec<f32> = (0..batch * 5).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let dy: Vec<f32> = (0..batch * 4).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let loss = |w: &MlpWeights, x: &[f32]| -> f64 {
        let mut ws = Workspace::default();
        let y = w.forward(x, batch, &mut ws).unwrap();
        y.iter()
            .zip(&dy)
            .map(|(a, b)| f64::from(*a) * f64::from(*b))
            .sum()
    };
    let mut tr = TrainWorkspace::default();
    let y = net.forward_traced(&x, batch, &mut tr).unwrap().to_vec();
    assert_eq!(
        y,
        net.forward(&x, batch, &mut Workspace::default())
            .unwrap()
            .to_vec()
    );
    let mut grads = vec![0.0f32; net.num_params()];
    let mut dx = vec![0.0f32; batch * 5];
    net.backward_traced(&x, &mut tr, &dy, Some(&mut grads), Some((0..5, &mut dx)))
        .unwrap();
    let h = 2e-3f32;
    let (mut err, mut norm) = (0.0f64, 0.0f64);
    for (i, g) in grads.iter().enumerate() {
        let (mut up, mut down) = (net.clone(), net.clone());
        up.data[i] += h;
        down.data[i] -= h;
        let fd = (loss(&up, &x) - loss(&down, &x)) / (2.0 * f64::from(h));
        err += (fd - f64::from(*g)).powi(2);
        norm += fd * fd;
    }
    assert!(
        err.sqrt() < 1e-2 * norm.sqrt(),
        "parameters: {} vs {}",
        err.sqrt(),
        norm.sqrt()
    );
    let (mut err, mut norm) = (0.0f64, 0.0f64);
    for i in 0..x.len() {
        let (mut up, mut down) = (x.clone(), x.clone());
        up[i] += h;
        down[i] -= h;
        let fd = (loss(&net, &up) - loss(&net, &down)) / (2.0 * f64::from(h));
        err += (fd - f64::from(dx[i])).powi(2);
        norm += fd * fd;
    }
    assert!(
        err.sqrt() < 1e-2 * norm.sqrt(),
        "inputs: {} vs {}",
        err.sqrt(),
        norm.sqrt()
    );
    if !layer_norm {
        return;
    }
    // Each hidden group is normalised: mean 0, variance 1 before the ReLU.
    let acts0 = &tr.ln[0].yhat;
    for g in acts0.chunks_exact(12) {
        let m = g.iter().map(|&v| f64::from(v)).sum::<f64>() / 12.0;
        let v = g.iter().map(|&v| (f64::from(v) - m).powi(2)).sum::<f64>() / 12.0;
        assert!(
            m.abs() < 1e-5 && (v - 1.0).abs() < 1e-3,
            "mean {m}, variance {v}"
        );
    }
}

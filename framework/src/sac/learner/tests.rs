//! The hand-written gradients against dfdx's tape on the same losses (dfdx's
//! ensemble op is itself checked against an f64 reference in `nn::trainable`).
use super::*;
use crate::nn::{GradMode, Mat, TrainableMlp};
use crate::sac::actor::HALF_LN_2PI;
use dfdx::prelude::*;

type Ot = OwnedTape<f32, Cpu>;

fn rel_close(a: &[f32], b: &[f32], tol: f32, what: &str) {
    assert_eq!(a.len(), b.len(), "{what}");
    let scale = b.iter().fold(0.0f32, |m, x| m.max(x.abs())).max(1e-6);
    for (i, (x, y)) in a.iter().zip(b).enumerate() {
        assert!(
            (x - y).abs() <= tol * scale,
            "{what}[{i}]: {x} vs {y} (scale {scale})"
        );
    }
}

/// The dfdx-tape critic loss gradient.
fn dfdx_critic_grads(sac: &Sac, batch: &Batch, y: &[f32]) -> Vec<f32> {
    let dev = Cpu::default();
    let net = TrainableMlp::new(sac.critics.net.clone(), &dev).unwrap();
    let b = batch.len;
    let tk = y.len() / b;
    let mut rows = Vec::new();
    Sac::critic_rows(&batch.u, &batch.input, b, &mut rows);
    let w = rows.len() / b;
    let x: Mat = dev.tensor_from_vec(rows, (b, w));
    let q = net
        .forward(x.traced(Gradients::leaky()), GradMode::Params)
        .unwrap();
    let yt: Mat = dev.tensor_from_vec(y.to_vec(), (b, tk));
    let loss = (q - yt).square().mean() * (tk as f32);
    let mut grads = loss.backward();
    net.params()
        .iter()
        .flat_map(|p| grads.get_or_alloc_mut(p).unwrap().to_vec())
        .collect()
}

/// The dfdx-tape actor loss gradient (the pre-rewrite implementation) for noise `xi`.
fn dfdx_actor_grads(sac: &Sac, batch: &Batch, xi: &[f32]) -> (Vec<f32>, Vec<f32>) {
    let dev = Cpu::default();
    let actor_net = TrainableMlp::new((*sac.actor.net).clone(), &dev).unwrap();
    let critic = TrainableMlp::new(sac.critics.net.clone(), &dev).unwrap();
    let (b, m, k, t) = (batch.len, sac.act_dim, sac.spec.len(), sac.twins);
    let d = sac.obs_dim + m;
    let x: Mat = dev.tensor_from_vec(batch.input.clone(), (b, d));
    let out = actor_net
        .forward(x.clone().traced(Gradients::leaky()), GradMode::Params)
        .unwrap();
    let (out, tape) = out.split_tape();
    let mean = out.clone().put_tape(tape).slice((.., 0..m));
    let z = out.retaped::<Ot>().slice((.., m..2 * m));
    let (lo, hi) = (sac.cfg.log_std_min, sac.cfg.log_std_max);
    let log_std = (z.tanh() + 1.0) * (0.5 * (hi - lo)) + lo;
    let (log_std, tape) = log_std.split_tape();
    let std = log_std.clone().put_tape(tape).exp();
    let log_std = log_std.retaped::<Ot>();
    let c0: Vec<f32> = xi
        .iter()
        .map(|xi| -0.5 * xi * xi - HALF_LN_2PI - 2.0 * std::f32::consts::LN_2)
        .collect();
    let xit: Mat = dev.tensor_from_vec(xi.to_vec(), (b, m));
    let c0: Mat = dev.tensor_from_vec(c0, (b, m));
    let pre = mean + std * xit;
    let (pre, tape) = pre.split_tape();
    let u = pre.clone().put_tape(tape).tanh();
    let z2 = pre.retaped::<Ot>() * (-2.0);
    let (z2, tape) = z2.split_tape();
    let z2_lin = z2.clone().put_tape(tape);
    let softplus = z2.retaped::<Ot>().relu() + (z2.retaped::<Ot>().abs().negate().exp() + 1.0).ln();
    let elem = softplus * 2.0 - log_std - z2_lin + c0;
    let logp = elem.sum::<(usize,), Axis<1>>();
    let logp_v = logp.as_vec();
    let xu = (u, x).concat_along(Axis::<1>);
    let q = critic.forward(xu, GradMode::Input(0..m)).unwrap();
    let qmin = if t == 1 {
        q
    } else {
        let (q, tape) = q.split_tape();
        let mut acc = q.clone().put_tape(tape).slice((.., 0..k));
        for tt in 1..t {
            let next = q.retaped::<Ot>().slice((.., tt * k..(tt + 1) * k));
            acc = acc.minimum(next);
        }
        acc
    };
    let wt: Tensor<(usize,), f32, Cpu> = dev.tensor_from_vec(sac.weights.clone(), (k,));
    let wb = wt.broadcast_like::<_, Axis<0>>(&(b, k));
    let qw = (qmin * wb).sum::<(usize,), Axis<1>>();
    let loss = (logp * sac.alpha - qw).mean();
    let mut grads = loss.backward();
    let g = actor_net
        .params()
        .iter()
        .flat_map(|p| grads.get_or_alloc_mut(p).unwrap().to_vec())
        .collect();
    (g, logp_v)
}

fn check(cfg: SacConfig, spec: RewardSpec) {
    let (obs, m, b) = (5usize, 3usize, 16usize);
    let mut sac = Sac::new(cfg, obs, m, spec.clone()).unwrap();
    let mut rng = SeededRng::seed_from_u64(11);
    let k = spec.len();
    let mut fill = |n: usize, lo: f32, hi: f32| -> Vec<f32> {
        (0..n).map(|_| rng.gen_range(lo..hi)).collect()
    };
    let batch = Batch {
        len: b,
        input: fill(b * (obs + m), -1.0, 1.0),
        u: fill(b * m, -0.99, 0.99),
        reward: fill(b * k, -1.0, 0.0),
        next_input: fill(b * (obs + m), -1.0, 1.0),
        not_done: vec![1.0; b],
    };
    // Move off the initial weights (larger actor outputs) before checking.
    for _ in 0..30 {
        sac.update(&batch).unwrap();
    }
    // Gradients of one update, nothing applied yet.
    let rng0 = sac.rng.clone();
    sac.compute(&batch).unwrap();
    let want = dfdx_critic_grads(&sac, &batch, &sac.s.critic.y);
    rel_close(&sac.s.critic.grads, &want, 1e-4, "critic gradient");
    let (want, logp) = dfdx_actor_grads(&sac, &batch, &sac.s.actor.xi);
    rel_close(&sac.s.actor.logp, &logp, 1e-5, "log pi");
    rel_close(&sac.s.actor.grads, &want, 1e-4, "actor gradient");
    sac.rng = rng0;
}

#[test]
fn hand_written_gradients_match_dfdx_tape() {
    let small = SacConfig {
        actor_hidden: vec![16, 12],
        critic_hidden: vec![12, 16],
        lr_actor: 3e-3,
        lr_critic: 3e-3,
        init_alpha: 0.2,
        seed: 4,
        // The plain losses (the guards change them on purpose; LayerNorm is checked
        // against central differences in `nn::weights`).
        guards: super::super::Guards::none(),
        ..Default::default()
    };
    let two = RewardSpec::new([("a", 1.0), ("b", 3.0)]).unwrap();
    check(small.clone(), two.clone());
    check(
        SacConfig {
            gamma: 0.9,
            twin_critics: Some(true),
            ..small.clone()
        },
        two,
    );
    check(small, RewardSpec::single());
}

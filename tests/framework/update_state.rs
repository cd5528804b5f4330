//! The learner's update is all-or-nothing, its state resumes bit-identically, and its
//! configuration errors are their own kind.

use super::common::small_sac;
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use rdrl::{
    Batch, Checkpoint, CriticSet, LearnError, Learner, ResidualActor, RewardSpec, Sac, SacConfig,
};

fn two_components() -> RewardSpec {
    RewardSpec::new([("a", 1.0), ("b", 3.0)]).unwrap()
}

fn random_batch(rng: &mut StdRng, len: usize, k: usize) -> Batch {
    let mut fill = |n: usize, lo: f32, hi: f32| -> Vec<f32> {
        (0..n).map(|_| rng.gen_range(lo..hi)).collect()
    };
    Batch {
        len,
        input: fill(len * 4, -1.0, 1.0),
        u: fill(len * 2, -0.99, 0.99),
        reward: fill(len * k, -1.0, 0.0),
        next_input: fill(len * 4, -1.0, 1.0),
        not_done: (0..len)
            .map(|i| if i % 5 == 0 { 0.0 } else { 1.0 })
            .collect(),
    }
}

/// Actor, critic and target weights, `log α` and `α`, and the update count, as bits.
type Snapshot = (Vec<u32>, Vec<u32>, Option<Vec<u32>>, u32, u64, i32);

/// Every weight and optimiser-visible scalar, as bits.
fn snapshot(sac: &Sac) -> Snapshot {
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    (
        bits(sac.actor().weights().params()),
        bits(sac.critics().weights().params()),
        sac.critics().target_weights().map(|t| bits(t.params())),
        sac.log_alpha().to_bits(),
        sac.alpha().to_bits(),
        sac.updates(),
    )
}

#[test]
fn an_update_failing_after_the_critic_part_changes_nothing() {
    let mut rng = StdRng::seed_from_u64(1);
    let batch = random_batch(&mut rng, 32, 2);
    for gamma in [0.0, 0.5] {
        // α = 1e300 is inf in f32: α log π is not finite, the critic loss is.
        let huge = SacConfig {
            init_alpha: 1e300,
            gamma,
            ..small_sac(0)
        };
        let mut sac = Sac::new(huge.clone(), 2, 2, two_components()).unwrap();
        if gamma == 0.0 {
            // The critic part of this very update is fine on its own (same weights).
            let mut ok = Sac::new(
                SacConfig {
                    init_alpha: 0.05,
                    ..huge.clone()
                },
                2,
                2,
                two_components(),
            )
            .unwrap();
            let st = ok.update(&batch).unwrap();
            assert!(st.critic_loss.iter().all(|c| c.is_finite()));
        }
        let before = snapshot(&sac);
        let mut rng_a = StdRng::seed_from_u64(3);
        let x = [0.1f32, -0.2, 0.3, 0.4];
        let mut u0 = [0.0f32; 2];
        sac.actor().sample(&x, &mut rng_a, &mut u0).unwrap();
        let err = sac.update(&batch).unwrap_err();
        match &err {
            // γ = 0: the failure is in the actor part, after the critic gradients; with
            // γ > 0 already the bootstrapped target (α log π') is not finite.
            LearnError::NonFinite(what) => assert!(
                what.starts_with(if gamma == 0.0 {
                    "actor"
                } else {
                    "critic target"
                }),
                "{what}"
            ),
            e => panic!("unexpected error {e}"),
        }
        assert_eq!(
            snapshot(&sac),
            before,
            "γ = {gamma}: weights changed on error"
        );
        assert_eq!(sac.updates(), 0);
        // A second try fails the same way: nothing (not even the noise stream) moved.
        assert_eq!(sac.update(&batch).unwrap_err(), err);
        assert_eq!(snapshot(&sac), before);
    }
}

#[test]
fn config_errors_are_config_errors() {
    let err = Sac::new(
        SacConfig {
            gamma: 1.5,
            ..small_sac(0)
        },
        2,
        2,
        RewardSpec::single(),
    )
    .unwrap_err();
    match err {
        LearnError::Config(e) => assert_eq!(e.field, "gamma"),
        e => panic!("expected a config error, got {e}"),
    }
    assert!(matches!(
        Sac::new(
            SacConfig {
                threads: 0,
                ..small_sac(0)
            },
            2,
            2,
            RewardSpec::single()
        ),
        Err(LearnError::Config(_))
    ));
}

#[test]
fn saved_state_resumes_bit_identically() {
    for gamma in [0.0, 0.5] {
        let cfg = SacConfig {
            gamma,
            ..small_sac(5)
        };
        let mut rng = StdRng::seed_from_u64(7);
        let batches: Vec<Batch> = (0..12).map(|_| random_batch(&mut rng, 32, 2)).collect();
        let mut a = Sac::new(cfg.clone(), 2, 2, two_components()).unwrap();
        for b in &batches[..6] {
            a.update(b).unwrap();
        }
        let mut ckpt = Checkpoint::default();
        a.save_state("sac", &mut ckpt).unwrap();
        // Through the file format, as a resumed run reads it.
        let ckpt = Checkpoint::from_bytes(&ckpt.to_bytes().unwrap()).unwrap();

        // Refusals change nothing: another config, another shape, another prefix.
        let mut other = Sac::new(
            SacConfig {
                lr_actor: 2e-3,
                ..cfg.clone()
            },
            2,
            2,
            two_components(),
        )
        .unwrap();
        let before = snapshot(&other);
        assert!(other.load_state("sac", &ckpt).is_err());
        assert!(other.load_state("nope", &ckpt).is_err());
        assert_eq!(snapshot(&other), before);
        let mut narrow = Sac::new(
            SacConfig {
                actor_hidden: vec![8],
                ..cfg.clone()
            },
            2,
            2,
            two_components(),
        )
        .unwrap();
        let before = snapshot(&narrow);
        assert!(narrow.load_state("sac", &ckpt).is_err());
        assert_eq!(snapshot(&narrow), before);
        let mut single = Sac::new(cfg.clone(), 2, 2, RewardSpec::single()).unwrap();
        assert!(single.load_state("sac", &ckpt).is_err());

        let mut b = Sac::new(cfg.clone(), 2, 2, two_components()).unwrap();
        b.load_state("sac", &ckpt).unwrap();
        assert_eq!(snapshot(&b), snapshot(&a));
        for batch in &batches[6..] {
            let sa = a.update(batch).unwrap();
            let sb = b.update(batch).unwrap();
            assert_eq!(sa, sb, "γ = {gamma}: update stats differ after resume");
            assert_eq!(snapshot(&a), snapshot(&b), "γ = {gamma}: weights differ");
        }
        assert_eq!(a.updates(), 12);
        let x = [0.3f32, -0.1, 0.2, 0.0];
        let (mut ua, mut ub) = ([0.0f32; 2], [0.0f32; 2]);
        a.actor().mode(&x, &mut ua).unwrap();
        b.actor().mode(&x, &mut ub).unwrap();
        assert_eq!(ua, ub);
        assert_eq!(
            a.critics().q_weighted(&x, &ua).unwrap().to_bits(),
            b.critics().q_weighted(&x, &ub).unwrap().to_bits()
        );
    }
}

/// Splitting every matmul's output columns over two threads changes no bit: each output
/// element is the same dot product in the same order, only computed by another thread.
/// At the paper's sizes (`SacConfig::rdrl_paper`'s 512 × 512 networks, its batch of 128),
/// where the kernels block and split as they do in the paper's runs.
#[test]
fn two_matmul_threads_give_the_bits_of_one() {
    let paper = SacConfig::rdrl_paper();
    assert_eq!(paper.critic_hidden, vec![512, 512]);
    let mut rng = StdRng::seed_from_u64(5);
    let batch = rdrl::TrainConfig::rdrl_paper().batch_size;
    assert_eq!(batch, 128);
    let batches: Vec<Batch> = (0..12).map(|_| random_batch(&mut rng, batch, 2)).collect();
    let run = |threads: usize, gamma: f64| -> Snapshot {
        let cfg = SacConfig {
            actor_hidden: paper.actor_hidden.clone(),
            critic_hidden: paper.critic_hidden.clone(),
            gamma,
            threads,
            ..small_sac(2)
        };
        let mut sac = Sac::new(cfg, 2, 2, two_components()).unwrap();
        for b in &batches {
            sac.update(b).unwrap();
        }
        snapshot(&sac)
    };
    for gamma in [0.0, 0.9] {
        assert_eq!(run(1, gamma), run(2, gamma), "γ = {gamma}");
    }
}

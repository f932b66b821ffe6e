//! Gradient checks, a hand-computed update, and bit-identity tests of the learner.

#![allow(clippy::needless_range_loop)]

use super::*;
use crate::settings::{Algorithm, Combine, CriticLoss, NoiseGeometry, Smoothing};

const OBS: [usize; 3] = [3, 2, 4];
const ACT: [usize; 3] = [2, 3, 2];

fn small_settings(agents: Vec<AgentSettings>, batch: usize) -> Settings {
    Settings {
        batch,
        hidden: vec![5, 4],
        episode_len: 1,
        buffer: 64,
        seed: 11,
        agents,
        ..Settings::default()
    }
}

fn random_replay(n: usize, seed: u64, obs: &[usize], act: &[usize]) -> Replay {
    let mut rng = Rng::new(seed);
    let mut r = Replay::new(64, obs, act).unwrap();
    let (ow, aw, na) = (
        obs.iter().sum::<usize>(),
        act.iter().sum::<usize>(),
        obs.len(),
    );
    for t in 0..n {
        let o: Vec<f32> = (0..ow).map(|_| rng.uniform(-1.0, 1.0) as f32).collect();
        let a: Vec<f32> = (0..aw).map(|_| rng.uniform(0.0, 1.0) as f32).collect();
        let rw: Vec<f64> = (0..na).map(|_| rng.uniform(-2.0, 1.0)).collect();
        let o2: Vec<f32> = (0..ow).map(|_| rng.uniform(-1.0, 1.0) as f32).collect();
        let d: Vec<bool> = (0..na).map(|k| (t + k) % 3 == 0).collect();
        r.push(&o, &a, &rw, &o2, &d);
    }
    r
}

/// Moves every parameter by a small random amount, so that no bias is exactly zero: with zero
/// biases a row whose hidden units are all off puts the next layer exactly on a ReLU kink,
/// where a central difference is not a derivative.
fn jitter(l: &mut Learner<f64>) {
    let mut rng = Rng::new(77);
    l.visit_tensors_mut(|name, t| {
        if !name.contains("adam") {
            t.iter_mut().for_each(|v| *v += rng.uniform(-0.1, 0.1));
        }
    });
}

/// Perturbs every parameter of `params(learner)` by ±1e-6 and compares the central
/// difference of `loss` with `grad`. In f64 the truncation error is ~1e-12 and the rounding
/// error ~1e-10, so 1e-6 relative leaves ample room while catching any wiring mistake.
fn check_grad(
    learner: &mut Learner<f64>,
    grad: &[f64],
    params: impl Fn(&mut Learner<f64>) -> &mut [f64],
    loss: impl Fn(&mut Learner<f64>) -> f64,
    what: &str,
) {
    let n = params(learner).len();
    assert_eq!(n, grad.len());
    let eps = 1e-6;
    let mut nonzero = 0;
    for k in 0..n {
        let p0 = params(learner)[k];
        params(learner)[k] = p0 + eps;
        let lp = loss(learner);
        params(learner)[k] = p0 - eps;
        let lm = loss(learner);
        params(learner)[k] = p0;
        let fd = (lp - lm) / (2.0 * eps);
        assert!(
            (fd - grad[k]).abs() <= 1e-6 * (1.0 + fd.abs()),
            "{what} param {k}: fd {fd} vs analytic {}",
            grad[k]
        );
        nonzero += (grad[k] != 0.0) as usize;
    }
    assert!(
        nonzero > n / 5,
        "{what}: too few non-zero gradients ({nonzero}/{n})"
    );
}

#[test]
fn critic_loss_gradients_match_finite_differences() {
    let replay = random_replay(20, 1, &OBS, &ACT);
    let mut configs = vec![];
    for u in [1, 4] {
        for phi in [0.0, 0.5, 1.0] {
            configs.push(AgentSettings {
                phi,
                ..AgentSettings::maddpg_pc(u)
            });
        }
    }
    configs.push(AgentSettings {
        critic_loss: CriticLoss::Sum,
        ..AgentSettings::maddpg_pc(4)
    });
    configs.push(AgentSettings::matd3());
    configs.push(AgentSettings {
        critics: 3,
        ..AgentSettings::ddpg()
    });
    for cfg in configs {
        let mut l: Learner<f64> = Learner::new(&small_settings(vec![cfg], 6), &OBS, &ACT).unwrap();
        jitter(&mut l);
        for i in [0, 2] {
            l.prepare(i, &replay);
            l.critic_loss_grad(i);
            for j in 0..cfg.critics {
                let grad = l.agents[i].critics.grads[j].clone();
                check_grad(
                    &mut l,
                    &grad,
                    |l| l.agents[i].critics.online[j].params_mut(),
                    |l| l.critic_loss_grad(i),
                    &format!("{cfg:?} agent {i} critic {j}"),
                );
            }
        }
    }
}

#[test]
fn actor_loss_gradients_match_finite_differences() {
    let replay = random_replay(20, 2, &OBS, &ACT);
    for cfg in [
        AgentSettings::maddpg(),
        AgentSettings::maddpg_pc(3),
        AgentSettings::matd3(),
        AgentSettings::ddpg(),
    ] {
        let mut settings = small_settings(vec![cfg], 6);
        // A larger regulariser weight makes its share of the gradient visible to the check.
        settings.logits_reg = 0.05;
        let mut l: Learner<f64> = Learner::new(&settings, &OBS, &ACT).unwrap();
        jitter(&mut l);
        for i in [0, 1] {
            l.prepare(i, &replay);
            let state = l.rng.state();
            l.actor_loss_grad(i);
            let grad = l.agents[i].actor_grad.clone();
            check_grad(
                &mut l,
                &grad,
                |l| l.agents[i].actor.params_mut(),
                |l| {
                    l.rng.set_state(state);
                    l.actor_loss_grad(i)
                },
                &format!("{cfg:?} agent {i} actor"),
            );
        }
    }
}

// ---- naive per-row reference (no gemm) ----

fn fwd(m: &Mlp<f64>, x: &[f64]) -> Vec<Vec<f64>> {
    let mut acts = vec![x.to_vec()];
    for l in 0..m.layers() {
        let (i, o) = (m.sizes()[l], m.sizes()[l + 1]);
        let (wr, br) = m.layer_ranges(l);
        let (w, b) = (&m.params()[wr], &m.params()[br]);
        let a = acts.last().unwrap();
        let mut y: Vec<f64> = (0..o)
            .map(|c| b[c] + (0..i).map(|r| a[r] * w[r * o + c]).sum::<f64>())
            .collect();
        if l + 1 < m.layers() {
            y.iter_mut().for_each(|v| *v = v.max(0.0));
        }
        acts.push(y);
    }
    acts
}

fn out(m: &Mlp<f64>, x: &[f64]) -> Vec<f64> {
    fwd(m, x).pop().unwrap()
}

/// Adds d(loss)/d(params) for one row to `grad`, given d(loss)/d(output).
fn bwd(m: &Mlp<f64>, acts: &[Vec<f64>], dout: &[f64], grad: &mut [f64]) {
    let mut delta = dout.to_vec();
    for l in (0..m.layers()).rev() {
        let (i, o) = (m.sizes()[l], m.sizes()[l + 1]);
        let (wr, br) = m.layer_ranges(l);
        for r in 0..i {
            for c in 0..o {
                grad[wr.start + r * o + c] += acts[l][r] * delta[c];
            }
        }
        for c in 0..o {
            grad[br.start + c] += delta[c];
        }
        let w = &m.params()[wr];
        delta = (0..i)
            .map(|r| {
                if l > 0 && acts[l][r] <= 0.0 {
                    0.0
                } else {
                    (0..o).map(|c| w[r * o + c] * delta[c]).sum()
                }
            })
            .collect();
    }
}

fn softmax(z: &[f64]) -> Vec<f64> {
    let m = z.iter().cloned().fold(f64::MIN, f64::max);
    let e: Vec<f64> = z.iter().map(|v| (v - m).exp()).collect();
    let s: f64 = e.iter().sum();
    e.iter().map(|v| v / s).collect()
}

fn gumbel_sample(z: &[f64], rng: &mut Rng) -> Vec<f64> {
    let zg: Vec<f64> = z
        .iter()
        .map(|v| v - (-rng.uniform_open().ln()).ln())
        .collect();
    softmax(&zg)
}

fn to64(v: &[f32]) -> Vec<f64> {
    v.iter().map(|&x| x as f64).collect()
}

fn close(a: f64, b: f64, what: &str) {
    assert!(
        (a - b).abs() <= 1e-10 * (1.0 + b.abs()),
        "{what}: {a} vs {b}"
    );
}

/// Targets and critic loss of agent `i`, computed row by row from the networks in `snap`
/// (target actors as they are at agent i's turn), replaying the learner's random draws.
struct Hand {
    idx: Vec<usize>,
    x: Vec<Vec<f64>>,
    y: Vec<f64>,
    y_j: Vec<Vec<f64>>,
    loss: f64,
    dq: Vec<Vec<f64>>,
    /// `Σ |e|` over the smoothing noise of the target actions.
    smoothing_abs_sum: f64,
}

fn hand_critic(snap: &Learner<f64>, i: usize, replay: &Replay, rng: &mut Rng) -> Hand {
    let s = &snap.settings;
    let b = s.batch;
    let cfg = snap.agents[i].cfg;
    let n = OBS.len();
    let idx: Vec<usize> = (0..b).map(|_| rng.below(replay.len())).collect();
    let (oo, ao) = (offsets(&OBS), offsets(&ACT));
    let obs_of = |v: &[f32], k: usize| to64(&v[oo[k]..oo[k] + OBS[k]]);
    let act_of = |v: &[f32], k: usize| to64(&v[ao[k]..ao[k] + ACT[k]]);
    let seen: Vec<usize> = if cfg.critic_input == CriticInput::Local {
        vec![i]
    } else {
        (0..n).collect()
    };
    // Target actions on o' (never o), per agent: Gumbel draws for the batch, then smoothing.
    let mut target_act = vec![vec![vec![]; n]; b];
    let mut smoothing_abs_sum = 0.0;
    for &k in &seen {
        for (row, &t) in idx.iter().enumerate() {
            let z = out(&snap.agents[k].actor_target, &obs_of(replay.next_obs(t), k));
            target_act[row][k] = gumbel_sample(&z, rng);
        }
        if let Some(sm) = cfg.smoothing {
            let mut z = vec![0.0f32; b * ACT[k]];
            crate::noise::normals(rng, &mut z, &mut vec![0.0; b * ACT[k] + 1]);
            for (row, ta) in target_act.iter_mut().enumerate() {
                for (c, v) in ta[k].iter_mut().enumerate() {
                    let e = (sm.sigma as f32 * z[row * ACT[k] + c])
                        .clamp(-sm.noise_clip as f32, sm.noise_clip as f32);
                    *v += e as f64;
                    smoothing_abs_sum += e.abs() as f64;
                }
            }
        }
    }
    let (mut x, mut y, mut y_j) = (vec![], vec![], vec![vec![]; cfg.critics]);
    for (row, &t) in idx.iter().enumerate() {
        let mut xr = vec![];
        let mut xn = vec![];
        for &k in &seen {
            xr.extend(obs_of(replay.obs(t), k));
            xn.extend(obs_of(replay.next_obs(t), k));
        }
        for &k in &seen {
            xr.extend(act_of(replay.actions(t), k));
            xn.extend(target_act[row][k].iter());
        }
        let r = replay.rewards(t)[i] as f64;
        let notdone = if replay.dones(t)[i] != 0.0 { 0.0 } else { 1.0 };
        let qn: Vec<f64> = snap.agents[i]
            .critics
            .target
            .iter()
            .map(|q| out(q, &xn)[0])
            .collect();
        let comb = match cfg.combine {
            Combine::Mean => qn.iter().sum::<f64>() / qn.len() as f64,
            Combine::Min => qn.iter().cloned().fold(f64::MAX, f64::min),
        };
        y.push(r + s.gamma * notdone * comb);
        for (j, q) in qn.iter().enumerate() {
            y_j[j].push(r + s.gamma * notdone * q);
        }
        x.push(xr);
    }
    let u = cfg.critics;
    let phi = cfg.phi;
    let mut loss = 0.0;
    let mut dq = vec![vec![0.0; b]; u];
    for row in 0..b {
        let q: Vec<f64> = snap.agents[i]
            .critics
            .online
            .iter()
            .map(|c| out(c, &x[row])[0])
            .collect();
        let qm = q.iter().sum::<f64>() / u as f64;
        loss += phi * (y[row] - qm).powi(2) / b as f64;
        for j in 0..u {
            loss += (1.0 - phi) * (y_j[j][row] - q[j]).powi(2) / b as f64;
            dq[j][row] = phi * 2.0 * (qm - y[row]) / (b * u) as f64
                + (1.0 - phi) * 2.0 * (q[j] - y_j[j][row]) / b as f64;
        }
    }
    Hand {
        idx,
        x,
        y,
        y_j,
        loss,
        dq,
        smoothing_abs_sum,
    }
}

/// Guards against: target actions from o instead of o', reward/done wiring, buffer actions vs
/// recomputed ones, one minibatch shared by all agents, the U-critic loss, clipping and Adam.
#[test]
fn a_hand_computed_update_round_matches() {
    let pc = AgentSettings {
        phi: 0.3,
        smoothing: Some(Smoothing {
            sigma: 0.2,
            noise_clip: 0.1,
            clamp_noisy_actions: false,
            ..Smoothing::default()
        }),
        ..AgentSettings::maddpg_pc(2)
    };
    let mut settings = small_settings(vec![pc, AgentSettings::maddpg(), AgentSettings::ddpg()], 4);
    settings.buffer = 7;
    let replay = random_replay(7, 3, &OBS, &ACT);
    let mut learner: Learner<f64> = Learner::new(&settings, &OBS, &ACT).unwrap();
    // Make some gradients large enough for the 0.5 clip to act.
    for p in learner.agents[0].critics.online[0].params_mut() {
        *p *= 3.0;
    }
    let before = learner.clone();
    let mut rng = before.rng.clone();
    learner.update_round(&replay).unwrap();

    // Agent 0: MADDPG-2PC with smoothing.
    let h = hand_critic(&before, 0, &replay, &mut rng);
    let after_agent0 = &learner.agents[0];
    let (y, y_j) = after_agent0.critics.targets(4);
    for row in 0..4 {
        close(y[row], h.y[row], "y");
        close(y_j[0][row], h.y_j[0][row], "y_0");
        close(y_j[1][row], h.y_j[1][row], "y_1");
    }
    close(learner.last_losses()[0].critic, h.loss, "critic loss");
    let lr = settings.lr;
    let lr_t = lr * (1.0f64 - 0.999).sqrt() / (1.0 - 0.9);
    for j in 0..2 {
        let q0 = &before.agents[0].critics.online[j];
        let mut grad = vec![0.0; q0.params().len()];
        for row in 0..4 {
            let acts = fwd(q0, &h.x[row]);
            bwd(q0, &acts, &[h.dq[j][row]], &mut grad);
        }
        let mut clipped = 0;
        q0.for_each_range(|r| {
            let norm = grad[r.clone()].iter().map(|g| g * g).sum::<f64>().sqrt();
            if norm > 0.5 {
                clipped += 1;
                grad[r].iter_mut().for_each(|g| *g *= 0.5 / norm);
            }
        });
        if j == 0 {
            assert!(clipped > 0, "the test should exercise clipping");
        }
        let new = after_agent0.critics.online[j].params();
        for (k, &g) in grad.iter().enumerate() {
            let (m, v) = (0.1 * g, 0.001 * g * g);
            let want = q0.params()[k] - lr_t * m / (v.sqrt() + 1e-8);
            close(new[k], want, "critic after one Adam step");
            let tgt = 0.99 * before.agents[0].critics.target[j].params()[k] + 0.01 * new[k];
            close(
                after_agent0.critics.target[j].params()[k],
                tgt,
                "soft-updated target critic",
            );
        }
    }
    // Agent 0's actor loss: own action a fresh sample on o, the others' from the buffer, on the
    // updated critics; regulariser on the logits.
    let mut q_sum = 0.0;
    let mut sq = 0.0;
    for (row, &t) in h.idx.iter().enumerate() {
        let z = out(&before.agents[0].actor, &to64(&replay.obs(t)[0..3]));
        sq += z.iter().map(|v| v * v).sum::<f64>();
        let a = gumbel_sample(&z, &mut rng);
        let mut x = h.x[row].clone();
        let col = OBS.iter().sum::<usize>();
        x[col..col + 2].copy_from_slice(&a);
        q_sum += after_agent0
            .critics
            .online
            .iter()
            .map(|c| out(c, &x)[0])
            .sum::<f64>()
            / 2.0;
    }
    let actor_loss = -q_sum / 4.0 + 1e-3 * sq / 8.0;
    close(
        learner.last_losses()[0].actor.unwrap(),
        actor_loss,
        "actor loss",
    );

    // Agent 1 (centralized MADDPG) draws its own indices and sees agent 0's updated target actor.
    let mut snap = before.clone();
    snap.agents[0] = learner.agents[0].clone();
    let h1 = hand_critic(&snap, 1, &replay, &mut rng);
    assert_ne!(h1.idx, h.idx, "each agent must draw its own minibatch");
    let check_critic = |i: usize, y: &[f64], loss: f64| {
        let (got, _) = learner.agents[i].critics.targets(4);
        for row in 0..4 {
            close(got[row], y[row], &format!("agent {i} y"));
        }
        close(
            learner.last_losses()[i].critic,
            loss,
            &format!("agent {i} critic loss"),
        );
    };
    check_critic(1, &h1.y, h1.loss);
    // Agent 1's actor sample, then agent 2 (DDPG, local critic).
    for &t in &h1.idx {
        let z = out(&before.agents[1].actor, &to64(&replay.obs(t)[3..5]));
        gumbel_sample(&z, &mut rng);
    }
    snap.agents[1] = learner.agents[1].clone();
    let h2 = hand_critic(&snap, 2, &replay, &mut rng);
    assert_eq!(
        h2.x[0].len(),
        4 + 2,
        "local critic input is own obs + own action"
    );
    check_critic(2, &h2.y, h2.loss);
    assert_eq!(learner.batch.indices, h2.idx);
}

fn tensors(l: &Learner<f32>) -> Vec<(String, Vec<u32>)> {
    let mut v = vec![];
    l.visit_tensors(|name, t| v.push((name.to_string(), t.iter().map(|x| x.to_bits()).collect())));
    v
}

fn run_rounds(settings: &Settings, rounds: usize) -> Learner<f32> {
    let obs = [4, 4, 3];
    let act = [3, 3, 2];
    let replay = random_replay(60, 8, &obs, &act);
    let mut l: Learner<f32> = Learner::new(settings, &obs, &act).unwrap();
    let mut a = vec![0.0; 8];
    for _ in 0..rounds {
        l.act(replay.obs(3), &mut a);
        l.update_round(&replay).unwrap();
    }
    l
}

#[test]
fn pc_with_one_critic_and_no_smoothing_is_bit_identical_to_maddpg() {
    let base = Settings {
        hidden: vec![16, 16],
        ..small_settings(vec![AgentSettings::maddpg()], 32)
    };
    let maddpg = run_rounds(&base, 50);
    let pc1 = AgentSettings {
        phi: 0.3,
        ..Algorithm::MaddpgPc {
            critics: 1,
            smoothing: false,
        }
        .settings()
    };
    let pc = run_rounds(
        &Settings {
            agents: vec![pc1],
            ..base.clone()
        },
        50,
    );
    assert_eq!(tensors(&maddpg), tensors(&pc));
    assert_eq!(maddpg.state(), pc.state());
    let again = run_rounds(&base, 50);
    assert_eq!(tensors(&maddpg), tensors(&again));
    let other_seed = run_rounds(
        &Settings {
            seed: 12,
            ..base.clone()
        },
        50,
    );
    assert_ne!(tensors(&maddpg), tensors(&other_seed));
    let smoothed = run_rounds(
        &Settings {
            agents: vec![AgentSettings::maddpg_pc(1)],
            ..base
        },
        50,
    );
    assert_ne!(tensors(&maddpg), tensors(&smoothed));
}

/// The element-wise kernels of the processor's widest build (AVX-512 or AVX2) against the
/// baseline.
#[test]
fn baseline_and_vector_element_wise_kernels_give_identical_results() {
    use std::sync::atomic::Ordering;
    let s = Settings {
        hidden: vec![16, 16],
        ..small_settings(vec![AgentSettings::maddpg_pc(2)], 32)
    };
    let wide = run_rounds(&s, 10);
    crate::kernels::simd::FORCE_BASELINE.store(true, Ordering::Relaxed);
    let baseline = run_rounds(&s, 10);
    crate::kernels::simd::FORCE_BASELINE.store(false, Ordering::Relaxed);
    assert_eq!(tensors(&wide), tensors(&baseline));
}

#[test]
fn same_seed_twice_is_bit_identical_for_every_algorithm() {
    for a in [
        AgentSettings::matd3(),
        AgentSettings::maddpg_pc(3),
        AgentSettings::ddpg(),
    ] {
        let s = Settings {
            hidden: vec![8, 8],
            ..small_settings(vec![a], 16)
        };
        assert_eq!(tensors(&run_rounds(&s, 5)), tensors(&run_rounds(&s, 5)));
    }
}

#[test]
fn state_and_tensors_restore_a_learner_exactly() {
    let s = Settings {
        hidden: vec![8, 8],
        ..small_settings(vec![AgentSettings::matd3()], 16)
    };
    let obs = [4, 4, 3];
    let act = [3, 3, 2];
    let replay = random_replay(60, 8, &obs, &act);
    let mut a: Learner<f32> = Learner::new(&s, &obs, &act).unwrap();
    for _ in 0..3 {
        a.update_round(&replay).unwrap();
    }
    let mut b: Learner<f32> = Learner::new(
        &Settings {
            seed: 99,
            ..s.clone()
        },
        &obs,
        &act,
    )
    .unwrap();
    let mut saved = vec![];
    a.visit_tensors(|_, t| saved.push(t.to_vec()));
    let mut it = saved.into_iter();
    b.visit_tensors_mut(|_, t| t.copy_from_slice(&it.next().unwrap()));
    b.set_state(&a.state()).unwrap();
    for _ in 0..3 {
        a.update_round(&replay).unwrap();
        b.update_round(&replay).unwrap();
    }
    assert_eq!(tensors(&a), tensors(&b));
}

#[test]
fn matd3_updates_actor_and_targets_every_second_round() {
    let s = Settings {
        hidden: vec![8, 8],
        ..small_settings(vec![AgentSettings::matd3()], 16)
    };
    let one = run_rounds(&s, 1);
    let zero = run_rounds(&s, 0);
    let two = run_rounds(&s, 2);
    let ag = |l: &Learner<f32>| l.agents[0].clone();
    assert_eq!(ag(&one).actor.params(), ag(&zero).actor.params());
    assert_eq!(
        ag(&one).actor_target.params(),
        ag(&zero).actor_target.params()
    );
    assert_eq!(
        ag(&one).critics.target[1].params(),
        ag(&zero).critics.target[1].params()
    );
    assert_ne!(
        ag(&one).critics.online[1].params(),
        ag(&zero).critics.online[1].params()
    );
    assert_ne!(ag(&two).actor.params(), ag(&one).actor.params());
    assert_ne!(
        ag(&two).critics.target[0].params(),
        ag(&one).critics.target[0].params()
    );
    assert!(one.last_losses()[0].actor.is_none() && two.last_losses()[0].actor.is_some());
}

#[test]
fn target_init_is_independent_by_default_and_copy_on_request() {
    let s = small_settings(vec![AgentSettings::maddpg()], 4);
    let ind: Learner<f32> = Learner::new(&s, &OBS, &ACT).unwrap();
    assert_ne!(
        ind.agents[0].actor.params(),
        ind.agents[0].actor_target.params()
    );
    let copy: Learner<f32> = Learner::new(
        &Settings {
            target_init: TargetInit::Copy,
            ..s
        },
        &OBS,
        &ACT,
    )
    .unwrap();
    assert_eq!(
        copy.agents[0].actor.params(),
        copy.agents[0].actor_target.params()
    );
    assert_eq!(
        copy.agents[1].critics.online[0].params(),
        copy.agents[1].critics.target[0].params()
    );
}

#[test]
fn actions_are_probability_vectors() {
    let mut l: Learner<f32> = Learner::new(
        &small_settings(vec![AgentSettings::maddpg()], 4),
        &OBS,
        &ACT,
    )
    .unwrap();
    let obs = vec![0.3f32; 9];
    let mut a = vec![0.0f32; 7];
    for sample in [true, false] {
        if sample {
            l.act(&obs, &mut a);
        } else {
            l.act_deterministic(&obs, &mut a);
        }
        for (off, d) in [(0, 2), (2, 3), (5, 2)] {
            let s: f32 = a[off..off + d].iter().sum();
            assert!((s - 1.0).abs() < 1e-5 && a[off..off + d].iter().all(|&p| p > 0.0));
        }
    }
}

/// `act_from` acts as `act` does with the given stream in place of the learner's, and leaves
/// the learner's stream where it was.
#[test]
fn act_from_draws_from_the_given_stream_only() {
    let s = small_settings(vec![AgentSettings::maddpg()], 4);
    let mut l: Learner<f32> = Learner::new(&s, &OBS, &ACT).unwrap();
    let obs: Vec<f32> = (0..9).map(|k| 0.1 * k as f32 - 0.4).collect();
    let stream = Rng::new(99);
    let mut with_stream = l.clone();
    with_stream.rng = stream.clone();
    let (mut a, mut b) = (vec![0.0f32; 7], vec![0.0f32; 7]);
    let mut rng = stream.clone();
    l.act_from(&mut rng, &obs, &mut a);
    with_stream.act(&obs, &mut b);
    assert_eq!(a, b, "the same draws as act with that stream");
    assert_eq!(
        rng.state(),
        with_stream.rng.state(),
        "the given stream advanced"
    );
    let mut fresh: Learner<f32> = Learner::new(&s, &OBS, &ACT).unwrap();
    l.act(&obs, &mut a);
    fresh.act(&obs, &mut b);
    assert_eq!(a, b, "the learner's own stream did not move");
}

/// `q_values` reads a row as the update round does: over the rows of agent 0's minibatch,
/// each critic's mean value is the diagnostics' `mean_b Q_j` of that update, for a
/// centralized MADDPG-2PC critic and for a local DDPG one.
#[test]
fn q_values_read_a_row_as_the_update_round_does() {
    for first in [AgentSettings::maddpg_pc(2), AgentSettings::ddpg()] {
        let agents = vec![first, AgentSettings::maddpg(), AgentSettings::maddpg()];
        let settings = small_settings(agents, 4);
        let replay = random_replay(7, 3, &OBS, &ACT);
        let mut learner: Learner<f64> = Learner::new(&settings, &OBS, &ACT).unwrap();
        jitter(&mut learner);
        learner.set_diagnostics(true);
        let before = learner.clone();
        let mut rng = before.rng.clone();
        let idx: Vec<usize> = (0..settings.batch)
            .map(|_| rng.below(replay.len()))
            .collect();
        learner.update_round(&replay).unwrap();
        let d = learner.diagnostics(0).unwrap();
        let u = before.critics(0).len();
        let (mut sums, mut q) = (vec![0.0; u], vec![0.0; u]);
        for &t in &idx {
            before.q_values(0, replay.obs(t), replay.actions(t), &mut q);
            for (s, v) in sums.iter_mut().zip(&q) {
                *s += v;
            }
        }
        assert!(u == 1 || sums[0] != sums[1], "distinct critics");
        for j in 0..u {
            close(sums[j] / idx.len() as f64, d.q_means[j], "mean_b Q_j");
        }
    }
}

#[test]
fn bad_dimensions_and_replay_mismatch_are_errors() {
    let s = small_settings(vec![AgentSettings::maddpg()], 4);
    assert!(Learner::<f32>::new(&s, &[3, 2], &[2]).is_err());
    assert!(Learner::<f32>::new(&s, &[3, 0, 1], &[2, 2, 2]).is_err());
    assert!(Learner::<f32>::new(
        &Settings {
            agents: vec![AgentSettings::maddpg(); 2],
            ..s.clone()
        },
        &OBS,
        &ACT
    )
    .is_err());
    let mut l: Learner<f32> = Learner::new(&s, &OBS, &ACT).unwrap();
    let wrong = random_replay(5, 1, &[3, 2], &[2, 3]);
    assert!(l.update_round(&wrong).is_err());
}

/// The summed critic objective weighs the shared term U times more per critic: with φ = 1 its
/// gradients are exactly U times those of the per-critic objective, and its loss U times.
#[test]
fn the_summed_critic_loss_weighs_the_shared_term_u_times() {
    let replay = random_replay(20, 2, &OBS, &ACT);
    let u = 3;
    let per_critic = AgentSettings {
        phi: 1.0,
        ..AgentSettings::maddpg_pc(u)
    };
    let sum = AgentSettings {
        critic_loss: CriticLoss::Sum,
        ..per_critic
    };
    let mut a: Learner<f64> =
        Learner::new(&small_settings(vec![per_critic], 6), &OBS, &ACT).unwrap();
    let mut b: Learner<f64> = Learner::new(&small_settings(vec![sum], 6), &OBS, &ACT).unwrap();
    a.prepare(0, &replay);
    b.prepare(0, &replay);
    let (la, lb) = (a.critic_loss_grad(0), b.critic_loss_grad(0));
    close(lb, u as f64 * la, "summed loss");
    for j in 0..u {
        for (ga, gb) in a.agents[0].critics.grads[j]
            .iter()
            .zip(&b.agents[0].critics.grads[j])
        {
            close(*gb, u as f64 * ga, "summed gradient");
        }
    }
}

/// `on_replay_actions` moves the replay actions the critic is trained on (each entry by at
/// most λ, the observations not at all); without it the minibatch holds the replay's actions.
#[test]
fn smoothing_on_replay_actions_perturbs_the_training_actions_only() {
    let replay = random_replay(20, 3, &OBS, &ACT);
    let smoothing = Smoothing {
        sigma: 0.2,
        noise_clip: 0.3,
        geometry: NoiseGeometry::Simplex,
        on_replay_actions: true,
        ..Smoothing::default()
    };
    for on in [false, true] {
        let cfg = AgentSettings {
            smoothing: Some(Smoothing {
                on_replay_actions: on,
                ..smoothing
            }),
            ..AgentSettings::maddpg_pc(2)
        };
        let mut l: Learner<f64> = Learner::new(&small_settings(vec![cfg], 8), &OBS, &ACT).unwrap();
        l.prepare(1, &replay);
        let (ow, aw) = (l.obs_width, l.act_width);
        let width = ow + aw;
        let mut moved = 0.0;
        for (row, &t) in l.batch.indices.iter().enumerate() {
            let x = &l.batch.inputs[row * width..(row + 1) * width];
            for (got, want) in x[..ow].iter().zip(replay.obs(t)) {
                assert_eq!(*got, *want as f64);
            }
            for k in 0..3 {
                let cols = l.act_off[k]..l.act_off[k] + ACT[k];
                let got = &x[ow + cols.start..ow + cols.end];
                let want = &replay.actions(t)[cols];
                let (gs, ws): (f64, f64) = (got.iter().sum(), want.iter().map(|&w| w as f64).sum());
                assert!((gs - ws).abs() < 1e-5, "simplex noise keeps the sum");
                for (g, w) in got.iter().zip(want) {
                    let d = (g - *w as f64).abs();
                    assert!(d <= 2.0 * 0.3 + 1e-6);
                    moved += d;
                }
            }
        }
        assert_eq!(moved > 0.0, on, "on_replay_actions = {on}");
    }
}

#[test]
fn any_thread_count_gives_bit_identical_rounds() {
    // A batch of 600 rows is cut into pieces of 256, 256 and 88 rows.
    let obs = [4, 4, 3];
    let act = [3, 3, 2];
    let replay = random_replay(900, 8, &obs, &act);
    let s = Settings {
        hidden: vec![16, 16],
        buffer: 1000,
        ..small_settings(
            vec![
                AgentSettings::maddpg_pc(3),
                AgentSettings::matd3(),
                AgentSettings::ddpg(),
            ],
            600,
        )
    };
    let run = |threads: usize| {
        let mut l: Learner<f32> = Learner::new(&s, &obs, &act).unwrap();
        l.set_threads(threads).unwrap();
        assert_eq!(l.threads(), threads);
        for _ in 0..4 {
            l.update_round(&replay).unwrap();
        }
        (tensors(&l), l.state(), l.last_losses().to_vec())
    };
    let one = run(1);
    assert_eq!(one, run(2));
    assert_eq!(one, run(3));
    let mut l: Learner<f32> = Learner::new(&s, &obs, &act).unwrap();
    assert!(l.set_threads(0).is_err());
}

/// The population mean and standard deviation of `v`.
fn mean_std(v: &[f64]) -> (f64, f64) {
    let m = v.iter().sum::<f64>() / v.len() as f64;
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64;
    (m, var.sqrt())
}

/// Agent `i`'s diagnostics from its hand-computed update `h` on the networks of `snap`.
fn check_diagnostics(learner: &Learner<f64>, snap: &Learner<f64>, i: usize, h: &Hand) {
    let d = learner.diagnostics(i).expect("on, after an update");
    let cfg = snap.agents[i].cfg;
    let (b, u) = (h.x.len(), cfg.critics);
    let what = |name: &str| format!("agent {i} {name}");
    let q: Vec<Vec<f64>> = (0..b)
        .map(|row| {
            let critics = &snap.agents[i].critics.online;
            critics.iter().map(|c| out(c, &h.x[row])[0]).collect()
        })
        .collect();
    let q_mean: Vec<f64> = q.iter().map(|qs| mean_std(qs).0).collect();
    let single = u == 1 || cfg.combine == Combine::Min;
    let mean_b = |f: &dyn Fn(usize) -> f64| (0..b).map(f).sum::<f64>() / b as f64;
    assert_eq!(
        d.update,
        snap.agents[i].critic_updates + 1,
        "{}",
        what("update")
    );
    for j in 0..u {
        let own = mean_b(&|r| {
            let t = if single { h.y[r] } else { h.y_j[j][r] };
            (q[r][j] - t).powi(2)
        });
        close(d.critic_losses[j], own, &what(&format!("L_{j}")));
        close(
            d.q_means[j],
            mean_b(&|r| q[r][j]),
            &what(&format!("mean Q_{j}")),
        );
    }
    let shared = mean_b(&|r| (q_mean[r] - h.y[r]).powi(2));
    close(d.shared_loss, shared, &what("L_PC"));
    close(d.q_mean, mean_b(&|r| q_mean[r]), &what("mean Q_mean"));
    close(
        d.disagreement,
        mean_b(&|r| mean_std(&q[r]).1),
        &what("disagreement"),
    );
    let (y_mean, y_std) = mean_std(&h.y);
    close(d.y_mean, y_mean, &what("mean y"));
    close(d.y_std, y_std, &what("std y"));
    let spread = mean_b(&|r| mean_std(&(0..u).map(|j| h.y_j[j][r]).collect::<Vec<_>>()).1);
    close(d.yj_spread, spread, &what("spread of y_j"));
    close(
        d.td_abs,
        mean_b(&|r| (h.y[r] - q_mean[r]).abs()),
        &what("|TD|"),
    );
    // The critics' gradients before clipping, by hand.
    let mut norm_sq = 0.0;
    for j in 0..u {
        let q0 = &snap.agents[i].critics.online[j];
        let mut grad = vec![0.0; q0.params().len()];
        for row in 0..b {
            let acts = fwd(q0, &h.x[row]);
            bwd(q0, &acts, &[h.dq[j][row]], &mut grad);
        }
        norm_sq += grad.iter().map(|g| g * g).sum::<f64>();
    }
    close(
        d.critic_grad_norm,
        norm_sq.sqrt(),
        &what("critic gradient norm"),
    );
    match cfg.smoothing {
        Some(_) => {
            let entries = (h.x[0].len()
                - match cfg.critic_input {
                    CriticInput::Local => OBS[i],
                    CriticInput::Centralized => OBS.iter().sum(),
                })
                * b;
            close(
                d.smoothing_abs.expect("smoothing"),
                h.smoothing_abs_sum / entries as f64,
                &what("mean |smoothing noise|"),
            );
        }
        None => assert_eq!(d.smoothing_abs, None, "{}", what("no smoothing")),
    }
}

/// Every diagnostic against the hand computation of `a_hand_computed_update_round_matches`:
/// MADDPG-2PC with smoothing, MADDPG, and a DDPG agent.
#[test]
fn diagnostics_match_a_hand_computation() {
    let pc = AgentSettings {
        phi: 0.3,
        smoothing: Some(Smoothing {
            sigma: 0.2,
            noise_clip: 0.1,
            clamp_noisy_actions: false,
            ..Smoothing::default()
        }),
        ..AgentSettings::maddpg_pc(2)
    };
    let mut settings = small_settings(vec![pc, AgentSettings::maddpg(), AgentSettings::ddpg()], 4);
    settings.buffer = 7;
    let replay = random_replay(7, 3, &OBS, &ACT);
    let mut learner: Learner<f64> = Learner::new(&settings, &OBS, &ACT).unwrap();
    for p in learner.agents[0].critics.online[0].params_mut() {
        *p *= 3.0;
    }
    assert!(learner.diagnostics(0).is_none(), "off by default");
    learner.set_diagnostics(true);
    assert!(learner.diagnostics(0).is_none(), "no update yet");
    let before = learner.clone();
    let mut rng = before.rng.clone();
    learner.update_round(&replay).unwrap();

    let h = hand_critic(&before, 0, &replay, &mut rng);
    check_diagnostics(&learner, &before, 0, &h);
    let d0 = learner.diagnostics(0).unwrap();
    assert!(d0.disagreement > 0.0 && d0.yj_spread > 0.0);
    // U critics: L_PC and the L_j give the objective φ·L_PC + (1−φ)·Σ_j L_j.
    let objective = 0.3 * d0.shared_loss + 0.7 * d0.critic_losses.iter().sum::<f64>();
    close(
        objective,
        learner.last_losses()[0].critic,
        "objective from the diagnostics",
    );
    let mut snap = before.clone();
    snap.agents[0] = learner.agents[0].clone();
    snap.agents[0].critic_updates = before.agents[0].critic_updates;
    for &t in &h.idx {
        let z = out(&before.agents[0].actor, &to64(&replay.obs(t)[0..3]));
        gumbel_sample(&z, &mut rng);
    }
    let h1 = hand_critic(&snap, 1, &replay, &mut rng);
    check_diagnostics(&learner, &snap, 1, &h1);
    let d1 = learner.diagnostics(1).unwrap();
    assert_eq!((d1.disagreement, d1.yj_spread), (0.0, 0.0), "one critic");
    close(
        d1.shared_loss,
        d1.critic_losses[0],
        "one critic: L_PC = L_1",
    );
    for &t in &h1.idx {
        let z = out(&before.agents[1].actor, &to64(&replay.obs(t)[3..5]));
        gumbel_sample(&z, &mut rng);
    }
    snap.agents[1] = learner.agents[1].clone();
    snap.agents[1].critic_updates = before.agents[1].critic_updates;
    let h2 = hand_critic(&snap, 2, &replay, &mut rng);
    check_diagnostics(&learner, &snap, 2, &h2);

    // The actor's gradient before clipping: with a clip that never acts, the norm of the
    // gradient the actor step used.
    settings.grad_clip = 1e30;
    let mut learner: Learner<f64> = Learner::new(&settings, &OBS, &ACT).unwrap();
    learner.set_diagnostics(true);
    learner.update_round(&replay).unwrap();
    for i in 0..3 {
        let g = &learner.agents[i].actor_grad;
        let norm = g.iter().map(|g| g * g).sum::<f64>().sqrt();
        close(
            learner.diagnostics(i).unwrap().actor_grad_norm.unwrap(),
            norm,
            "actor gradient norm",
        );
    }
    learner.set_diagnostics(false);
    assert!(learner.diagnostics(0).is_none());
}

/// Diagnostics on or off give the same networks, optimisers, random stream and losses bit for
/// bit, and the diagnostics are the same on 1, 2 or 3 threads; MATD3's actor norm is there on
/// its actor steps only.
#[test]
fn diagnostics_change_nothing_and_are_bit_identical_for_any_thread_count() {
    // A batch of 600 rows is cut into pieces of 256, 256 and 88 rows.
    let obs = [4, 4, 3];
    let act = [3, 3, 2];
    let replay = random_replay(900, 8, &obs, &act);
    let s = Settings {
        hidden: vec![16, 16],
        buffer: 1000,
        ..small_settings(
            vec![
                AgentSettings::maddpg_pc(3),
                AgentSettings::matd3(),
                AgentSettings::ddpg(),
            ],
            600,
        )
    };
    let run = |threads: usize, on: bool| {
        let mut l: Learner<f32> = Learner::new(&s, &obs, &act).unwrap();
        l.set_threads(threads).unwrap();
        l.set_diagnostics(on);
        let mut diagnostics = vec![];
        for _ in 0..3 {
            l.update_round(&replay).unwrap();
            diagnostics.push(
                (0..3)
                    .map(|i| l.diagnostics(i).cloned())
                    .collect::<Vec<_>>(),
            );
        }
        (
            (tensors(&l), l.state(), l.last_losses().to_vec()),
            diagnostics,
        )
    };
    let (off, none) = run(1, false);
    assert!(none.iter().flatten().all(|d| d.is_none()));
    let (on, diagnostics) = run(1, true);
    assert_eq!(off, on, "diagnostics changed the training");
    for threads in [2, 3] {
        let (on_t, diagnostics_t) = run(threads, true);
        assert_eq!(on_t, off);
        assert_eq!(diagnostics_t, diagnostics, "{threads} threads");
    }
    for (round, agents) in diagnostics.iter().enumerate() {
        let [pc, matd3, ddpg] = [0, 1, 2].map(|i| agents[i].as_ref().unwrap());
        assert_eq!(pc.update, round as u64 + 1);
        assert!(pc.smoothing_abs.is_some_and(|e| e > 0.0 && e <= 2.0 * 0.5));
        assert!(matd3.smoothing_abs.is_some() && ddpg.smoothing_abs.is_none());
        assert_eq!(
            matd3.actor_grad_norm.is_some(),
            round % 2 == 1,
            "policy delay"
        );
        assert!(pc.actor_grad_norm.is_some() && pc.critic_grad_norm > 0.0);
        assert_eq!((pc.critic_losses.len(), pc.q_means.len()), (3, 3));
        assert_eq!(ddpg.disagreement, 0.0);
    }
}

// ---- Box (continuous) actors ----

/// Agents 0 and 2 continuous, agent 1 on the simplex.
const KINDS: [ActionKind; 3] = [ActionKind::Box, ActionKind::Simplex, ActionKind::Box];

fn box_learner(settings: &Settings) -> Learner<f64> {
    Learner::with_action_kinds(settings, &OBS, &ACT, &KINDS).unwrap()
}

#[test]
fn box_actor_loss_gradients_match_finite_differences() {
    let replay = random_replay(20, 2, &OBS, &ACT);
    for cfg in [
        AgentSettings::maddpg(),
        AgentSettings::maddpg_pc(3),
        AgentSettings::matd3(),
        AgentSettings::ddpg(),
        AgentSettings {
            critics: 2,
            ..AgentSettings::ddpg()
        },
    ] {
        let mut settings = small_settings(vec![cfg], 6);
        // A larger regulariser weight makes its share of the gradient visible to the check.
        settings.logits_reg = 0.05;
        let mut l = box_learner(&settings);
        jitter(&mut l);
        for i in [0, 2] {
            l.prepare(i, &replay);
            let state = l.rng.state();
            l.actor_loss_grad(i);
            assert_eq!(l.rng.state(), state, "a Box actor step draws nothing");
            let grad = l.agents[i].actor_grad.clone();
            check_grad(
                &mut l,
                &grad,
                |l| l.agents[i].actor.params_mut(),
                |l| l.actor_loss_grad(i),
                &format!("{cfg:?} Box agent {i} actor"),
            );
        }
    }
}

/// Agent `i`'s minibatch `x`, `x′` and targets computed row by row, replaying the learner's
/// draws with each agent's kind: indices; (with `on_replay_actions`) the replay actions'
/// normals per agent seen; per agent seen, a simplex agent's Gumbel uniforms, then its
/// smoothing normals.
struct HandTargets {
    idx: Vec<usize>,
    x: Vec<Vec<f64>>,
    x_next: Vec<Vec<f64>>,
    y: Vec<f64>,
    y_j: Vec<Vec<f64>>,
}

/// `a + e` with `e = clip(σ·z, −λ, λ)`: for a Box agent element-wise and clipped to [−1, 1];
/// for a simplex agent as its geometry says (`clamp_noisy_actions` off).
fn hand_noise(kind: ActionKind, a: &mut [f64], z: &[f32], sm: &Smoothing) {
    let e: Vec<f32> = z
        .iter()
        .map(|&v| (sm.sigma as f32 * v).clamp(-sm.noise_clip as f32, sm.noise_clip as f32))
        .collect();
    match kind {
        ActionKind::Box => {
            for (v, &e) in a.iter_mut().zip(&e) {
                *v = (*v + e as f64).clamp(-1.0, 1.0);
            }
        }
        ActionKind::Simplex => {
            let mean = match sm.geometry {
                NoiseGeometry::Simplex => e.iter().fold(0.0f32, |s, &x| s + x) / e.len() as f32,
                NoiseGeometry::Elementwise => 0.0,
            };
            for (v, &e) in a.iter_mut().zip(&e) {
                *v += (e - mean) as f64;
            }
        }
    }
}

fn hand_targets(l: &Learner<f64>, i: usize, replay: &Replay, rng: &mut Rng) -> HandTargets {
    let s = &l.settings;
    let b = s.batch;
    let cfg = l.agents[i].cfg;
    let idx: Vec<usize> = (0..b).map(|_| rng.below(replay.len())).collect();
    let (oo, ao) = (offsets(&OBS), offsets(&ACT));
    let obs_of = |v: &[f32], k: usize| to64(&v[oo[k]..oo[k] + OBS[k]]);
    let act_of = |v: &[f32], k: usize| to64(&v[ao[k]..ao[k] + ACT[k]]);
    let seen: Vec<usize> = if cfg.critic_input == CriticInput::Local {
        vec![i]
    } else {
        (0..OBS.len()).collect()
    };
    let normals = |rng: &mut Rng, k: usize| {
        let mut z = vec![0.0f32; b * ACT[k]];
        crate::noise::normals(rng, &mut z, &mut vec![0.0; b * ACT[k] + 1]);
        z
    };
    // The replay actions, smoothed with `on_replay_actions`.
    let mut actions: Vec<Vec<Vec<f64>>> = idx
        .iter()
        .map(|&t| {
            (0..OBS.len())
                .map(|k| act_of(replay.actions(t), k))
                .collect()
        })
        .collect();
    if let Some(sm) = cfg.smoothing.filter(|s| s.on_replay_actions) {
        for &k in &seen {
            let z = normals(rng, k);
            for (row, a) in actions.iter_mut().enumerate() {
                hand_noise(KINDS[k], &mut a[k], &z[row * ACT[k]..][..ACT[k]], &sm);
            }
        }
    }
    // Target actions on o′: tanh of a Box agent's target actor, a soft sample of a simplex
    // agent's; then smoothing.
    let mut target_act = vec![vec![vec![]; OBS.len()]; b];
    for &k in &seen {
        for (row, &t) in idx.iter().enumerate() {
            let z = out(&l.agents[k].actor_target, &obs_of(replay.next_obs(t), k));
            target_act[row][k] = match KINDS[k] {
                ActionKind::Box => z.iter().map(|v| v.tanh()).collect(),
                ActionKind::Simplex => gumbel_sample(&z, rng),
            };
        }
        if let Some(sm) = cfg.smoothing {
            let z = normals(rng, k);
            for (row, ta) in target_act.iter_mut().enumerate() {
                hand_noise(KINDS[k], &mut ta[k], &z[row * ACT[k]..][..ACT[k]], &sm);
            }
        }
    }
    let (mut x, mut x_next, mut y, mut y_j) = (vec![], vec![], vec![], vec![vec![]; cfg.critics]);
    for (row, &t) in idx.iter().enumerate() {
        let (mut xr, mut xn) = (vec![], vec![]);
        for &k in &seen {
            xr.extend(obs_of(replay.obs(t), k));
            xn.extend(obs_of(replay.next_obs(t), k));
        }
        for &k in &seen {
            xr.extend(&actions[row][k]);
            xn.extend(&target_act[row][k]);
        }
        let r = replay.rewards(t)[i] as f64;
        let notdone = if replay.dones(t)[i] != 0.0 { 0.0 } else { 1.0 };
        let qn: Vec<f64> = l.agents[i]
            .critics
            .target
            .iter()
            .map(|q| out(q, &xn)[0])
            .collect();
        let comb = match cfg.combine {
            Combine::Mean => qn.iter().sum::<f64>() / qn.len() as f64,
            Combine::Min => qn.iter().cloned().fold(f64::MAX, f64::min),
        };
        y.push(r + s.gamma * notdone * comb);
        for (j, q) in qn.iter().enumerate() {
            y_j[j].push(r + s.gamma * notdone * q);
        }
        x.push(xr);
        x_next.push(xn);
    }
    HandTargets {
        idx,
        x,
        x_next,
        y,
        y_j,
    }
}

/// A Box agent's critic targets by hand: target actions `tanh(μ′(o′))`, clipped element-wise
/// smoothing noise (whatever the geometry) clipped to [−1, 1], the simplex agent beside it
/// smoothed by its own geometry, noise on the replay actions, done masking; centralized
/// MADDPG-2PC and a local MATD3 critic. Then the Box agent's actor loss on that minibatch.
#[test]
fn a_box_agents_targets_match_a_hand_computation() {
    let smoothing = Smoothing {
        sigma: 0.4,
        noise_clip: 0.3,
        geometry: NoiseGeometry::Simplex,
        on_replay_actions: true,
        ..Smoothing::default()
    };
    let pc = AgentSettings {
        smoothing: Some(smoothing),
        ..AgentSettings::maddpg_pc(2)
    };
    let local_td3 = AgentSettings {
        critic_input: CriticInput::Local,
        smoothing: Some(Smoothing {
            geometry: NoiseGeometry::Elementwise,
            ..smoothing
        }),
        ..AgentSettings::matd3()
    };
    let mut settings = small_settings(vec![pc, AgentSettings::maddpg(), local_td3], 8);
    settings.logits_reg = 0.05;
    let replay = random_replay(20, 5, &OBS, &ACT);
    let mut l = box_learner(&settings);
    // Target actors scaled up so that tanh comes near ±1 and the clip to [−1, 1] acts.
    for k in [0, 2] {
        for p in l.agents[k].actor_target.params_mut() {
            *p *= 2.0;
        }
    }
    jitter(&mut l);
    let (mut done_rows, mut clipped) = (0, 0);
    for i in [0, 2] {
        let mut rng = l.rng.clone();
        let h = hand_targets(&l, i, &replay, &mut rng);
        l.prepare(i, &replay);
        assert_eq!(l.batch.indices, h.idx);
        assert_eq!(l.rng, rng, "the draws the hand computation replays");
        let width = h.x[0].len();
        for row in 0..8 {
            let (x, xn) = (
                &l.batch.inputs[row * width..(row + 1) * width],
                &l.batch.next_inputs[row * width..(row + 1) * width],
            );
            for c in 0..width {
                close(x[c], h.x[row][c], &format!("agent {i} x[{row}][{c}]"));
                close(
                    xn[c],
                    h.x_next[row][c],
                    &format!("agent {i} x′[{row}][{c}]"),
                );
            }
            clipped += xn.iter().filter(|v| v.abs() == 1.0).count();
            done_rows += (replay.dones(h.idx[row])[i] != 0.0) as usize;
        }
        let (y, y_j) = l.agents[i].critics.targets(8);
        for row in 0..8 {
            close(y[row], h.y[row], &format!("agent {i} y[{row}]"));
            if settings.agent(i).combine == Combine::Mean {
                for j in 0..2 {
                    close(
                        y_j[j][row],
                        h.y_j[j][row],
                        &format!("agent {i} y_{j}[{row}]"),
                    );
                }
            }
        }
        // The actor loss: own action tanh(μ_i(o_i)) over the minibatch's, through Q_mean
        // (MADDPG-PC) or Q_1 (MATD3), plus reg·mean(z²).
        let cfg = settings.agent(i);
        let own_col = if cfg.critic_input == CriticInput::Local {
            OBS[i]
        } else {
            OBS.iter().sum::<usize>() + offsets(&ACT)[i]
        };
        let (mut q_sum, mut sq) = (0.0, 0.0);
        for (row, &t) in h.idx.iter().enumerate() {
            let o = offsets(&OBS)[i];
            let z = out(&l.agents[i].actor, &to64(&replay.obs(t)[o..o + OBS[i]]));
            sq += z.iter().map(|v| v * v).sum::<f64>();
            let mut x = h.x[row].clone();
            for (c, v) in z.iter().enumerate() {
                x[own_col + c] = v.tanh();
            }
            let critics = &l.agents[i].critics.online;
            q_sum += match cfg.combine {
                Combine::Mean => {
                    critics.iter().map(|c| out(c, &x)[0]).sum::<f64>() / critics.len() as f64
                }
                Combine::Min => out(&critics[0], &x)[0],
            };
        }
        let want = -q_sum / 8.0 + 0.05 * sq / (8 * ACT[i]) as f64;
        close(l.actor_loss_grad(i), want, &format!("agent {i} actor loss"));
    }
    assert!(done_rows > 0, "the minibatches hold terminal rows");
    assert!(clipped > 0, "the clip to [−1, 1] acts");
}

#[test]
fn box_actions_lie_in_the_box_and_evaluation_is_tanh_of_the_actor() {
    let s = Settings {
        exploration_noise: 0.5,
        ..small_settings(vec![AgentSettings::maddpg()], 4)
    };
    let mut l = box_learner(&s);
    assert_eq!(l.action_kinds(), &KINDS);
    let obs: Vec<f32> = (0..9).map(|k| (k as f32 * 1.7).sin()).collect();
    let oo = offsets(&OBS);
    let z: Vec<Vec<f64>> = (0..3)
        .map(|k| out(&l.agents[k].actor, &to64(&obs[oo[k]..oo[k] + OBS[k]])))
        .collect();
    let mut a = vec![0.0f32; 7];
    let state = l.rng.state();
    l.act_deterministic(&obs, &mut a);
    assert_eq!(l.rng.state(), state, "evaluation draws nothing");
    for (k, off) in [(0, 0), (2, 5)] {
        for c in 0..ACT[k] {
            let want = z[k][c].tanh();
            assert!(
                (a[off + c] as f64 - want).abs() < 1e-6,
                "{} vs {want}",
                a[off + c]
            );
        }
    }
    assert!((a[2..5].iter().sum::<f32>() - 1.0).abs() < 1e-5);
    // Training actions: the stream's draws agent after agent (a Box agent's normals, the
    // simplex agent's Gumbel uniforms), the noise added to tanh(z) and clipped to [−1, 1].
    let mut rng = l.rng.clone();
    let mut at_edge = 0;
    for _ in 0..300 {
        l.act(&obs, &mut a);
        let mut want = vec![];
        for k in 0..3 {
            match KINDS[k] {
                ActionKind::Box => {
                    let mut eps = vec![0.0f32; ACT[k]];
                    crate::noise::normals(&mut rng, &mut eps, &mut [0.0; 4]);
                    want.extend(
                        z[k].iter()
                            .zip(&eps)
                            .map(|(v, &e)| (v.tanh() + (0.5f32 * e) as f64).clamp(-1.0, 1.0)),
                    );
                }
                ActionKind::Simplex => want.extend(gumbel_sample(&z[k], &mut rng)),
            }
        }
        for (got, want) in a.iter().zip(&want) {
            assert!((*got as f64 - want).abs() < 1e-6, "{got} vs {want}");
        }
        assert!(a[..2]
            .iter()
            .chain(&a[5..])
            .all(|v| (-1.0..=1.0).contains(v)));
        at_edge += a[..2]
            .iter()
            .chain(&a[5..])
            .filter(|v| v.abs() == 1.0)
            .count();
    }
    assert_eq!(l.rng, rng);
    assert!(at_edge > 0, "the clip to [−1, 1] acts");
    let simplex_only: Learner<f32> = Learner::new(&s, &OBS, &ACT).unwrap();
    assert_eq!(simplex_only.action_kinds(), &[ActionKind::Simplex; 3]);
    assert!(Learner::<f32>::with_action_kinds(&s, &OBS, &ACT, &KINDS[..2]).is_err());
}

#[test]
fn any_thread_count_gives_bit_identical_rounds_with_box_agents() {
    // A batch of 600 rows is cut into pieces of 256, 256 and 88 rows.
    let obs = [4, 4, 3];
    let act = [3, 3, 2];
    let replay = random_replay(900, 8, &obs, &act);
    let on_replay = Smoothing {
        on_replay_actions: true,
        ..Smoothing::maddpg_pc()
    };
    let s = Settings {
        hidden: vec![16, 16],
        buffer: 1000,
        ..small_settings(
            vec![
                AgentSettings {
                    smoothing: Some(on_replay),
                    ..AgentSettings::maddpg_pc(3)
                },
                AgentSettings::matd3(),
                AgentSettings::ddpg(),
            ],
            600,
        )
    };
    let run = |threads: usize| {
        let mut l: Learner<f32> = Learner::with_action_kinds(&s, &obs, &act, &KINDS).unwrap();
        l.set_threads(threads).unwrap();
        let mut a = vec![0.0; 8];
        let mut acted = vec![];
        for _ in 0..4 {
            l.act(replay.obs(3), &mut a);
            acted.extend(a.iter().map(|v| v.to_bits()));
            l.update_round(&replay).unwrap();
        }
        (tensors(&l), l.state(), l.last_losses().to_vec(), acted)
    };
    let one = run(1);
    assert_eq!(one, run(2));
    assert_eq!(one, run(3));
}

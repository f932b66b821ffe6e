//! Timing of one update round at simple_spread shapes, against the matrix-product peak of
//! the same `gemm` setup.

use std::time::Instant;

use crate::kernels::gemm::matmul;
use crate::learner::Learner;
use crate::linalg::{MatMut, MatRef};
use crate::replay::Replay;
use crate::rng::Rng;
use crate::settings::{AgentSettings, Combine, CriticInput, Settings};

/// Timing of one update round.
#[derive(Clone, Debug, PartialEq)]
pub struct BenchResult {
    /// Critics per agent U.
    pub critics: usize,
    /// Agents updated per round.
    pub agents: usize,
    /// Threads the rounds ran on.
    pub threads: usize,
    /// Rounds timed (after warm-up), in blocks of 10.
    pub rounds: usize,
    /// Wall time of one round in the fastest block, seconds (robust to other load).
    pub seconds_per_round: f64,
    /// Mean wall time of one round over all blocks, seconds.
    pub mean_seconds_per_round: f64,
    /// Median wall time of a round, each timed alone, seconds (the figure to hold against a
    /// training run's median round, which a spell of other load moves as much).
    pub median_seconds_per_round: f64,
    /// Wall time of one training step's soft actions (every agent's actor on one observation
    /// and its Gumbel-softmax sample, [`Learner::act`]), seconds: the fastest of blocks of
    /// [`ACT_BLOCK`] steps.
    pub act_seconds_per_step: f64,
    /// Matrix-product FLOPs of one round ([`update_round_flops`]).
    pub flops_per_round: f64,
    /// Achieved GFLOP/s (matrix products only, over the whole round's time, fastest block).
    pub gflops: f64,
    /// Measured peak GFLOP/s of the same gemm setup on large square matrices, one thread: the
    /// highest figure sampled during the benchmark.
    pub peak_gflops: f64,
    /// `gflops / peak_gflops`.
    pub fraction_of_peak: f64,
}

/// FLOPs of a forward pass of `rows` rows through layers `sizes`: `Σ 2·rows·in·out`.
fn forward_flops(sizes: &[usize], rows: f64) -> f64 {
    sizes
        .windows(2)
        .map(|w| 2.0 * rows * (w[0] * w[1]) as f64)
        .sum()
}

/// FLOPs of back-propagating through the hidden layers (`Σ_{l≥1} 2·rows·in·out`).
fn hidden_backward_flops(sizes: &[usize], rows: f64) -> f64 {
    sizes
        .windows(2)
        .skip(1)
        .map(|w| 2.0 * rows * (w[0] * w[1]) as f64)
        .sum()
}

/// Matrix-product FLOPs (2·m·n·k per product) of one update round, counting per agent i:
/// the target actors it needs (forward), U target critics (forward), U critics (forward,
/// weight gradients `2·B·in·out` per layer, and back-propagation through the hidden layers),
/// and the actor step: actor forward, each critic the actor ascends (forward, hidden
/// back-propagation, and `2·B·A_i·H₁` for the gradient of its own action columns), then the
/// actor's weight gradients and hidden back-propagation. Element-wise work is not counted.
pub fn update_round_flops(settings: &Settings, obs_dims: &[usize], action_dims: &[usize]) -> f64 {
    let b = settings.batch as f64;
    let n = obs_dims.len();
    let net = |i: usize, o: usize| {
        let mut s = vec![i];
        s.extend(&settings.hidden);
        s.push(o);
        s
    };
    let (ow, aw): (usize, usize) = (obs_dims.iter().sum(), action_dims.iter().sum());
    let mut total = 0.0;
    for i in 0..n {
        let cfg = settings.agent(i);
        let (seen, d): (Vec<usize>, usize) = match cfg.critic_input {
            CriticInput::Centralized => ((0..n).collect(), ow + aw),
            CriticInput::Local => (vec![i], obs_dims[i] + action_dims[i]),
        };
        let critic = net(d, 1);
        let actor = net(obs_dims[i], action_dims[i]);
        let u = cfg.critics as f64;
        let ascended = match cfg.combine {
            Combine::Mean => u,
            Combine::Min => 1.0,
        };
        for &k in &seen {
            total += forward_flops(&net(obs_dims[k], action_dims[k]), b);
        }
        total += u * forward_flops(&critic, b);
        total += u * (2.0 * forward_flops(&critic, b) + hidden_backward_flops(&critic, b));
        let per_policy_step = forward_flops(&actor, b)
            + ascended
                * (forward_flops(&critic, b)
                    + hidden_backward_flops(&critic, b)
                    + 2.0 * b * (action_dims[i] * settings.hidden[0]) as f64)
            + forward_flops(&actor, b)
            + hidden_backward_flops(&actor, b);
        total += per_policy_step / cfg.policy_delay as f64;
    }
    total
}

/// GFLOP/s of the fastest of `reps` products of two `n × n` f32 matrices, single-threaded
/// (each product timed alone, so that other load on the machine rarely lowers the figure).
pub fn gemm_peak_gflops(n: usize, reps: usize) -> f64 {
    let mut probe = PeakProbe::new(n);
    (0..reps.max(1)).map(|_| probe.sample()).fold(0.0, f64::max)
}

/// Two random `n × n` f32 matrices and their product's buffer, kept for timing the product
/// again and again (the peak sampled between blocks of a benchmark).
pub struct PeakProbe {
    n: usize,
    a: Vec<f32>,
    b: Vec<f32>,
    c: Vec<f32>,
}

impl PeakProbe {
    /// Random operands of size `n × n`, multiplied once to warm up.
    pub fn new(n: usize) -> Self {
        let mut rng = Rng::new(1);
        let a: Vec<f32> = (0..n * n).map(|_| rng.uniform(-1.0, 1.0) as f32).collect();
        let b: Vec<f32> = (0..n * n).map(|_| rng.uniform(-1.0, 1.0) as f32).collect();
        let mut probe = PeakProbe {
            n,
            a,
            b,
            c: vec![0.0; n * n],
        };
        probe.product(false);
        probe
    }

    /// GFLOP/s of one more product, single-threaded.
    pub fn sample(&mut self) -> f64 {
        let t = Instant::now();
        self.product(true);
        2.0 * (self.n as f64).powi(3) / t.elapsed().as_secs_f64() / 1e9
    }

    fn product(&mut self, accumulate: bool) {
        let n = self.n;
        matmul(
            MatMut::new(&mut self.c, n, n, n),
            MatRef::new(&self.a, n, n, n),
            MatRef::new(&self.b, n, n, n),
            accumulate,
        );
    }
}

/// Seconds for the first layer of `u` critics at simple_spread shapes (`[1024 × 69]·[69 × 64]`
/// plus the same for the weight gradient): run one by one, and stacked as one product with
/// `u·64` columns. Best of `reps` repetitions each.
pub fn first_layer_stacking(u: usize, reps: usize) -> (f64, f64) {
    let (b, d, h) = (1024, 69, 64);
    let mut rng = Rng::new(2);
    let mut fill = |n: usize| {
        (0..n)
            .map(|_| rng.uniform(-1.0, 1.0) as f32)
            .collect::<Vec<f32>>()
    };
    let x = fill(b * d);
    let w = fill(d * h * u);
    let delta = fill(b * h * u);
    let mut y = vec![0.0f32; b * h * u];
    let mut gw = vec![0.0f32; d * h * u];
    let time = |f: &mut dyn FnMut()| {
        let mut best = f64::MAX;
        for _ in 0..reps {
            let t = Instant::now();
            f();
            best = best.min(t.elapsed().as_secs_f64());
        }
        best
    };
    let xm = MatRef::new(&x, b, d, d);
    let one_by_one = time(&mut || {
        for j in 0..u {
            let wj = &w[j * d * h..(j + 1) * d * h];
            let yj = &mut y[j * b * h..(j + 1) * b * h];
            matmul(
                MatMut::new(yj, b, h, h),
                xm,
                MatRef::new(wj, d, h, h),
                false,
            );
            let dj = &delta[j * b * h..(j + 1) * b * h];
            let gj = &mut gw[j * d * h..(j + 1) * d * h];
            matmul(
                MatMut::new(gj, d, h, h),
                xm.t(),
                MatRef::new(dj, b, h, h),
                false,
            );
        }
    });
    let stacked = time(&mut || {
        let wide = u * h;
        matmul(
            MatMut::new(&mut y, b, wide, wide),
            xm,
            MatRef::new(&w, d, wide, wide),
            false,
        );
        matmul(
            MatMut::new(&mut gw, d, wide, wide),
            xm.t(),
            MatRef::new(&delta, b, wide, wide),
            false,
        );
    });
    (one_by_one, stacked)
}

/// simple_spread shapes: 3 agents, observation 18, action 5 (critic input 69).
pub const SPREAD_OBS: [usize; 3] = [18, 18, 18];
/// simple_spread action sizes.
pub const SPREAD_ACT: [usize; 3] = [5, 5, 5];

const BLOCK: usize = 10;

/// Steps per timed block of [`Learner::act`] calls.
pub const ACT_BLOCK: usize = 1000;

/// Times `rounds` update rounds (after 3 warm-up rounds, in blocks of 10) of a learner with `agent` settings
/// for all agents and otherwise default settings (batch 1024, hidden 64-64) on `threads`
/// threads, on a buffer of `buffer_len` random transitions of simple_spread shapes.
///
/// `peak` measures the matrix-product peak in GFLOP/s (e.g. [`PeakProbe::sample`]): it is
/// called three times before the first block and once after every block (followed by one
/// untimed round, so that the next block does not start with caches the probe emptied), and
/// the result holds the highest figure: a spell in which the machine runs slower lowers
/// neither the peak nor the fastest block.
pub fn bench_update_round(
    agent: AgentSettings,
    rounds: usize,
    buffer_len: usize,
    threads: usize,
    peak: &mut dyn FnMut() -> f64,
) -> BenchResult {
    bench_update_round_with(agent, rounds, buffer_len, threads, false, peak)
}

/// [`bench_update_round`] with the learner's [`crate::Diagnostics`] on or off.
pub fn bench_update_round_with(
    agent: AgentSettings,
    rounds: usize,
    buffer_len: usize,
    threads: usize,
    diagnostics: bool,
    peak: &mut dyn FnMut() -> f64,
) -> BenchResult {
    let settings = Settings {
        agents: vec![agent],
        ..Settings::default()
    };
    let (obs, act) = (&SPREAD_OBS, &SPREAD_ACT);
    let mut replay = Replay::new(buffer_len.max(1), obs, act).expect("valid shapes");
    let mut rng = Rng::new(5);
    let mut o = [0.0f32; 54];
    let mut o2 = [0.0f32; 54];
    let mut a = [0.0f32; 15];
    for _ in 0..buffer_len.max(1) {
        o.iter_mut()
            .chain(o2.iter_mut())
            .for_each(|v| *v = rng.uniform(-1.0, 1.0) as f32);
        a.iter_mut().for_each(|v| *v = rng.uniform(0.0, 0.4) as f32);
        replay.push(&o, &a, &[-1.0, -1.5, -2.0], &o2, &[false; 3]);
    }
    let mut learner: Learner<f32> = Learner::new(&settings, obs, act).expect("valid settings");
    learner.set_threads(threads).expect("threads start");
    learner.set_diagnostics(diagnostics);
    for _ in 0..3 {
        learner.update_round(&replay).expect("shapes match");
    }
    let mut peak_gflops = (0..3).map(|_| peak()).fold(0.0, f64::max);
    let blocks = rounds.div_ceil(BLOCK).max(1);
    let (mut best, mut total) = (f64::MAX, 0.0);
    let mut each = Vec::with_capacity(blocks * BLOCK);
    for _ in 0..blocks {
        let t = Instant::now();
        for _ in 0..BLOCK {
            let r = Instant::now();
            learner.update_round(&replay).expect("shapes match");
            each.push(r.elapsed().as_secs_f64());
        }
        let s = t.elapsed().as_secs_f64();
        best = best.min(s);
        total += s;
        peak_gflops = peak_gflops.max(peak());
        learner.update_round(&replay).expect("shapes match");
    }
    each.sort_by(f64::total_cmp);
    let median_seconds_per_round = each[each.len() / 2];
    let act_seconds_per_step = time_acting(&mut learner, &mut rng, blocks.min(20));
    let seconds_per_round = best / BLOCK as f64;
    let mean_seconds_per_round = total / (blocks * BLOCK) as f64;
    let rounds = blocks * BLOCK;
    let flops_per_round = update_round_flops(&settings, obs, act);
    let gflops = flops_per_round / seconds_per_round / 1e9;
    BenchResult {
        critics: agent.critics,
        agents: obs.len(),
        threads: learner.threads(),
        rounds,
        seconds_per_round,
        mean_seconds_per_round,
        median_seconds_per_round,
        act_seconds_per_step,
        flops_per_round,
        gflops,
        peak_gflops,
        fraction_of_peak: gflops / peak_gflops,
    }
}

/// Seconds per step of [`Learner::act`] on random observations of simple_spread shapes: the
/// fastest of `blocks` blocks of [`ACT_BLOCK`] steps.
fn time_acting(learner: &mut Learner<f32>, rng: &mut Rng, blocks: usize) -> f64 {
    let mut obs = [0.0f32; 54];
    let mut actions = [0.0f32; 15];
    let mut best = f64::MAX;
    for _ in 0..blocks.max(1) {
        obs.iter_mut()
            .for_each(|v| *v = rng.uniform(-1.0, 1.0) as f32);
        let t = Instant::now();
        for step in 0..ACT_BLOCK {
            // A new observation each step, as in training (one value changed is enough).
            obs[step % obs.len()] = actions[step % actions.len()];
            learner.act(&obs, &mut actions);
        }
        best = best.min(t.elapsed().as_secs_f64());
    }
    best / ACT_BLOCK as f64
}

/// MADDPG-UPC (U = 1 is MADDPG with smoothing off) for U = 1..=`max_critics`: one result each.
pub fn bench_simple_spread(max_critics: usize, rounds: usize) -> Vec<BenchResult> {
    let mut probe = PeakProbe::new(1024);
    (1..=max_critics)
        .map(|u| {
            let agent = if u == 1 {
                AgentSettings::maddpg()
            } else {
                AgentSettings::maddpg_pc(u)
            };
            bench_update_round(agent, rounds, 100_000, 1, &mut || probe.sample())
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flop_count_of_one_maddpg_round_at_spread_shapes() {
        // Per agent, B = 1024, H = 64, D = 69, O = 18, A = 5:
        // actor fwd 2B(18·64 + 64·64 + 64·5) = 2B·5568; critic fwd 2B(69·64 + 64·64 + 64) = 2B·8576.
        let s = Settings::default();
        let b = 1024.0;
        let (af, cf) = (2.0 * b * 5568.0, 2.0 * b * 8576.0);
        let (ch, ah) = (
            2.0 * b * (64.0 * 64.0 + 64.0),
            2.0 * b * (64.0 * 64.0 + 64.0 * 5.0),
        );
        let per_agent =
            3.0 * af + cf + (2.0 * cf + ch) + af + (cf + ch + 2.0 * b * 5.0 * 64.0) + af + ah;
        let got = update_round_flops(&s, &SPREAD_OBS, &SPREAD_ACT);
        assert!(
            (got - 3.0 * per_agent).abs() < 1.0,
            "{got} vs {}",
            3.0 * per_agent
        );
    }

    #[test]
    fn a_tiny_bench_runs() {
        let r = bench_update_round(AgentSettings::maddpg_pc(2), 1, 2000, 2, &mut || 1.0);
        assert!(r.seconds_per_round > 0.0 && r.gflops > 0.0);
        assert!(r.median_seconds_per_round >= r.seconds_per_round * 0.5);
        assert!(r.act_seconds_per_step > 0.0);
        assert!(gemm_peak_gflops(64, 1) > 0.0);
        let (a, b) = first_layer_stacking(2, 1);
        assert!(a > 0.0 && b > 0.0);
    }
}

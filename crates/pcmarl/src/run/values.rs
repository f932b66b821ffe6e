//! Value measurements (`value_every`): how far each agent's critics are from the return its
//! policy actually gets, the measurement of the TD3 paper's over-estimation figure
//! (Fujimoto et al. 2018, fig. 1) on the particle environments.
//!
//! Every `value_every` training episodes, `value_states` episodes start from fixed states (the
//! resets seeded [`value_seed`]`(seed, s)`, the same states at every measurement of a run) and
//! are played for `episode_len + value_horizon` steps with the **training** policy: each
//! agent's soft Gumbel-softmax sample, whose noise comes from a stream of the measurement's own
//! ([`Learner::act_from`]), so neither the training environment nor the learner's stream moves.
//! At each of the first `episode_len` steps `t` — the states the critics are trained on — and
//! for each agent `i`, the critics' values at the state and the joint action taken,
//! `Q_j(x_t, a_t)`, meet the Monte-Carlo return that followed,
//! `G_t = Σ_{k<H} γ^k r_{t+k}` with `H = value_horizon`.
//!
//! The critic's target bootstraps at the end of an episode (a time limit is not terminal), so
//! what it estimates is the return of the policy acting on without end; the particle worlds do
//! not depend on the step count, so playing past `episode_len` measures exactly that, up to a
//! dropped tail of at most `γ^H` of the rest (0.95¹⁵⁰ ≈ 5·10⁻⁴ at the default). Following the
//! sampled policy rather than the deterministic one is what makes `G_t` an unbiased sample of
//! `Q^π(x_t, a_t)` for the policy whose value the critics learn, so a nonzero bias is the
//! critics' (over- or under-estimation), not a difference between two policies; the spread of
//! `Q − G` includes the sampling noise of `G` itself, the same for every algorithm.
//!
//! One row of `values.csv` per measurement and agent: `episode` (the training episode it
//! followed, as in evaluations.csv), `agent`, `team` (`adversaries` or `good`), `samples` (states × `episode_len`), then over the
//! samples `return_mean` and `return_std` of `G`, `q_mean` (the mean of `Q_mean = (1/U) Σ_j
//! Q_j`), `bias` (mean `Q_mean − G`), `error_std` (its standard deviation), `abs_error` (mean
//! `|Q_mean − G|`), `disagreement` (mean `std_j Q_j`, 0 for one critic), and per critic `j`
//! `q<j>_bias` and `q<j>_error_std` (empty for an agent with fewer critics).

use std::path::Path;

use learners::{Learner, Rng};

use super::csv_log::{self, CsvLog};
use crate::config::TrainConfig;

/// Name of the log of value measurements.
pub const VALUES_FILE: &str = "values.csv";

/// The reset seed of the `s`-th fixed start state (from 0) of a run seeded `seed`.
pub fn value_seed(seed: u64, s: usize) -> u64 {
    seed.wrapping_add(2_000_003).wrapping_add(s as u64)
}

/// The seed of the stream of the `k`-th measurement's (from 0) action draws.
fn stream_seed(seed: u64, k: usize) -> u64 {
    seed.wrapping_add(3_000_017).wrapping_add(k as u64)
}

/// The measurements' environment and log.
pub struct ValueProbe {
    env: mpe::Env,
    log: CsvLog,
    every: usize,
    states: usize,
    horizon: usize,
    episode_len: usize,
    gamma: f64,
    seed: u64,
    /// Columns per critic: the most critics of an agent.
    critics: usize,
    /// Agent names as columns have them.
    names: Vec<String>,
    /// Each agent's team name.
    teams: Vec<&'static str>,
}

/// One agent's sums over the samples of a measurement.
#[derive(Clone, Debug, Default)]
struct Sums {
    n: f64,
    g: Moments,
    q_mean: f64,
    error: Moments,
    abs_error: f64,
    disagreement: f64,
    per_critic: Vec<Moments>,
}

/// Sum and sum of squares.
#[derive(Clone, Copy, Debug, Default)]
struct Moments {
    sum: f64,
    squares: f64,
}

impl Moments {
    fn add(&mut self, x: f64) {
        self.sum += x;
        self.squares += x * x;
    }

    /// Mean and population standard deviation over `n` values.
    fn mean_std(&self, n: f64) -> (f64, f64) {
        let mean = self.sum / n;
        (mean, (self.squares / n - mean * mean).max(0.0).sqrt())
    }
}

impl ValueProbe {
    /// Opens the measurements `config` asks for (`None` for `value_every = 0`) in the run
    /// directory `dir`, whose checkpoint holds `done` episodes: values.csv keeps its rows of
    /// measurements before `done`.
    pub fn open(
        config: &TrainConfig,
        dir: &Path,
        agents: &[String],
        adversary: &[bool],
        done: usize,
        learner: &Learner<f32>,
    ) -> anyhow::Result<Option<ValueProbe>> {
        if config.value_every == 0 {
            return Ok(None);
        }
        let critics = (0..learner.num_agents())
            .map(|i| learner.critics(i).len())
            .max()
            .unwrap_or(1);
        let path = dir.join(VALUES_FILE);
        let kept = csv_log::rows_before(&path, done)?;
        Ok(Some(ValueProbe {
            env: mpe::Env::new(config.env_config()?)?,
            log: CsvLog::open(&path, &header(critics), kept)?,
            every: config.value_every,
            states: config.value_states,
            horizon: config.value_horizon,
            episode_len: config.episode_len,
            gamma: config.gamma,
            seed: config.seed,
            critics,
            names: agents.iter().map(|a| csv_log::column_safe(a)).collect(),
            teams: adversary.iter().map(|&a| csv_log::team_name(a)).collect(),
        }))
    }

    /// Measures after training episode `episode` (from 0) when a measurement falls due, and
    /// returns its values as `value/<agent>/<column>` scalars.
    pub fn after_episode(
        &mut self,
        episode: usize,
        learner: &mut Learner<f32>,
    ) -> anyhow::Result<Vec<(String, f32)>> {
        let finished = episode + 1;
        if !finished.is_multiple_of(self.every) {
            return Ok(Vec::new());
        }
        let sums = self.measure(finished / self.every - 1, learner)?;
        let mut scalars = Vec::new();
        for ((name, team), s) in self.names.iter().zip(&self.teams).zip(&sums) {
            let row = csv_log::agent_row(
                &format!("{episode},{name},{team}"),
                values(s, self.critics),
                &format!("value/{name}"),
                &mut scalars,
            );
            self.log.append(&row)?;
        }
        Ok(scalars)
    }

    /// Syncs values.csv (at a checkpoint).
    pub fn sync(&mut self) -> anyhow::Result<()> {
        self.log.sync()
    }

    /// Plays the `k`-th measurement and returns each agent's sums.
    fn measure(&mut self, k: usize, learner: &mut Learner<f32>) -> anyhow::Result<Vec<Sums>> {
        let env = &mut self.env;
        let n = env.num_agents();
        let (len, horizon) = (self.episode_len, self.horizon);
        let (obs_w, act_w) = (env.total_obs_dim(), env.total_action_dim());
        let mut rng = Rng::new(stream_seed(self.seed, k));
        let mut obs = vec![0.0f32; obs_w * len];
        let mut actions = vec![0.0f32; act_w * len];
        let (mut next, mut act) = (vec![0.0f32; obs_w], vec![0.0f32; act_w]);
        let mut rewards = vec![vec![0.0f64; n]; len + horizon];
        let mut sums: Vec<Sums> = (0..n)
            .map(|i| Sums {
                per_critic: vec![Moments::default(); learner.critics(i).len()],
                ..Sums::default()
            })
            .collect();
        let mut q = Vec::new();
        for s in 0..self.states {
            env.reset_flat(Some(value_seed(self.seed, s)), &mut next)?;
            for (t, r) in rewards.iter_mut().enumerate() {
                learner.act_from(&mut rng, &next, &mut act);
                if t < len {
                    obs[t * obs_w..(t + 1) * obs_w].copy_from_slice(&next);
                    actions[t * act_w..(t + 1) * act_w].copy_from_slice(&act);
                }
                env.step_flat(&act, &mut next, r)?;
            }
            for t in 0..len {
                let (o, a) = (
                    &obs[t * obs_w..(t + 1) * obs_w],
                    &actions[t * act_w..(t + 1) * act_w],
                );
                for (i, sum) in sums.iter_mut().enumerate() {
                    let g = discounted(rewards[t..t + horizon].iter().map(|r| r[i]), self.gamma);
                    q.resize(sum.per_critic.len(), 0.0);
                    learner.q_values(i, o, a, &mut q);
                    sum.add(g, &q);
                }
            }
        }
        Ok(sums)
    }
}

/// `Σ_k γ^k r_k`.
fn discounted(rewards: impl DoubleEndedIterator<Item = f64>, gamma: f64) -> f64 {
    rewards.rev().fold(0.0, |g, r| r + gamma * g)
}

impl Sums {
    /// Adds a sample: the return `g` and the critics' values `q` at its state and action.
    fn add(&mut self, g: f64, q: &[f64]) {
        let u = q.len() as f64;
        let q_mean = q.iter().sum::<f64>() / u;
        let spread = (q.iter().map(|v| (v - q_mean).powi(2)).sum::<f64>() / u).sqrt();
        self.n += 1.0;
        self.g.add(g);
        self.q_mean += q_mean;
        self.error.add(q_mean - g);
        self.abs_error += (q_mean - g).abs();
        self.disagreement += spread;
        for (m, v) in self.per_critic.iter_mut().zip(q) {
            m.add(v - g);
        }
    }
}

/// The columns of values.csv for agents of up to `critics` critics.
fn header(critics: usize) -> String {
    let mut cols = vec!["episode".to_string(), "agent".into(), "team".into()];
    cols.extend(values(&Sums::default(), critics).map(|(name, _)| name));
    cols.join(",")
}

/// A measurement's values of one agent by column name (`None`: an empty cell), with `critics`
/// columns pairs per critic.
fn values(s: &Sums, critics: usize) -> impl Iterator<Item = (String, Option<f64>)> + '_ {
    let n = s.n.max(1.0);
    let (return_mean, return_std) = s.g.mean_std(n);
    let (bias, error_std) = s.error.mean_std(n);
    let fixed = [
        ("samples", s.n),
        ("return_mean", return_mean),
        ("return_std", return_std),
        ("q_mean", s.q_mean / n),
        ("bias", bias),
        ("error_std", error_std),
        ("abs_error", s.abs_error / n),
        ("disagreement", s.disagreement / n),
    ];
    let per_critic = (0..critics).flat_map(move |j| {
        let m = s.per_critic.get(j).map(|m| m.mean_std(n));
        [
            (format!("q{j}_bias"), m.map(|m| m.0)),
            (format!("q{j}_error_std"), m.map(|m| m.1)),
        ]
    });
    fixed
        .into_iter()
        .map(|(name, v)| (name.to_string(), Some(v)))
        .chain(per_critic)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn discounted_returns_sum_gamma_powers() {
        let g = discounted([1.0, 2.0, 4.0].into_iter(), 0.5);
        assert_eq!(g, 1.0 + 0.5 * 2.0 + 0.25 * 4.0);
    }

    #[test]
    fn sums_give_bias_spread_and_disagreement() {
        let mut s = Sums {
            per_critic: vec![Moments::default(); 2],
            ..Sums::default()
        };
        s.add(1.0, &[2.0, 4.0]); // Q_mean 3, error 2, spread 1
        s.add(3.0, &[3.0, 3.0]); // Q_mean 3, error 0, spread 0
        let v: Vec<(String, Option<f64>)> = values(&s, 3).collect();
        let get = |name: &str| v.iter().find(|(n, _)| n == name).unwrap().1;
        assert_eq!(get("samples"), Some(2.0));
        assert_eq!(get("return_mean"), Some(2.0));
        assert_eq!(get("return_std"), Some(1.0));
        assert_eq!(get("q_mean"), Some(3.0));
        assert_eq!(get("bias"), Some(1.0));
        assert_eq!(get("error_std"), Some(1.0));
        assert_eq!(get("abs_error"), Some(1.0));
        assert_eq!(get("disagreement"), Some(0.5));
        assert_eq!(get("q0_bias"), Some(0.5)); // (1 + 0) / 2
        assert_eq!(get("q1_bias"), Some(1.5)); // (3 + 0) / 2
        assert_eq!(get("q1_error_std"), Some(1.5));
        assert_eq!(get("q2_bias"), None, "an agent with two critics");
        assert_eq!(header(1).split(',').count(), 3 + 8 + 2);
    }
}

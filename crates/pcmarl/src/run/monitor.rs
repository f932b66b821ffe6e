//! What a run shows of itself while it trains, besides episodes.csv: TensorBoard scalars
//! (`tensorboard`), the critic ensembles' diagnostics (`diagnostics`, or `tensorboard`) and
//! periodic evaluations of its deterministic policies (`eval_every`) and measurements of the
//! critics' values against Monte-Carlo returns (`value_every`, [`super::values`]).
//!
//! - **Scalars**, one event per episode at step = the episode's number in episodes.csv:
//!   `return/all`, `return/<agent>`, `return/<team>` and `task/<indicator>` (the columns of
//!   episodes.csv); every `diagnostics_every` episodes `agent/<name>/critic_loss`,
//!   `agent/<name>/actor_loss` (of the last update round, when a round ran since the last
//!   diagnostics), `speed/episodes_per_sec` and `speed/round_ms` (the median round since the
//!   last diagnostics), and the critic ensembles' diagnostics below as `agent/<name>/<column>`;
//!   after each evaluation the same `eval/return/…` and `eval/task/…` as the evaluation's row.
//! - **Diagnostics** of the critic ensembles (`diagnostics = true`, or `tensorboard = true`),
//!   every `diagnostics_every` episodes: a row of `rounds.csv` per agent, `episode` (the
//!   training episode it followed, as in evaluations.csv), `agent` (its name as in the columns
//!   of episodes.csv), `team` (`adversaries` or `good`, as the team columns of episodes.csv),
//!   `update` (the agent's critic update the values are of), then the
//!   [`learners::Diagnostics`] of that agent's last update (docs/algorithms.md, section 9):
//!   `shared_loss` (`L_PC`), `q_mean` (`mean_b Q_mean`), `disagreement` (`mean_b std_j Q_j`),
//!   `y_mean`, `y_std`, `yj_spread` (`mean_b std_j y_j`), `td_abs` (`mean_b |y − Q_mean|`),
//!   `critic_grad_norm` (over every tensor of the U critics, before clipping),
//!   `actor_grad_norm` (before clipping; empty when the actor waited for its policy delay),
//!   `smoothing_abs` (mean `|e|` of the target smoothing noise per entry; empty without
//!   smoothing), then `critic<j>_loss` (`L_j`) and `q<j>_mean` (`mean_b Q_j`) for j from 0 to
//!   the most critics of an agent (empty for an agent with fewer). An agent has a row when it
//!   updated since the last diagnostics and since the last checkpoint (the start of the
//!   process counting as both), so that a resumed run writes the rows an uninterrupted one
//!   does: the values of an update before the checkpoint are not in it.
//! - **Evaluations**, every `eval_every` episodes: `eval_episodes` episodes played with the
//!   deterministic actions `softmax(logits)` on an environment of their own, one row of means
//!   in `evaluations.csv` (the columns of episodes.csv; `episode` is the training episode it
//!   followed). The `k`-th evaluation of a run (k = 0 after `eval_every` episodes) resets its
//!   first episode with [`eval_seed`]`(seed, k)` and its later ones continue that stream: it
//!   gives the numbers of `pcmarl eval DIR --deterministic --seed S` on the checkpoint of
//!   that moment.
//! - **Value measurements**, every `value_every` episodes: a row per agent of `values.csv`
//!   ([`super::values`]), and as TensorBoard scalars `value/<agent>/<column>`.
//!
//! Nothing here steps the training environment or draws from the learner's random stream, and
//! checkpoints do not record the monitoring keys, so episodes.csv and the checkpoint are the
//! same bytes with monitoring on or off (the diagnostics only read what the update rounds
//! compute). The logs are synced with each checkpoint and cut back to it when the run resumes,
//! so a killed run logs every episode once.

use std::path::Path;
use std::time::Instant;

use learners::{Diagnostics, Learner, MultiAgentEnv, Trainer};

use super::csv_log::{self, CsvLog, RowValues, INDICATORS};
use super::tensorboard::EventLog;
use super::values::ValueProbe;
use super::{summary, EVALUATIONS_FILE};
use crate::config::TrainConfig;
use crate::evaluate;

/// Name of the log of the critic ensembles' diagnostics.
pub const ROUNDS_FILE: &str = "rounds.csv";

/// The first reset seed of the `k`-th evaluation (from 0) of a run seeded `seed`.
pub fn eval_seed(seed: u64, k: usize) -> u64 {
    seed.wrapping_add(1_000_003).wrapping_add(k as u64)
}

/// A run's TensorBoard log and evaluations, each there when its key asks for it.
pub struct Monitor {
    events: Option<Events>,
    rounds: Option<Rounds>,
    evaluation: Option<Evaluation>,
    values: Option<ValueProbe>,
    /// Episodes between diagnostics.
    every: usize,
    /// Agent names as tags and columns have them (`agent 0` → `agent_0`).
    names: Vec<String>,
    adversary: Vec<bool>,
}

/// The event file and what the diagnostics count from.
struct Events {
    log: EventLog,
    since: Instant,
    since_episodes: usize,
    since_rounds: usize,
}

/// rounds.csv, and each agent's critic update that its last row or the last checkpoint saw.
struct Rounds {
    log: CsvLog,
    /// Columns per critic: the most critics of an agent.
    critics: usize,
    seen: Vec<u64>,
}

/// The evaluations' environment and log.
struct Evaluation {
    env: mpe::Env,
    log: CsvLog,
    every: usize,
    episodes: usize,
    episode_len: usize,
    seed: u64,
}

impl Monitor {
    /// Opens what `config` asks for in the run directory `dir`, whose checkpoint holds `done`
    /// episodes: evaluations.csv and rounds.csv keep their rows of episodes before `done`, and
    /// the event files of earlier processes are cut back to steps before `done`. Turns the
    /// `learner`'s diagnostics on when they are asked for.
    pub fn open(
        config: &TrainConfig,
        dir: &Path,
        agents: &[String],
        adversary: &[bool],
        done: usize,
        learner: &mut Learner<f32>,
    ) -> anyhow::Result<Monitor> {
        let events = match config.tensorboard {
            true => Some(Events {
                log: EventLog::open(dir, done)?,
                since: Instant::now(),
                since_episodes: done,
                since_rounds: 0,
            }),
            false => None,
        };
        let rounds = match config.diagnostics_on() {
            true => {
                learner.set_diagnostics(true);
                let critics = (0..learner.num_agents())
                    .map(|i| learner.critics(i).len())
                    .max()
                    .unwrap_or(1);
                let path = dir.join(ROUNDS_FILE);
                let kept = csv_log::rows_before(&path, done)?;
                Some(Rounds {
                    log: CsvLog::open(&path, &rounds_header(critics), kept)?,
                    critics,
                    seen: vec![0; learner.num_agents()],
                })
            }
            false => None,
        };
        let evaluation = match config.eval_every {
            0 => None,
            every => {
                let path = dir.join(EVALUATIONS_FILE);
                let header = csv_log::header(agents, adversary);
                let kept = csv_log::rows_before(&path, done)?;
                Some(Evaluation {
                    env: mpe::Env::new(config.env_config()?)?,
                    log: CsvLog::open(&path, &header, kept)?,
                    every,
                    episodes: config.eval_episodes,
                    episode_len: config.episode_len,
                    seed: config.seed,
                })
            }
        };
        Ok(Monitor {
            events,
            rounds,
            evaluation,
            values: ValueProbe::open(config, dir, agents, adversary, done, learner)?,
            every: config.diagnostics_every,
            names: agents.iter().map(|a| csv_log::column_safe(a)).collect(),
            adversary: adversary.to_vec(),
        })
    }

    /// Logs training episode `episode` (numbered from 0), whose row of episodes.csv holds
    /// `values`, and evaluates the policies when one falls due.
    pub fn after_episode<E: MultiAgentEnv>(
        &mut self,
        episode: usize,
        values: &RowValues,
        trainer: &mut Trainer<E>,
    ) -> anyhow::Result<()> {
        let finished = episode + 1;
        let mut scalars = self.tagged("", values);
        let due = self
            .evaluation
            .as_mut()
            .filter(|e| finished.is_multiple_of(e.every));
        if let Some(eval) = due {
            let means = eval.run(finished / eval.every - 1, trainer.learner_mut())?;
            eval.log
                .append(&csv_log::row(episode, &means, &self.adversary))?;
            scalars.extend(self.tagged("eval/", &means));
        }
        if let Some(probe) = &mut self.values {
            let tags = probe.after_episode(episode, trainer.learner_mut())?;
            if self.events.is_some() {
                scalars.extend(tags);
            }
        }
        let (names, adversary) = (&self.names, &self.adversary);
        let diagnostics = finished.is_multiple_of(self.every);
        if let Some(rounds) = self.rounds.as_mut().filter(|_| diagnostics) {
            let tags = rounds.append(episode, trainer.learner(), names, adversary)?;
            if self.events.is_some() {
                scalars.extend(tags);
            }
        }
        if let Some(events) = &mut self.events {
            if diagnostics {
                scalars.extend(events.diagnostics(finished, trainer, names));
            }
            events.log.scalars(episode, scalars)?;
            if diagnostics {
                events.log.flush()?;
            }
        }
        Ok(())
    }

    /// Syncs the logs (at a checkpoint of `learner`, which counts what they hold); the
    /// diagnostics of updates before it are not written any more.
    pub fn sync(&mut self, learner: &Learner<f32>) -> anyhow::Result<()> {
        if let Some(events) = &mut self.events {
            events.log.sync()?;
        }
        if let Some(rounds) = &mut self.rounds {
            rounds.see(learner);
            rounds.log.sync()?;
        }
        if let Some(eval) = &mut self.evaluation {
            eval.log.sync()?;
        }
        if let Some(probe) = &mut self.values {
            probe.sync()?;
        }
        Ok(())
    }

    /// A row's values as tagged scalars, each tag after `prefix` (none when there is no
    /// TensorBoard log).
    fn tagged(&self, prefix: &str, v: &RowValues) -> Vec<(String, f32)> {
        if self.events.is_none() {
            return Vec::new();
        }
        let returns = self.names.iter().zip(v.agents.iter().copied());
        let teams = csv_log::team_returns(&v.agents, &self.adversary);
        std::iter::once(("all".to_string(), v.total))
            .chain(returns.map(|(name, r)| (name.clone(), r)))
            .chain(teams)
            .map(|(name, r)| (format!("{prefix}return/{name}"), r as f32))
            .chain(
                INDICATORS
                    .iter()
                    .zip(v.indicators.iter().copied())
                    .map(|(name, x)| (format!("{prefix}task/{name}"), x as f32)),
            )
            .collect()
    }
}

impl Events {
    /// The losses of the last update round (when one ran since the last diagnostics: losses
    /// are not checkpointed) and the speed since the last diagnostics.
    fn diagnostics<E: MultiAgentEnv>(
        &mut self,
        finished: usize,
        trainer: &Trainer<E>,
        names: &[String],
    ) -> Vec<(String, f32)> {
        let mut out = Vec::new();
        let rounds = trainer.round_micros();
        let recent = &rounds[self.since_rounds.min(rounds.len())..];
        if !recent.is_empty() {
            for (name, l) in names.iter().zip(trainer.learner().last_losses()) {
                out.push((format!("agent/{name}/critic_loss"), l.critic as f32));
                if let Some(actor) = l.actor {
                    out.push((format!("agent/{name}/actor_loss"), actor as f32));
                }
            }
            let [median] = summary::round_quantiles_ms(recent, [0.5]);
            out.push(("speed/round_ms".into(), median as f32));
        }
        let seconds = self.since.elapsed().as_secs_f64().max(1e-9);
        let episodes = (finished - self.since_episodes) as f64;
        out.push(("speed/episodes_per_sec".into(), (episodes / seconds) as f32));
        self.since = Instant::now();
        self.since_episodes = finished;
        self.since_rounds = rounds.len();
        out
    }
}

/// The columns of rounds.csv for agents of up to `critics` critics.
fn rounds_header(critics: usize) -> String {
    let mut cols = vec![
        "episode".to_string(),
        "agent".into(),
        "team".into(),
        "update".into(),
    ];
    cols.extend(diagnostic_values(&Diagnostics::default(), critics).map(|(name, _)| name));
    cols.join(",")
}

/// The values of `d` by column name of rounds.csv (`None`: an empty cell), with `critics`
/// columns per critic.
fn diagnostic_values(
    d: &Diagnostics,
    critics: usize,
) -> impl Iterator<Item = (String, Option<f64>)> + '_ {
    let fixed = [
        ("shared_loss", Some(d.shared_loss)),
        ("q_mean", Some(d.q_mean)),
        ("disagreement", Some(d.disagreement)),
        ("y_mean", Some(d.y_mean)),
        ("y_std", Some(d.y_std)),
        ("yj_spread", Some(d.yj_spread)),
        ("td_abs", Some(d.td_abs)),
        ("critic_grad_norm", Some(d.critic_grad_norm)),
        ("actor_grad_norm", d.actor_grad_norm),
        ("smoothing_abs", d.smoothing_abs),
    ];
    let losses = (0..critics).map(|j| (format!("critic{j}_loss"), d.critic_losses.get(j).copied()));
    let means = (0..critics).map(|j| (format!("q{j}_mean"), d.q_means.get(j).copied()));
    fixed
        .into_iter()
        .map(|(name, v)| (name.to_string(), v))
        .chain(losses)
        .chain(means)
}

impl Rounds {
    /// Appends a row for each agent whose last update is new (after the last row and the last
    /// checkpoint) at the diagnostics after `episode`; returns the same values as scalars.
    fn append(
        &mut self,
        episode: usize,
        learner: &Learner<f32>,
        names: &[String],
        adversary: &[bool],
    ) -> anyhow::Result<Vec<(String, f32)>> {
        let mut scalars = Vec::new();
        for (i, name) in names.iter().enumerate() {
            let Some(d) = learner.diagnostics(i).filter(|d| d.update > self.seen[i]) else {
                continue;
            };
            let team = csv_log::team_name(adversary[i]);
            let row = csv_log::agent_row(
                &format!("{episode},{name},{team},{}", d.update),
                diagnostic_values(d, self.critics),
                &format!("agent/{name}"),
                &mut scalars,
            );
            self.log.append(&row)?;
        }
        self.see(learner);
        Ok(scalars)
    }

    /// Marks every agent's last update as written.
    fn see(&mut self, learner: &Learner<f32>) {
        for (i, seen) in self.seen.iter_mut().enumerate() {
            if let Some(d) = learner.diagnostics(i) {
                *seen = d.update;
            }
        }
    }
}

impl Evaluation {
    /// Plays the `k`-th evaluation and returns the means of its episodes.
    fn run(&mut self, k: usize, learner: &mut Learner<f32>) -> anyhow::Result<RowValues> {
        let seed = eval_seed(self.seed, k);
        let played = evaluate::play(
            &mut self.env,
            learner,
            self.episode_len,
            self.episodes,
            true,
            seed,
            |_| {},
        )?;
        let values: Vec<RowValues> = played.iter().map(|e| e.values()).collect();
        Ok(RowValues::mean(&values))
    }
}

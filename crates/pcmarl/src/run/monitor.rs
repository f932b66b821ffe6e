//! What a run shows of itself while it trains, besides episodes.csv: TensorBoard scalars
//! (`tensorboard`) and periodic evaluations of its deterministic policies (`eval_every`).
//!
//! - **Scalars**, one event per episode at step = the episode's number in episodes.csv:
//!   `return/all`, `return/<agent>`, `return/<team>` and `task/<indicator>` (the columns of
//!   episodes.csv); every `diagnostics_every` episodes `agent/<name>/critic_loss`,
//!   `agent/<name>/actor_loss` (of the last update round, when a round ran since the last
//!   diagnostics), `speed/episodes_per_sec` and `speed/round_ms` (the median round since the
//!   last diagnostics); after each evaluation the same `eval/return/…` and `eval/task/…` as
//!   the evaluation's row.
//! - **Evaluations**, every `eval_every` episodes: `eval_episodes` episodes played with the
//!   deterministic actions `softmax(logits)` on an environment of their own, one row of means
//!   in `evaluations.csv` (the columns of episodes.csv; `episode` is the training episode it
//!   followed). The `k`-th evaluation of a run (k = 0 after `eval_every` episodes) resets its
//!   first episode with [`eval_seed`]`(seed, k)` and its later ones continue that stream: it
//!   gives the numbers of `pcmarl eval DIR --deterministic --seed S` on the checkpoint of
//!   that moment.
//!
//! Nothing here steps the training environment or draws from the learner's random stream, and
//! checkpoints do not record the monitoring keys, so episodes.csv and the checkpoint are the
//! same bytes with monitoring on or off. Both logs are synced with each checkpoint and cut back
//! to it when the run resumes, so a killed run logs every episode once.

use std::path::Path;
use std::time::Instant;

use learners::{Learner, MultiAgentEnv, Trainer};

use super::csv_log::{self, CsvLog, RowValues, INDICATORS};
use super::tensorboard::EventLog;
use super::{summary, EVALUATIONS_FILE};
use crate::config::TrainConfig;
use crate::evaluate;

/// The first reset seed of the `k`-th evaluation (from 0) of a run seeded `seed`.
pub fn eval_seed(seed: u64, k: usize) -> u64 {
    seed.wrapping_add(1_000_003).wrapping_add(k as u64)
}

/// A run's TensorBoard log and evaluations, each there when its key asks for it.
pub struct Monitor {
    events: Option<Events>,
    evaluation: Option<Evaluation>,
    /// Agent names as tags and columns have them (`agent 0` → `agent_0`).
    names: Vec<String>,
    adversary: Vec<bool>,
}

/// The event file and what the diagnostics count from.
struct Events {
    log: EventLog,
    every: usize,
    since: Instant,
    since_episodes: usize,
    since_rounds: usize,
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
    /// episodes: evaluations.csv keeps its rows of episodes before `done`, and the event files
    /// of earlier processes are cut back to steps before `done`.
    pub fn open(
        config: &TrainConfig,
        dir: &Path,
        agents: &[String],
        adversary: &[bool],
        done: usize,
    ) -> anyhow::Result<Monitor> {
        let events = match config.tensorboard {
            true => Some(Events {
                log: EventLog::open(dir, done)?,
                every: config.diagnostics_every,
                since: Instant::now(),
                since_episodes: done,
                since_rounds: 0,
            }),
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
            evaluation,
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
        let names = &self.names;
        if let Some(events) = &mut self.events {
            let diagnostics = finished.is_multiple_of(events.every);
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

    /// Syncs both logs (at a checkpoint, which counts what they hold).
    pub fn sync(&mut self) -> anyhow::Result<()> {
        if let Some(events) = &mut self.events {
            events.log.sync()?;
        }
        if let Some(eval) = &mut self.evaluation {
            eval.log.sync()?;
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

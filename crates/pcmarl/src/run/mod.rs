//! A training run on disk. A run directory holds the resolved `config.toml`, the per-episode
//! `episodes.csv`, `checkpoint.safetensors` and, once finished, `summary.json`; with the
//! monitoring keys also `tb/` (TensorBoard event files) and `evaluations.csv` ([`monitor`]).
//!
//! What is guaranteed:
//! - **One writer.** A process that trains a run holds its lock ([`lock`]); a second writer is
//!   refused at once, naming the holder.
//! - **Nothing half-written is taken for whole.** Files are replaced atomically; a checkpoint
//!   carries a digest of its tensors and metadata that every load verifies; temporaries left by
//!   a killed write are removed when the run is next opened.
//! - **Exact resume.** A run killed at any moment and resumed ends with the same CSV and
//!   checkpoint, byte for byte, as an uninterrupted one (and the same evaluations.csv; its
//!   TensorBoard events hold each step once).
//! - **Signals.** SIGINT or SIGTERM finish the current episode, write a checkpoint and end with
//!   [`Outcome::Interrupted`] (the program then exits with 128 + the signal number); a second
//!   signal exits at once.

pub mod csv_log;
pub mod files;
pub mod lock;
pub mod monitor;
pub mod summary;
pub mod tensorboard;
pub mod values;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::bail;
use learners::{EpisodeReport, MultiAgentEnv, Settings, Trainer};

use crate::checkpoint::{self, ExternalEnv, Meta};
use crate::config::{EnvShape, TrainConfig};
use crate::signals;
use crate::tracked_env::{RunEnv, SavedEnv, TrackedEnv};
pub use summary::{Summary, Timing};

/// Name of the resolved config file in a run directory.
pub const CONFIG_FILE: &str = "config.toml";
/// Name of the per-episode log.
pub const EPISODES_FILE: &str = "episodes.csv";
/// Name of the end-of-run summary.
pub const SUMMARY_FILE: &str = "summary.json";
/// Name of the log of periodic evaluations (`eval_every`; `pcmarl eval` writes `eval.csv`).
pub const EVALUATIONS_FILE: &str = "evaluations.csv";

/// How a call that trains a run ended.
#[derive(Clone, Debug)]
pub enum Outcome {
    /// Trained to the last episode now.
    Finished(Summary),
    /// Nothing was left to train; the summary is the run's (rewritten from `episodes.csv` when
    /// it was missing).
    AlreadyFinished(Summary),
    /// Stopped by a signal (or by the caller's per-episode hook) after a checkpoint at
    /// `episodes` episodes.
    Interrupted {
        /// The signal number (SIGINT 2, SIGTERM 15; 0 when the hook asked to stop).
        signal: i32,
        /// Episodes in the checkpoint.
        episodes: usize,
    },
}

impl Outcome {
    /// The summary, unless interrupted.
    pub fn summary(&self) -> Option<&Summary> {
        match self {
            Outcome::Finished(s) | Outcome::AlreadyFinished(s) => Some(s),
            Outcome::Interrupted { .. } => None,
        }
    }
}

/// Starts a new run in `dir` (created if needed). Refused if `dir` already holds a run, or is a
/// directory with other files in it (a run directory is pcmarl's alone). The config is validated
/// and the environment and learner are built before anything is written; a start that fails
/// leaves nothing behind (a directory it created is removed). The run records (and
/// checkpoints) the [resolved](TrainConfig::resolved) config, so that a resumed run carries the
/// same one.
pub fn start(config: &TrainConfig, dir: &Path, options: RunOptions) -> anyhow::Result<Outcome> {
    start_with_hook(config, dir, options, &mut |_, _| Ok(true))
}

/// [`start`] with `hook` after every episode.
pub fn start_with_hook(
    config: &TrainConfig,
    dir: &Path,
    options: RunOptions,
    hook: EpisodeHook<'_>,
) -> anyhow::Result<Outcome> {
    let config = &config.resolved();
    let (_, settings) = config.validate()?;
    let (prepared, lock) = open_fresh(config, dir, || {
        Prepared::particle(config, &settings, None, options)
    })?;
    execute(config, dir, prepared, lock, options.show_progress, hook)
}

/// An environment of the user's own, as the Python bindings hand it to a run: the
/// environment, its agents' names and sizes, and its spaces as JSON (kept in the checkpoint).
pub struct External {
    /// The environment.
    pub env: Box<dyn RunEnv + Send>,
    /// Its agents' names and sizes (the teams are set by the config's `adversary_prefix`).
    pub names: Vec<String>,
    /// Observation sizes.
    pub obs_dims: Vec<usize>,
    /// Action sizes.
    pub action_dims: Vec<usize>,
    /// The spaces, as JSON ([`ExternalEnv::spaces`]).
    pub spaces: String,
}

/// Called after every episode with its report and the learner (whose
/// [`learners::Learner::diagnostics`] are those of each agent's last update when the run's
/// diagnostics are on); `Ok(false)` asks the run to stop (it checkpoints first, like a signal),
/// an error ends it at once (the last checkpoint is kept).
pub type EpisodeHook<'a> =
    &'a mut dyn FnMut(&EpisodeReport, &learners::Learner<f32>) -> anyhow::Result<bool>;

impl External {
    fn shape(&self, config: &TrainConfig) -> EnvShape {
        EnvShape {
            adversary: config.adversary_of(&self.names),
            names: self.names.clone(),
            obs_dims: self.obs_dims.clone(),
            action_dims: self.action_dims.clone(),
        }
    }
}

/// [`start`] for a run on an own environment (`config.environment` set): the same run
/// directory and guarantees, with `hook` after every episode.
pub fn start_external(
    config: &TrainConfig,
    env: External,
    dir: &Path,
    options: RunOptions,
    hook: EpisodeHook<'_>,
) -> anyhow::Result<Outcome> {
    let config = &config.resolved();
    let settings = config.validate_external(&env.shape(config))?;
    let (prepared, lock) = open_fresh(config, dir, || {
        let mut prepared = Prepared::external(config, &settings, env, None, options)?;
        // One reset before anything is written, so that an environment whose observations
        // are missing, of the wrong size or not finite fails the start and leaves nothing
        // behind; training's first reset draws the same world again from the same seed.
        prepared.probe(config.seed)?;
        Ok(prepared)
    })?;
    execute(config, dir, prepared, lock, options.show_progress, hook)
}

/// [`resume`] for a run on an own environment: `env` must have the agents and sizes the run
/// was started with.
pub fn resume_external(
    dir: &Path,
    env: External,
    options: RunOptions,
    hook: EpisodeHook<'_>,
) -> anyhow::Result<Outcome> {
    let (config, lock, ckpt) = open_for_resume(dir)?;
    if config.environment.is_none() {
        bail!(
            "{} is a run on a particle environment ({}); continue it with `pcmarl train --resume {}`",
            dir.display(),
            config.scenario,
            dir.display()
        );
    }
    let settings = config
        .validate_external(&env.shape(&config))
        .map_err(|e| anyhow::anyhow!("in {}: {e}", dir.join(CONFIG_FILE).display()))?;
    let done = ckpt.as_ref().map_or(0, |c| c.meta.episodes_done);
    if done >= config.episodes {
        return finished_already(&config, dir, ckpt.as_ref());
    }
    let prepared = Prepared::external(&config, &settings, env, ckpt, options)?;
    execute(&config, dir, prepared, lock, options.show_progress, hook)
}

/// Creates and locks the new run directory `dir`, builds the run with `build`, then records the
/// lock's holder and the config. A start that fails leaves nothing behind: a directory it
/// created is removed, and an existing (empty) one keeps no holder record.
fn open_fresh(
    config: &TrainConfig,
    dir: &Path,
    build: impl FnOnce() -> anyhow::Result<Prepared>,
) -> anyhow::Result<(Prepared, lock::RunLock)> {
    let created = !dir.exists();
    std::fs::create_dir_all(dir)
        .map_err(|e| anyhow::anyhow!("cannot create run directory {}: {e}", dir.display()))?;
    let lock = match lock::RunLock::acquire(dir) {
        Ok(l) => l,
        Err(e) => {
            if created {
                let _ = std::fs::remove_dir(dir);
            }
            return Err(e);
        }
    };
    let prepared = (|| {
        refuse_unless_fresh(dir)?;
        files::remove_stale_temporaries(dir)?;
        let prepared = build()?;
        lock.record()?;
        files::write_atomic(&dir.join(CONFIG_FILE), config.to_toml().as_bytes())?;
        Ok(prepared)
    })();
    match prepared {
        Ok(p) => Ok((p, lock)),
        Err(e) => {
            if created {
                let _ = std::fs::remove_dir_all(dir);
            } else {
                let _ = std::fs::remove_file(lock.path());
            }
            drop(lock);
            Err(e)
        }
    }
}

/// Refuses to start a run in `dir` unless it is empty (a holder record or pcmarl's own
/// temporaries left by an earlier failed start aside).
fn refuse_unless_fresh(dir: &Path) -> anyhow::Result<()> {
    if dir.join(EPISODES_FILE).exists()
        || dir.join(checkpoint::FILE).exists()
        || dir.join(CONFIG_FILE).exists() && TrainConfig::load(&dir.join(CONFIG_FILE)).is_ok()
    {
        bail!(
            "{} already holds a run; continue it with `pcmarl train --resume {}` or choose another --out",
            dir.display(),
            dir.display()
        );
    }
    let entries = std::fs::read_dir(dir)
        .map_err(|e| anyhow::anyhow!("cannot read {}: {e}", dir.display()))?;
    let mut others: Vec<String> = entries
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n != lock::LOCK_FILE && !files::is_own_temporary(n))
        .collect();
    if !others.is_empty() {
        others.sort();
        let shown = others.len().min(5);
        bail!(
            "{} is not empty and is not a pcmarl run directory (it holds {}{}); a run directory holds nothing but the run, so give --out a new or empty directory",
            dir.display(),
            others[..shown].join(", "),
            if others.len() > shown { ", …" } else { "" }
        );
    }
    Ok(())
}

/// Cores this process may use (its CPU affinity and cgroup quota, as Slurm sets them).
pub fn available_cores() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}

/// How a run is carried out, which never changes its results: a progress bar or not, and the
/// threads of its update rounds (bit-identical results for any count, so a run may resume on
/// another).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct RunOptions {
    /// A progress bar on standard error.
    pub show_progress: bool,
    /// Threads of the update rounds, 0 for every core the process may use; `None`: the
    /// config's legacy `threads` ([`TrainConfig::legacy_threads`]), or every core.
    pub threads: Option<usize>,
}

impl RunOptions {
    /// The thread count of a run of `config` with these options.
    pub fn threads_for(&self, config: &TrainConfig) -> usize {
        match self.threads.or(config.legacy_threads) {
            None | Some(0) => available_cores(),
            Some(n) => n,
        }
    }
}

/// Continues the run in `dir` from its last checkpoint. A run with no checkpoint yet (killed
/// before its first one) starts again from episode 0, which is exact: nothing was continued.
/// A finished run is left as it is.
pub fn resume(dir: &Path, options: RunOptions) -> anyhow::Result<Outcome> {
    resume_with_hook(dir, options, &mut |_, _| Ok(true))
}

/// [`resume`] with `hook` after every episode.
pub fn resume_with_hook(
    dir: &Path,
    options: RunOptions,
    hook: EpisodeHook<'_>,
) -> anyhow::Result<Outcome> {
    let (config, lock, ckpt) = open_for_resume(dir)?;
    let (_, settings) = config
        .validate()
        .map_err(|e| anyhow::anyhow!("in {}: {e}", dir.join(CONFIG_FILE).display()))?;
    let done = ckpt.as_ref().map_or(0, |c| c.meta.episodes_done);
    if done >= config.episodes {
        return finished_already(&config, dir, ckpt.as_ref());
    }
    let prepared = Prepared::particle(&config, &settings, ckpt, options)?;
    execute(&config, dir, prepared, lock, options.show_progress, hook)
}

/// The run in `dir`, locked, with its config and its checkpoint (checked against the config),
/// if it has one.
fn open_for_resume(
    dir: &Path,
) -> anyhow::Result<(TrainConfig, lock::RunLock, Option<checkpoint::Checkpoint>)> {
    let config_path = dir.join(CONFIG_FILE);
    if !config_path.is_file() {
        bail!(
            "{} is not a run directory (it has no {CONFIG_FILE}); start a run with `pcmarl train --out {}`",
            dir.display(),
            dir.display()
        );
    }
    let lock = lock::RunLock::acquire(dir)?;
    let config = TrainConfig::load(&config_path).map_err(|e| {
        anyhow::anyhow!(
            "{e:#}; {} does not look like a pcmarl run directory",
            dir.display()
        )
    })?;
    lock.record()?;
    files::remove_stale_temporaries(dir)?;
    let ckpt = match checkpoint::find(dir)? {
        Some(path) => {
            let c = checkpoint::load(&path)?;
            if !c.meta.config.same_run(&config) {
                bail!(
                    "checkpoint {} was written with a different config than {}: {}",
                    path.display(),
                    config_path.display(),
                    c.meta
                        .config
                        .differences(&config, "the checkpoint", "here")
                        .join("; ")
                );
            }
            c.meta.check_consistent(&config, &path)?;
            Some(c)
        }
        None => {
            let rows = csv_log::complete_rows(&dir.join(EPISODES_FILE))?.unwrap_or(0);
            if rows > 0 {
                eprintln!(
                    "note: {} has {rows} logged episodes but no checkpoint yet; training it again from episode 0 (training is deterministic, so the log is rebuilt as it was)",
                    dir.display()
                );
            }
            None
        }
    };
    Ok((config, lock, ckpt))
}

/// The outcome for a run whose checkpoint holds every episode: its summary, rewritten from
/// `episodes.csv` when a kill came between the last checkpoint and the summary (with the
/// timing unknown, `null`: the invocation that trained it is gone).
fn finished_already(
    config: &TrainConfig,
    dir: &Path,
    ckpt: Option<&checkpoint::Checkpoint>,
) -> anyhow::Result<Outcome> {
    let meta = &ckpt.expect("a finished run has a checkpoint").meta;
    let csv_path = dir.join(EPISODES_FILE);
    let rows = csv_log::complete_rows(&csv_path)?.unwrap_or(0);
    if rows != meta.episodes_done {
        bail!(
            "{} has {rows} complete rows but the checkpoint has {} episodes: the log does not belong to this checkpoint. Restore the run's own episodes.csv, or delete the directory to train it again",
            csv_path.display(),
            meta.episodes_done
        );
    }
    let path = dir.join(SUMMARY_FILE);
    if path.exists() {
        return Ok(Outcome::AlreadyFinished(summary::read(&path)?));
    }
    let header = csv_log::header_with(&meta.agents, &meta.adversary, &log_columns(config));
    let means = summary::final_means_with(&csv_path, &header, &meta.agents, &meta.adversary)?;
    let s = make_summary(
        config,
        &means,
        meta.global_step,
        meta.critic_updates.first().copied().unwrap_or(0),
        None,
    );
    files::write_atomic(&path, serde_json::to_string_pretty(&s)?.as_bytes())?;
    Ok(Outcome::AlreadyFinished(s))
}

/// The columns of episodes.csv after the returns: the particle environments' task
/// indicators, or an own environment's episode length (its episodes may end early).
pub fn log_columns(config: &TrainConfig) -> Vec<String> {
    match config.environment {
        None => csv_log::INDICATORS.map(String::from).to_vec(),
        Some(_) => vec!["steps".to_string()],
    }
}

/// The environment and learner of a run, built (and restored) before anything is written.
struct Prepared {
    trainer: Trainer<Box<dyn RunEnv>>,
    names: Vec<String>,
    adversary: Vec<bool>,
    obs_dims: Vec<usize>,
    action_dims: Vec<usize>,
    done: usize,
    /// An own environment's spaces (JSON), for its checkpoints.
    spaces: Option<String>,
}

impl Prepared {
    /// A run on the particle environment `config` describes.
    fn particle(
        config: &TrainConfig,
        settings: &Settings,
        ckpt: Option<checkpoint::Checkpoint>,
        options: RunOptions,
    ) -> anyhow::Result<Prepared> {
        let env = mpe::Env::new(config.env_config()?)?;
        let shape = EnvShape::of(&env);
        Prepared::new(
            config,
            settings,
            Box::new(TrackedEnv::new(env)),
            shape,
            None,
            ckpt,
            options,
        )
    }

    /// A run on an own environment.
    fn external(
        config: &TrainConfig,
        settings: &Settings,
        env: External,
        ckpt: Option<checkpoint::Checkpoint>,
        options: RunOptions,
    ) -> anyhow::Result<Prepared> {
        let shape = env.shape(config);
        Prepared::new(
            config,
            settings,
            env.env,
            shape,
            Some(env.spaces),
            ckpt,
            options,
        )
    }

    fn new(
        config: &TrainConfig,
        settings: &Settings,
        mut env: Box<dyn RunEnv>,
        shape: EnvShape,
        spaces: Option<String>,
        ckpt: Option<checkpoint::Checkpoint>,
        options: RunOptions,
    ) -> anyhow::Result<Prepared> {
        let EnvShape {
            names,
            adversary,
            obs_dims,
            action_dims,
        } = shape;
        let done = ckpt.as_ref().map_or(0, |c| c.meta.episodes_done);
        if let Some(c) = &ckpt {
            if c.meta.obs_dims != obs_dims
                || c.meta.action_dims != action_dims
                || c.meta.agents != names
            {
                bail!(
                    "checkpoint does not fit: it has agents {:?} with observation sizes {:?} and action sizes {:?}; this environment has {:?}, {:?}, {:?}",
                    c.meta.agents, c.meta.obs_dims, c.meta.action_dims, names, obs_dims, action_dims
                );
            }
            match (&c.meta.env, &c.meta.external) {
                (Some(particle), None) => {
                    env.restore(&SavedEnv::Particle(Box::new(particle.clone())))?
                }
                (None, Some(external)) => {
                    if spaces.as_ref() != Some(&external.spaces) {
                        bail!(
                            "checkpoint does not fit: its environment's spaces were {}; this environment's are {}",
                            external.spaces,
                            spaces.as_deref().unwrap_or("those of a particle environment")
                        );
                    }
                    env.restore(&SavedEnv::External(external.state.clone()))?
                }
                _ => bail!("checkpoint does not say which environment it was trained on"),
            }
        }
        let env_seed = ckpt.is_none().then_some(config.seed);
        let mut trainer = Trainer::new(env, settings, env_seed)?;
        trainer
            .learner_mut()
            .set_threads(options.threads_for(config))
            .map_err(|e| anyhow::anyhow!("`threads`: {e}"))?;
        if let Some(c) = &ckpt {
            c.restore_learner(trainer.learner_mut())?;
            c.restore_replay(trainer.replay_mut())?;
            trainer.set_progress(c.meta.global_step, c.meta.episodes_done);
        }
        Ok(Prepared {
            trainer,
            names,
            adversary,
            obs_dims,
            action_dims,
            done,
            spaces,
        })
    }

    /// Resets the environment once with `seed`, checking what it returns.
    fn probe(&mut self, seed: u64) -> anyhow::Result<()> {
        let mut obs = vec![0.0; self.obs_dims.iter().sum()];
        self.trainer
            .env_mut()
            .reset(Some(seed), &mut obs)
            .map_err(|e| anyhow::anyhow!("the environment's first reset failed: {e}"))
    }

    fn meta(&self, config: &TrainConfig, episodes_done: usize) -> anyhow::Result<Meta> {
        let state = self.trainer.learner().state();
        let replay = self.trainer.replay();
        let (env, external) = match self.trainer.env().save()? {
            SavedEnv::Particle(s) => (Some(*s), None),
            SavedEnv::External(state) => (
                None,
                Some(ExternalEnv {
                    state,
                    spaces: self.spaces.clone().unwrap_or_default(),
                }),
            ),
        };
        Ok(Meta {
            format: checkpoint::FORMAT.into(),
            version: env!("CARGO_PKG_VERSION").into(),
            // `threads` and the monitoring keys do not change results: left out, so that
            // checkpoints of the same run on different thread counts, with or without
            // TensorBoard and evaluations, are the same bytes.
            config: config.results_only(),
            agents: self.names.clone(),
            adversary: self.adversary.clone(),
            obs_dims: self.obs_dims.clone(),
            action_dims: self.action_dims.clone(),
            episodes_done,
            global_step: self.trainer.global_step(),
            learner_rng: state.rng,
            critic_updates: state.critic_updates,
            adam_steps: state.adam_steps,
            env,
            external,
            replay_len: replay.len(),
            replay_pos: replay.position(),
            replay_capacity: replay.capacity(),
        })
    }

    /// The state to checkpoint, after checking that every parameter is finite: `spare` (the
    /// last checkpoint's snapshot) refreshed, or a new one.
    fn snapshot(
        &self,
        config: &TrainConfig,
        dir: &Path,
        episodes_done: usize,
        spare: Option<checkpoint::Snapshot>,
    ) -> anyhow::Result<checkpoint::Snapshot> {
        let learner = self.trainer.learner();
        let mut finite = true;
        learner.visit_tensors(|_, t| finite &= t.iter().all(|x| x.is_finite()));
        if !finite {
            bail!(
                "training diverged before episode {episodes_done}: a network parameter is not finite; the last good checkpoint in {} is kept",
                dir.display()
            );
        }
        let meta = self.meta(config, episodes_done)?;
        Ok(match spare {
            Some(mut s) => {
                s.refresh(&meta, learner, self.trainer.replay());
                s
            }
            None => checkpoint::Snapshot::of(&meta, learner, self.trainer.replay()),
        })
    }
}

/// The checkpoint being written on a thread of its own while training goes on (a 60,000-episode
/// run writes six of up to 0.5 GB, each fsynced). At most one is in flight: the next checkpoint,
/// the end of the run and every early return wait for it first, so its error surfaces and the
/// run directory is never left to another process while a write is under way. A written
/// snapshot comes back as `spare`, for the next checkpoint to refresh in place: copying only
/// what changed into memory already mapped costs the training thread a fraction of a fresh
/// copy (the replay buffer's copy is kept between checkpoints, which the memory estimate
/// counts).
struct Writer {
    in_flight: Option<std::thread::JoinHandle<anyhow::Result<checkpoint::Snapshot>>>,
    spare: Option<checkpoint::Snapshot>,
}

impl Writer {
    fn new() -> Writer {
        Writer {
            in_flight: None,
            spare: None,
        }
    }

    /// Waits for the checkpoint in flight, if any; its error, if it failed.
    fn wait(&mut self) -> anyhow::Result<()> {
        if let Some(h) = self.in_flight.take() {
            let written = h
                .join()
                .map_err(|_| anyhow::anyhow!("the checkpoint writer panicked"))??;
            self.spare = Some(written);
        }
        Ok(())
    }

    /// The error of the checkpoint in flight if it has failed already (so that a full disk
    /// stops the run at once, not one checkpoint later).
    fn poll(&mut self) -> anyhow::Result<()> {
        if self.in_flight.as_ref().is_some_and(|h| h.is_finished()) {
            self.wait()?;
        }
        Ok(())
    }

    /// Waits for the checkpoint in flight, then hands over the snapshot it wrote (if any),
    /// for [`Prepared::snapshot`] to refresh.
    fn take_spare(&mut self) -> anyhow::Result<Option<checkpoint::Snapshot>> {
        self.wait()?;
        Ok(self.spare.take())
    }

    /// Writes `snapshot` into `dir`: on a thread of its own, or here when `now`.
    fn write(
        &mut self,
        snapshot: checkpoint::Snapshot,
        dir: &Path,
        now: bool,
    ) -> anyhow::Result<()> {
        self.wait()?;
        if now {
            snapshot.save(dir)?;
            self.spare = Some(snapshot);
            return Ok(());
        }
        let dir = dir.to_path_buf();
        let spawned = std::thread::Builder::new()
            .name("checkpoint".into())
            .spawn(move || {
                yield_to_training();
                snapshot.save(&dir).map(|_| snapshot)
            });
        self.in_flight =
            Some(spawned.map_err(|e| anyhow::anyhow!("cannot start the checkpoint writer: {e}"))?);
        Ok(())
    }
}

/// Lowers the calling thread's scheduling priority to the lowest (nice 19), so that the
/// checkpoint writer takes the cores only when the training threads leave them idle (it
/// mostly waits on the disk).
fn yield_to_training() {
    #[cfg(target_os = "linux")]
    // SAFETY: plain system calls on the calling thread; a failure only leaves its priority.
    unsafe {
        let tid = libc::gettid();
        libc::setpriority(libc::PRIO_PROCESS, tid as libc::id_t, 19);
    }
}

impl Drop for Writer {
    fn drop(&mut self) {
        if let Err(e) = self.wait() {
            eprintln!("error: {e:#}");
        }
    }
}

/// The summary of a run; `timed`: this invocation's timing and the episodes it trained, when
/// it trained them (`None` for a summary rebuilt from the files).
fn make_summary(
    config: &TrainConfig,
    means: &summary::FinalMeans,
    env_steps: u64,
    update_rounds: u64,
    timed: Option<(Timing, usize)>,
) -> Summary {
    Summary {
        scenario: config
            .environment
            .clone()
            .unwrap_or_else(|| config.scenario.to_string()),
        flavour: config.flavour.to_string(),
        label: config.resolved_label(),
        episodes: means.episodes,
        env_steps,
        update_rounds,
        episodes_per_sec: timed
            .as_ref()
            .map(|(timing, ran)| *ran as f64 / timing.wall_s.max(1e-9)),
        timing: timed.map(|(timing, _)| timing),
        final_window: means.window,
        final_return_all: means.all,
        final_return_per_agent: means.per_agent.clone(),
        final_return_per_team: means.per_team.clone(),
    }
}

fn execute(
    config: &TrainConfig,
    dir: &Path,
    mut run: Prepared,
    lock: lock::RunLock,
    show_progress: bool,
    hook: EpisodeHook<'_>,
) -> anyhow::Result<Outcome> {
    let _training = signals::Training::begin();
    let wall = Instant::now();
    let header = csv_log::header_with(&run.names, &run.adversary, &log_columns(config));
    let csv_path = dir.join(EPISODES_FILE);
    let mut csv = csv_log::CsvLog::open(&csv_path, &header, run.done)?;
    let learner = run.trainer.learner_mut();
    let mut monitor =
        monitor::Monitor::open(config, dir, &run.names, &run.adversary, run.done, learner)?;
    if show_progress && config.tensorboard {
        let logdir = dir.join(tensorboard::DIR);
        eprintln!("watch it with: tensorboard --logdir {}", logdir.display());
    }

    let bar = progress_bar(config.episodes as u64, run.done as u64, show_progress);
    let mut recent: std::collections::VecDeque<f64> = Default::default();
    let mut learner_time = Duration::ZERO;
    let mut logging = Duration::ZERO;
    let mut writer = Writer::new();
    let started_env_time = run.trainer.env().env_time();
    for ep in run.done..config.episodes {
        let t = Instant::now();
        let report = run.trainer.run_episode()?;
        learner_time += t.elapsed();
        let losses = run.trainer.learner().last_losses();
        if let Some((i, l)) = losses
            .iter()
            .enumerate()
            .find(|(_, l)| !l.critic.is_finite() || l.actor.is_some_and(|a| !a.is_finite()))
        {
            bail!(
                "training diverged at episode {}: {} (agent {i}) has a non-finite loss (critic {}, actor {}); the last good checkpoint in {} is kept. Try a smaller `lr` or `batch`, or check the scenario arguments",
                ep + 1,
                run.names[i],
                l.critic,
                l.actor.map_or("not updated".to_string(), |a| a.to_string()),
                dir.display()
            );
        }
        let t = Instant::now();
        let values = csv_log::RowValues {
            total: report.total_return,
            agents: report.agent_returns.clone(),
            indicators: run.trainer.env().indicator_values(report.steps),
        };
        csv.append(&csv_log::row(ep, &values, &run.adversary))?;
        monitor.after_episode(ep, &values, &mut run.trainer)?;
        recent.push_back(report.total_return);
        if recent.len() > summary::FINAL_WINDOW {
            recent.pop_front();
        }
        let finished = ep + 1;
        writer.poll()?;
        let go_on = hook(&report, run.trainer.learner())?;
        let stop = signals::requested().or((!go_on).then_some(0));
        if finished % config.checkpoint_every == 0 || finished == config.episodes || stop.is_some()
        {
            csv.sync()?;
            monitor.sync(run.trainer.learner())?;
            lock.verify()?;
            // The last one (end of the run, or a signal) is written before returning.
            let last = finished == config.episodes || stop.is_some();
            let spare = writer.take_spare()?;
            writer.write(run.snapshot(config, dir, finished, spare)?, dir, last)?;
        }
        if let Some(signal) = stop {
            bar.abandon();
            return Ok(Outcome::Interrupted {
                signal,
                episodes: finished,
            });
        }
        let mean = recent.iter().sum::<f64>() / recent.len() as f64;
        bar.set_message(format!("mean return (last {}): {mean:.1}", recent.len()));
        bar.inc(1);
        logging += t.elapsed();
    }
    bar.finish_and_clear();
    drop(csv);
    writer.wait()?;

    let env_s = (run.trainer.env().env_time() - started_env_time).as_secs_f64();
    let (update_time, rounds_timed) = run.trainer.update_time();
    let [round_ms_median, round_ms_p95] =
        summary::round_quantiles_ms(run.trainer.round_micros(), [0.5, 0.95]);
    let timing = Timing {
        wall_s: wall.elapsed().as_secs_f64(),
        env_s,
        learner_s: learner_time.as_secs_f64() - env_s,
        logging_s: logging.as_secs_f64(),
        update_s: update_time.as_secs_f64(),
        round_ms: 1e3 * update_time.as_secs_f64() / rounds_timed.max(1) as f64,
        round_ms_median,
        round_ms_p95,
    };
    let means = summary::final_means_with(&csv_path, &header, &run.names, &run.adversary)?;
    let update_rounds = run
        .trainer
        .learner()
        .state()
        .critic_updates
        .first()
        .copied()
        .unwrap_or(0);
    let s = make_summary(
        config,
        &means,
        run.trainer.global_step(),
        update_rounds,
        Some((timing, config.episodes - run.done)),
    );
    files::write_atomic(
        &dir.join(SUMMARY_FILE),
        serde_json::to_string_pretty(&s)?.as_bytes(),
    )?;
    Ok(Outcome::Finished(s))
}

fn progress_bar(total: u64, done: u64, show: bool) -> indicatif::ProgressBar {
    if !show {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(total);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:30} {pos}/{len} episodes  {per_sec}  ETA {eta}  {msg}",
        )
        .expect("valid template"),
    );
    bar.set_position(done);
    bar
}

/// The default output directory of a run.
pub fn default_dir(config: &TrainConfig) -> PathBuf {
    let label: String = config
        .resolved_label()
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect();
    PathBuf::from("runs").join(format!("{}-{}-seed{}", config.scenario, label, config.seed))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A snapshot refreshed from the last checkpoint's, while the replay buffer grows, wraps
    /// and is overwritten more than once, writes the same bytes as a fresh one.
    #[test]
    fn refreshed_snapshots_write_the_bytes_of_fresh_ones() {
        let root = std::env::temp_dir().join(format!("pcmarl-snapshot-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let (config, mut run) = small_run(0);
        let mut spare = None;
        let mut episodes = 0;
        for (k, more) in [3, 10, 14, 30, 1].into_iter().enumerate() {
            for _ in 0..more {
                run.trainer.run_episode().unwrap();
            }
            episodes += more;
            let (a, b) = (
                root.join(format!("refreshed{k}")),
                root.join(format!("fresh{k}")),
            );
            for d in [&a, &b] {
                std::fs::create_dir_all(d).unwrap();
            }
            let refreshed = run.snapshot(&config, &a, episodes, spare.take()).unwrap();
            refreshed.save(&a).unwrap();
            run.snapshot(&config, &b, episodes, None)
                .unwrap()
                .save(&b)
                .unwrap();
            let read = |d: &Path| std::fs::read(d.join(checkpoint::FILE)).unwrap();
            assert!(
                read(&a) == read(&b),
                "checkpoint {k} after {episodes} episodes"
            );
            spare = Some(refreshed);
        }
        assert_eq!(run.trainer.replay().len(), 600);
        std::fs::remove_dir_all(&root).unwrap();
    }

    /// A run of `episodes` small episodes trained in memory, with its config and metadata.
    fn small_run(episodes: usize) -> (TrainConfig, Prepared) {
        let config = TrainConfig {
            batch: 8,
            buffer: 600,
            episodes: 60,
            ..TrainConfig::default()
        }
        .resolved();
        let (_, settings) = config.validate().unwrap();
        let one_thread = RunOptions {
            show_progress: false,
            threads: Some(1),
        };
        let mut run = Prepared::particle(&config, &settings, None, one_thread).unwrap();
        for _ in 0..episodes {
            run.trainer.run_episode().unwrap();
        }
        (config, run)
    }

    /// Writes a run directory whose checkpoint carries `meta` (sealed with a valid digest, as
    /// a forger who recomputed it would), beside the run's own config.toml and log.
    fn forged_run(
        root: &Path,
        name: &str,
        config: &TrainConfig,
        run: &Prepared,
        meta: &Meta,
    ) -> PathBuf {
        let dir = root.join(name);
        std::fs::create_dir_all(&dir).unwrap();
        checkpoint::Snapshot::of(meta, run.trainer.learner(), run.trainer.replay())
            .save(&dir)
            .unwrap();
        std::fs::write(dir.join(CONFIG_FILE), config.to_toml()).unwrap();
        let header = csv_log::header(&run.names, &run.adversary);
        let mut log = header + "\n";
        for ep in 0..meta.episodes_done.min(100) {
            let values = csv_log::RowValues::of_episode(0.0, &[0.0; 3], &Default::default());
            log.push_str(&csv_log::row(ep, &values, &run.adversary));
        }
        std::fs::write(dir.join(EPISODES_FILE), log).unwrap();
        dir
    }

    /// Defect 12 of the second probe: metadata under a recomputed digest was used as is.
    #[test]
    fn forged_counters_in_a_sealed_checkpoint_are_refused() {
        let root = std::env::temp_dir().join(format!("pcmarl-forged-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let (config, run) = small_run(4);
        let honest = run.meta(&config, 4).unwrap();
        let dir = forged_run(&root, "honest", &config, &run, &honest);
        honest
            .check_consistent(&config, &dir.join(checkpoint::FILE))
            .unwrap();
        type Forgery = (&'static str, fn(&mut Meta));
        let forgeries: [Forgery; 5] = [
            ("episodes back", |m| m.episodes_done = 2),
            ("episodes beyond", |m| {
                m.episodes_done = 1_000_000_000_000_000_000
            }),
            ("steps", |m| m.global_step = u64::MAX),
            ("replay", |m| m.replay_pos += 1),
            ("generator", |m| m.learner_rng = [0; 4]),
        ];
        for (what, forge) in forgeries {
            let mut meta = honest.clone();
            forge(&mut meta);
            let dir = forged_run(&root, what, &config, &run, &meta);
            let e = resume(&dir, RunOptions::default())
                .err()
                .unwrap_or_else(|| panic!("{what}: resumed"));
            let e = format!("{e:#}");
            assert!(e.contains("is not a usable checkpoint"), "{what}: {e}");
        }
        std::fs::remove_dir_all(&root).unwrap();
    }

    /// Defect 17: `eval` and `render` built whatever network sizes a sealed checkpoint named.
    #[test]
    fn a_sealed_checkpoint_naming_huge_networks_is_refused_before_allocating() {
        let root = std::env::temp_dir().join(format!("pcmarl-huge-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let (config, run) = small_run(1);
        let mut meta = run.meta(&config, 1).unwrap();
        meta.config.hidden = vec![100_000, 100_000];
        let dir = forged_run(&root, "huge", &config, &run, &meta);
        let e = crate::evaluate::load_policy(&dir).err().expect("loaded");
        assert!(format!("{e:#}").contains("of memory"), "{e:#}");
        std::fs::remove_dir_all(&root).unwrap();
    }
}

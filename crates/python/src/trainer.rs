//! Training from Python (`pcmarl.Trainer`): the Rust learner and run directory on any
//! PettingZoo `ParallelEnv` with a fixed set of agents, or, for a `pcmarl.mpe` environment,
//! on the Rust environment itself with no Python per step.
//!
//! The Python package checks the environment's spaces and hands over one [`AgentSpec`] per
//! agent; [`train_external`] then runs `pcmarl::run` with the interpreter released, taking it
//! back only to step the environment ([`PyRunEnv`]) and after each episode (signals, the
//! callback). An exception raised by the environment or the callback ends the run and is
//! raised again as it was; the run keeps its last checkpoint.

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use learners::{ActionKind, Ending, EnvError, EpisodeReport, MultiAgentEnv};
use numpy::{PyArray1, PyArrayDyn, PyArrayMethods};
use pcmarl::config::TrainConfig;
use pcmarl::run::{self, External, Outcome};
use pcmarl::tracked_env::{RunEnv, SavedEnv};
use pyo3::exceptions::{PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};

/// How an agent's actor output becomes the action its environment takes.
#[derive(Clone, Debug)]
enum ActionOut {
    /// `Discrete(n, start)`: `start` + the index of the largest entry of the soft action.
    Index { start: i64 },
    /// A Box of soft actions (the particle environments' `continuous_actions`): the vector.
    Simplex,
    /// A Box `[low, high]`: the tanh actor's `a ∈ [−1, 1]` mapped to `low + (a + 1)/2·(high − low)`.
    Scaled { low: Vec<f32>, high: Vec<f32> },
}

/// One agent as the Python package describes it.
struct AgentSpec {
    name: Py<PyString>,
    obs_dim: usize,
    action_dim: usize,
    out: ActionOut,
}

/// An error raised by Python during the run, kept to be raised again as it was.
type Raised = Arc<Mutex<Option<PyErr>>>;

fn keep(raised: &Raised, e: PyErr) -> String {
    let message = e.to_string();
    *raised.lock().unwrap_or_else(|p| p.into_inner()) = Some(e);
    message
}

/// A PettingZoo `ParallelEnv` as the learner sees it.
struct PyRunEnv {
    env: Py<PyAny>,
    agents: Vec<AgentSpec>,
    /// The package's helpers `_random_state(env)` and `_set_random_state(env, state)`.
    helpers: Py<PyAny>,
    raised: Raised,
    time: Duration,
    buffer: Vec<f32>,
}

impl PyRunEnv {
    /// Writes the observations of the dict `obs` (every agent, each of its size, finite).
    fn read_obs(&mut self, obs: &Bound<'_, PyAny>, out: &mut [f32]) -> PyResult<()> {
        let obs = obs.cast::<PyDict>().map_err(|_| {
            PyTypeError::new_err(format!(
                "the environment returned observations of type {}, not a dict keyed by agent",
                obs.get_type()
                    .name()
                    .map(|n| n.to_string())
                    .unwrap_or_default()
            ))
        })?;
        let mut at = 0;
        for spec in &self.agents {
            let name = spec.name.bind(obs.py());
            let Some(o) = obs.get_item(name)? else {
                return Err(PyValueError::new_err(format!(
                    "the environment returned no observation for {name}: agents that leave mid-episode are not supported (the Trainer needs a fixed set of agents, every one acting at every step)"
                )));
            };
            self.buffer.clear();
            read_flat(&o, &mut self.buffer)?;
            if self.buffer.len() != spec.obs_dim {
                return Err(PyValueError::new_err(format!(
                    "the observation of {name} has {} values, but its observation space has {}",
                    self.buffer.len(),
                    spec.obs_dim
                )));
            }
            if let Some(k) = self.buffer.iter().position(|x| !x.is_finite()) {
                return Err(PyValueError::new_err(format!(
                    "the observation of {name} holds {} at index {k}: observations must be finite",
                    self.buffer[k]
                )));
            }
            out[at..at + spec.obs_dim].copy_from_slice(&self.buffer);
            at += spec.obs_dim;
        }
        Ok(())
    }

    fn actions<'py>(&self, py: Python<'py>, actions: &[f32]) -> PyResult<Bound<'py, PyDict>> {
        let dict = PyDict::new(py);
        let mut at = 0;
        for spec in &self.agents {
            let a = &actions[at..at + spec.action_dim];
            at += spec.action_dim;
            let name = spec.name.bind(py);
            match &spec.out {
                ActionOut::Index { start } => dict.set_item(name, start + argmax(a) as i64)?,
                ActionOut::Simplex => dict.set_item(name, PyArray1::from_slice(py, a))?,
                ActionOut::Scaled { low, high } => {
                    let v: Vec<f32> = a
                        .iter()
                        .zip(low.iter().zip(high))
                        .map(|(&a, (&l, &h))| l + 0.5 * (a + 1.0) * (h - l))
                        .collect();
                    dict.set_item(name, PyArray1::from_vec(py, v))?
                }
            }
        }
        Ok(dict)
    }

    fn step_py(
        &mut self,
        py: Python<'_>,
        actions: &[f32],
        obs: &mut [f32],
        rewards: &mut [f64],
    ) -> PyResult<Ending> {
        let dict = self.actions(py, actions)?;
        let out = self.env.bind(py).call_method1("step", (dict,))?;
        let out = out.cast::<PyTuple>().map_err(|_| {
            PyTypeError::new_err("the environment's step returned no tuple: a ParallelEnv returns (observations, rewards, terminations, truncations, infos)")
        })?;
        if out.len() != 5 {
            return Err(PyTypeError::new_err(format!(
                "the environment's step returned {} values: a ParallelEnv returns 5 (observations, rewards, terminations, truncations, infos)",
                out.len()
            )));
        }
        self.read_obs(&out.get_item(0)?, obs)?;
        let (r, te, tr) = (out.get_item(1)?, out.get_item(2)?, out.get_item(3)?);
        let flags = |d: &Bound<'_, PyAny>, what: &str| -> PyResult<Vec<bool>> {
            let d = d.cast::<PyDict>().map_err(|_| {
                PyTypeError::new_err(format!("the environment's {what} are not a dict"))
            })?;
            self.agents
                .iter()
                .map(|s| match d.get_item(s.name.bind(py))? {
                    Some(v) => v.is_truthy(),
                    None => Err(PyValueError::new_err(format!(
                        "the environment's {what} have no entry for {}",
                        s.name.bind(py)
                    ))),
                })
                .collect()
        };
        let r = r.cast::<PyDict>().map_err(|_| {
            PyTypeError::new_err("the environment's rewards are not a dict keyed by agent")
        })?;
        for (spec, slot) in self.agents.iter().zip(rewards.iter_mut()) {
            let name = spec.name.bind(py);
            let v = r.get_item(name)?.ok_or_else(|| {
                PyValueError::new_err(format!("the environment returned no reward for {name}"))
            })?;
            let v: f64 = v.extract().map_err(|_| {
                PyTypeError::new_err(format!("the reward of {name} is not a number"))
            })?;
            if !v.is_finite() {
                return Err(PyValueError::new_err(format!(
                    "the reward of {name} is {v}: rewards must be finite"
                )));
            }
            *slot = v;
        }
        let (te, tr) = (flags(&te, "terminations")?, flags(&tr, "truncations")?);
        let all_or_none = |f: &[bool], what: &str| -> PyResult<bool> {
            if f.iter().all(|&x| x) {
                Ok(true)
            } else if f.iter().any(|&x| x) {
                let ended: Vec<String> = self
                    .agents
                    .iter()
                    .zip(f)
                    .filter(|(_, &x)| x)
                    .map(|(s, _)| s.name.bind(py).to_string())
                    .collect();
                Err(PyValueError::new_err(format!(
                    "the environment reported {what} for {} only: agents that leave mid-episode are not supported (the episode must end for every agent at once)",
                    ended.join(", ")
                )))
            } else {
                Ok(false)
            }
        };
        let (terminated, truncated) = (
            all_or_none(&te, "terminations")?,
            all_or_none(&tr, "truncations")?,
        );
        Ok(if terminated {
            Ending::Terminated
        } else if truncated {
            Ending::Truncated
        } else {
            Ending::Running
        })
    }
}

/// The index of the largest entry (the first of equal ones). For a soft sample
/// `softmax(logits + g)` with Gumbel noise g this is a draw from `Categorical(softmax(logits))`
/// (the Gumbel-max trick); for the deterministic `softmax(logits)`, the mode.
fn argmax(a: &[f32]) -> usize {
    let mut best = 0;
    for (k, &x) in a.iter().enumerate() {
        if x > a[best] {
            best = k;
        }
    }
    best
}

/// Appends the values of a numpy array (any shape, any real dtype) or a number sequence,
/// flattened, as f32.
fn read_flat(obj: &Bound<'_, PyAny>, out: &mut Vec<f32>) -> PyResult<()> {
    if let Ok(a) = obj.cast::<PyArrayDyn<f32>>() {
        let a = a.readonly();
        match a.as_slice() {
            Ok(s) => out.extend_from_slice(s),
            Err(_) => out.extend(a.as_array().iter().copied()),
        }
        return Ok(());
    }
    if let Ok(a) = obj.cast::<PyArrayDyn<f64>>() {
        out.extend(a.readonly().as_array().iter().map(|&x| x as f32));
        return Ok(());
    }
    let np = obj.py().import("numpy")?;
    let converted = np
        .getattr("asarray")?
        .call1((obj, np.getattr("float32")?))
        .map_err(|_| {
            PyTypeError::new_err(format!(
                "an observation of type {} is not an array of numbers",
                obj.get_type()
                    .name()
                    .map(|n| n.to_string())
                    .unwrap_or_default()
            ))
        })?;
    let a = converted.cast::<PyArrayDyn<f32>>()?.readonly();
    out.extend(a.as_array().iter().copied());
    Ok(())
}

impl MultiAgentEnv for PyRunEnv {
    fn num_agents(&self) -> usize {
        self.agents.len()
    }

    fn obs_dim(&self, i: usize) -> usize {
        self.agents[i].obs_dim
    }

    fn action_dim(&self, i: usize) -> usize {
        self.agents[i].action_dim
    }

    fn action_kind(&self, i: usize) -> ActionKind {
        match self.agents[i].out {
            ActionOut::Index { .. } | ActionOut::Simplex => ActionKind::Simplex,
            ActionOut::Scaled { .. } => ActionKind::Box,
        }
    }

    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        let t = Instant::now();
        let r = Python::attach(|py| -> PyResult<()> {
            let kwargs = PyDict::new(py);
            kwargs.set_item("seed", seed)?;
            let out = self.env.bind(py).call_method("reset", (), Some(&kwargs))?;
            let out = out.cast::<PyTuple>().map_err(|_| {
                PyTypeError::new_err("the environment's reset returned no tuple: a ParallelEnv returns (observations, infos)")
            })?;
            self.read_obs(&out.get_item(0)?, obs)
        });
        self.time += t.elapsed();
        r.map_err(|e| EnvError(keep(&self.raised, e)))
    }

    fn step(
        &mut self,
        actions: &[f32],
        obs: &mut [f32],
        rewards: &mut [f64],
    ) -> Result<Ending, EnvError> {
        let t = Instant::now();
        let r = Python::attach(|py| self.step_py(py, actions, obs, rewards));
        self.time += t.elapsed();
        r.map_err(|e| EnvError(keep(&self.raised, e)))
    }
}

impl RunEnv for PyRunEnv {
    fn indicator_values(&self, steps: usize) -> Vec<f64> {
        vec![steps as f64]
    }

    fn env_time(&self) -> Duration {
        self.time
    }

    fn save(&self) -> anyhow::Result<SavedEnv> {
        let state = Python::attach(|py| -> PyResult<Option<String>> {
            self.helpers
                .bind(py)
                .call_method1("_random_state", (self.env.bind(py),))?
                .extract()
        });
        state
            .map(SavedEnv::External)
            .map_err(|e| anyhow::anyhow!(keep(&self.raised, e)))
    }

    fn restore(&mut self, saved: &SavedEnv) -> anyhow::Result<()> {
        let SavedEnv::External(state) = saved else {
            anyhow::bail!("the checkpoint is of a particle environment, not of an own one");
        };
        Python::attach(|py| -> PyResult<()> {
            self.helpers
                .bind(py)
                .call_method1("_set_random_state", (self.env.bind(py), state.clone()))?;
            Ok(())
        })
        .map_err(|e| anyhow::anyhow!(keep(&self.raised, e)))
    }
}

/// A Python value as TOML (bool, int, float, str, list, dict).
fn toml_value(key: &str, v: &Bound<'_, PyAny>) -> PyResult<toml::Value> {
    if v.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(v.extract()?));
    }
    if v.is_instance_of::<PyInt>() {
        return v
            .extract::<i64>()
            .map(toml::Value::Integer)
            .map_err(|_| PyValueError::new_err(format!("`{key}` = {v} is out of range")));
    }
    if v.is_instance_of::<PyFloat>() {
        return Ok(toml::Value::Float(v.extract()?));
    }
    if v.is_instance_of::<PyString>() {
        return Ok(toml::Value::String(v.extract()?));
    }
    if let Ok(d) = v.cast::<PyDict>() {
        let mut t = toml::Table::new();
        for (k, x) in d.iter() {
            let k: String = k.extract().map_err(|_| {
                PyTypeError::new_err(format!("`{key}` must be a dict with str keys"))
            })?;
            let inner = format!("{key}.{k}");
            t.insert(k, toml_value(&inner, &x)?);
        }
        return Ok(toml::Value::Table(t));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let items: Vec<toml::Value> = v
            .try_iter()?
            .map(|x| toml_value(key, &x?))
            .collect::<PyResult<_>>()?;
        return Ok(toml::Value::Array(items));
    }
    Err(PyTypeError::new_err(format!(
        "`{key}` has type {}; config values are bool, int, float, str, lists and dicts of them",
        v.get_type()
            .name()
            .map(|n| n.to_string())
            .unwrap_or_default()
    )))
}

/// The config a dict of keys describes, checked by the same parser as a TOML file.
fn config_of(keys: &Bound<'_, PyDict>) -> PyResult<TrainConfig> {
    let mut table = toml::Table::new();
    for (k, v) in keys.iter() {
        let k: String = k.extract()?;
        let value = toml_value(&k, &v)?;
        table.insert(k, value);
    }
    let text = toml::to_string(&table).map_err(|e| PyValueError::new_err(e.to_string()))?;
    TrainConfig::parse(&text).map_err(|e| {
        let message = format!("{e:#}");
        // "at line N: …" locates a line of the generated text, which the user never saw.
        let message = match message.split_once(": ") {
            Some((at, rest)) if at.starts_with("at line") => rest.to_string(),
            _ => message,
        };
        if message.contains("unknown field") {
            PyTypeError::new_err(message)
        } else {
            PyValueError::new_err(message)
        }
    })
}

/// The run options of a training call: its progress bar, and `threads` among the keys (a run
/// option, so that a resumed run takes it too; a run it starts reads it from its config as
/// well).
fn run_options(keys: &Bound<'_, PyDict>, progress: bool) -> PyResult<run::RunOptions> {
    let max = pcmarl::config::MAX_THREADS;
    let threads = match keys.get_item("threads")? {
        Some(v) => match v.extract::<usize>() {
            Ok(t) if t <= max => Some(t),
            _ => {
                return Err(PyValueError::new_err(format!(
                    "`threads` must be a whole number from 0 (every core) to {max}, got {v}"
                )))
            }
        },
        None => None,
    };
    Ok(run::RunOptions {
        show_progress: progress,
        threads,
    })
}

fn agent_specs(py: Python<'_>, specs: &Bound<'_, PyList>) -> PyResult<Vec<AgentSpec>> {
    let mut out = Vec::new();
    for s in specs.iter() {
        let (name, obs_dim, kind, action_dim, low, high): (
            String,
            usize,
            String,
            usize,
            Vec<f32>,
            Vec<f32>,
        ) = s.extract()?;
        let out_kind = match kind.as_str() {
            "discrete" => ActionOut::Index {
                start: low.first().copied().unwrap_or(0.0) as i64,
            },
            "simplex" => ActionOut::Simplex,
            "box" => ActionOut::Scaled { low, high },
            other => {
                return Err(PyValueError::new_err(format!(
                    "unknown action kind {other:?}"
                )))
            }
        };
        out.push(AgentSpec {
            name: PyString::intern(py, &name).unbind(),
            obs_dim,
            action_dim,
            out: out_kind,
        });
    }
    Ok(out)
}

/// What a training call returns to Python: a dict with `status` (`finished`,
/// `already_finished`, `interrupted`), `signal`, `episodes` and `summary` (JSON) when there is one.
fn outcome_dict<'py>(py: Python<'py>, outcome: &Outcome) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    match outcome {
        Outcome::Finished(s) | Outcome::AlreadyFinished(s) => {
            let status = match outcome {
                Outcome::Finished(_) => "finished",
                _ => "already_finished",
            };
            d.set_item("status", status)?;
            d.set_item("episodes", s.episodes)?;
            d.set_item(
                "summary",
                serde_json::to_string(s).map_err(|e| PyRuntimeError::new_err(e.to_string()))?,
            )?;
        }
        Outcome::Interrupted { signal, episodes } => {
            d.set_item("status", "interrupted")?;
            d.set_item("signal", *signal)?;
            d.set_item("episodes", *episodes)?;
        }
    }
    Ok(d)
}

/// The per-episode hook: runs pending Python signal handlers (which may ask the run to stop),
/// then the callback with the episode's report; a callback that returns `False` stops the
/// run after a checkpoint.
fn hook(
    callback: Option<Py<PyAny>>,
    names: Vec<String>,
    raised: Raised,
) -> impl FnMut(&EpisodeReport, &learners::Learner<f32>) -> anyhow::Result<bool> + Send {
    move |report: &EpisodeReport, learner: &learners::Learner<f32>| {
        Python::attach(|py| -> PyResult<bool> {
            py.check_signals()?;
            let Some(cb) = &callback else {
                return Ok(true);
            };
            let info = PyDict::new(py);
            info.set_item("episode", report.episode)?;
            info.set_item("return", report.total_return)?;
            info.set_item("agent_returns", report.agent_returns.clone())?;
            info.set_item("steps", report.steps)?;
            info.set_item("terminated", report.ending == learners::Ending::Terminated)?;
            if (0..learner.num_agents()).any(|i| learner.diagnostics(i).is_some()) {
                let all = PyDict::new(py);
                for (i, name) in names.iter().enumerate() {
                    if let Some(d) = learner.diagnostics(i) {
                        all.set_item(name, diagnostics_dict(py, d)?)?;
                    }
                }
                info.set_item("diagnostics", all)?;
            }
            let r = cb.bind(py).call1((info,))?;
            // Only `False` itself stops the run (a callback returning None goes on).
            Ok(!r.is_instance_of::<PyBool>() || r.is_truthy()?)
        })
        .map_err(|e| anyhow::anyhow!(keep(&raised, e)))
    }
}

/// An agent's diagnostics of its last update as a dict (the columns of rounds.csv).
fn diagnostics_dict<'py>(
    py: Python<'py>,
    d: &learners::Diagnostics,
) -> PyResult<Bound<'py, PyDict>> {
    let out = PyDict::new(py);
    out.set_item("update", d.update)?;
    out.set_item("critic_losses", d.critic_losses.clone())?;
    out.set_item("shared_loss", d.shared_loss)?;
    out.set_item("q_means", d.q_means.clone())?;
    out.set_item("q_mean", d.q_mean)?;
    out.set_item("disagreement", d.disagreement)?;
    out.set_item("y_mean", d.y_mean)?;
    out.set_item("y_std", d.y_std)?;
    out.set_item("yj_spread", d.yj_spread)?;
    out.set_item("td_abs", d.td_abs)?;
    out.set_item("critic_grad_norm", d.critic_grad_norm)?;
    out.set_item("actor_grad_norm", d.actor_grad_norm)?;
    out.set_item("smoothing_abs", d.smoothing_abs)?;
    Ok(out)
}

/// A run's error as a Python exception: the one Python raised if it came from Python,
/// otherwise a `ValueError` for a config the validator refused and a `RuntimeError` for the rest.
fn run_error(e: anyhow::Error, raised: &Raised) -> PyErr {
    if let Some(err) = raised.lock().unwrap_or_else(|p| p.into_inner()).take() {
        return err;
    }
    let message = format!("{e:#}");
    if e.downcast_ref::<pcmarl::config::ConfigError>().is_some() {
        PyValueError::new_err(message)
    } else {
        PyRuntimeError::new_err(message)
    }
}

/// Checks `keys` for an own environment of these agents without training: the resolved
/// config's TOML, or the validator's error.
#[pyfunction]
pub fn check_external(
    py: Python<'_>,
    keys: &Bound<'_, PyDict>,
    environment: String,
    specs: &Bound<'_, PyList>,
) -> PyResult<String> {
    let mut config = config_of(keys)?;
    config.environment = Some(environment);
    let config = config.resolved();
    let agents = agent_specs(py, specs)?;
    let names = names(py, &agents);
    let shape = pcmarl::config::EnvShape {
        adversary: config.adversary_of(&names),
        names,
        obs_dims: agents.iter().map(|a| a.obs_dim).collect(),
        action_dims: agents.iter().map(|a| a.action_dim).collect(),
    };
    config
        .validate_external(&shape)
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(config.to_toml())
}

/// Checks `keys` for a particle environment: the resolved config's TOML, or the error.
#[pyfunction]
pub fn check_particle(keys: &Bound<'_, PyDict>) -> PyResult<String> {
    let config = config_of(keys)?.resolved();
    config
        .validate()
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    Ok(config.to_toml())
}

fn names(py: Python<'_>, agents: &[AgentSpec]) -> Vec<String> {
    agents.iter().map(|a| a.name.bind(py).to_string()).collect()
}

/// Trains (`resume = False`: starts; `True`: continues) a run on an own environment.
#[pyfunction]
#[allow(clippy::too_many_arguments)]
#[pyo3(signature = (env, keys, environment, specs, spaces, helpers, out, resume, progress, callback=None))]
pub fn train_external<'py>(
    py: Python<'py>,
    env: Py<PyAny>,
    keys: &Bound<'py, PyDict>,
    environment: String,
    specs: &Bound<'py, PyList>,
    spaces: String,
    helpers: Py<PyAny>,
    out: std::path::PathBuf,
    resume: bool,
    progress: bool,
    callback: Option<Py<PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let agents = agent_specs(py, specs)?;
    let names = names(py, &agents);
    let names_of_external = names.clone();
    let obs_dims = agents.iter().map(|a| a.obs_dim).collect();
    let action_dims = agents.iter().map(|a| a.action_dim).collect();
    let raised: Raised = Arc::default();
    let external = External {
        env: Box::new(PyRunEnv {
            env,
            agents,
            helpers,
            raised: raised.clone(),
            time: Duration::ZERO,
            buffer: Vec::new(),
        }),
        names,
        obs_dims,
        action_dims,
        spaces,
    };
    let config = if resume {
        None
    } else {
        let mut c = config_of(keys)?;
        c.environment = Some(environment);
        Some(c)
    };
    let options = run_options(keys, progress)?;
    let mut hook = hook(callback, names_of_external.clone(), raised.clone());
    pcmarl::signals::clear();
    let result = py.detach(|| match &config {
        Some(c) => run::start_external(c, external, &out, options, &mut hook),
        None => run::resume_external(&out, external, options, &mut hook),
    });
    match result {
        Ok(o) => outcome_dict(py, &o),
        Err(e) => Err(run_error(e, &raised)),
    }
}

/// Trains (or continues) a run on a particle environment, stepped in Rust.
#[pyfunction]
#[pyo3(signature = (keys, agent_names, out, resume, progress, callback=None))]
pub fn train_particle<'py>(
    py: Python<'py>,
    keys: &Bound<'py, PyDict>,
    agent_names: Vec<String>,
    out: std::path::PathBuf,
    resume: bool,
    progress: bool,
    callback: Option<Py<PyAny>>,
) -> PyResult<Bound<'py, PyDict>> {
    let config = if resume { None } else { Some(config_of(keys)?) };
    let options = run_options(keys, progress)?;
    let raised: Raised = Arc::default();
    let mut hook = hook(callback, agent_names, raised.clone());
    pcmarl::signals::clear();
    let result = py.detach(|| match &config {
        Some(c) => run::start_with_hook(c, &out, options, &mut hook),
        None => run::resume_with_hook(&out, options, &mut hook),
    });
    match result {
        Ok(o) => outcome_dict(py, &o),
        Err(e) => Err(run_error(e, &raised)),
    }
}

/// Asks the run in progress to stop after its episode, as SIGINT/SIGTERM do (the package's
/// signal handlers call it).
#[pyfunction]
pub fn request_stop(signal: i32) {
    pcmarl::signals::request(signal);
}

/// The actors of a run's checkpoint (`pcmarl.load_policy`): actions for flat observations.
#[pyclass(module = "pcmarl._native", name = "Policy")]
pub struct PyPolicy {
    learner: learners::Learner<f32>,
    /// The stream of sampled actions when a seed was given (else the checkpoint's own).
    stream: Option<learners::Rng>,
    obs_width: usize,
    act_width: usize,
    #[pyo3(get)]
    agents: Vec<String>,
    #[pyo3(get)]
    obs_dims: Vec<usize>,
    #[pyo3(get)]
    action_dims: Vec<usize>,
    /// The own environment's spaces (JSON), or `None` for a particle environment.
    #[pyo3(get)]
    spaces: Option<String>,
    /// The particle environment's scenario, flavour and config TOML.
    #[pyo3(get)]
    config: String,
    #[pyo3(get)]
    episodes_trained: usize,
}

#[pymethods]
impl PyPolicy {
    #[new]
    #[pyo3(signature = (path, seed=None))]
    fn new(path: std::path::PathBuf, seed: Option<u64>) -> PyResult<Self> {
        let (meta, learner) = pcmarl::evaluate::load_networks(&path)
            .map_err(|e| PyValueError::new_err(format!("{e:#}")))?;
        Ok(PyPolicy {
            obs_width: meta.obs_dims.iter().sum(),
            act_width: meta.action_dims.iter().sum(),
            learner,
            stream: seed.map(learners::Rng::new),
            agents: meta.agents,
            obs_dims: meta.obs_dims,
            action_dims: meta.action_dims,
            spaces: meta.external.map(|e| e.spaces),
            config: meta.config.to_toml(),
            episodes_trained: meta.episodes_done,
        })
    }

    /// The actors' outputs for all agents' observations concatenated in agent order:
    /// `softmax(logits)` (deterministic) or a soft sample for simplex actors, `tanh` of the
    /// output (deterministic) or with its Gaussian exploration for Box actors. Samples draw
    /// from the stream seeded at construction, else from the checkpoint's learner stream.
    fn act<'py>(
        &mut self,
        py: Python<'py>,
        obs: numpy::PyReadonlyArray1<'py, f32>,
        deterministic: bool,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let obs = obs
            .as_slice()
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        if obs.len() != self.obs_width {
            return Err(PyValueError::new_err(format!(
                "{} observation values given; the agents' observations have {} in all",
                obs.len(),
                self.obs_width
            )));
        }
        let mut actions = vec![0.0f32; self.act_width];
        match (deterministic, &mut self.stream) {
            (true, _) => self.learner.act_deterministic(obs, &mut actions),
            (false, Some(rng)) => self.learner.act_from(rng, obs, &mut actions),
            (false, None) => self.learner.act(obs, &mut actions),
        }
        Ok(PyArray1::from_vec(py, actions))
    }
}

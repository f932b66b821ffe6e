//! Python bindings of the Rust MPE (`pcmarl._native`).
//!
//! Two classes: [`PyEnv`] (one environment, the engine behind the PettingZoo `parallel_env` and
//! `env` classes of the `pcmarl.mpe` package) and [`PyVecEnv`] (a batch of environments stepped
//! from numpy arrays with the interpreter released). The Python package wraps both; the classes
//! here take scenario arguments as text, exactly as `mpe::EnvConfig::set` reads them.
//!
//! Every entry point runs under `guard`: errors of the environment become `ValueError` (bad
//! values) or `TypeError` (wrong types) carrying the Rust message, and a panic becomes a
//! `RuntimeError` instead of unwinding into the interpreter.

use std::panic::{catch_unwind, AssertUnwindSafe};

mod trainer;

use mpe::render::{cam_range, RenderOptions};
use mpe::{Benchmark, BenchmarkValue, Env, EnvConfig, Error, Flavour, Goals, Space, WorldState};
use numpy::{
    PyArray1, PyArray2, PyArray3, PyArrayDyn, PyArrayMethods, PyReadonlyArray1,
    PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyMemoryError, PyOverflowError, PyRuntimeError, PyTypeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyString, PyTuple};

/// Runs `f`, turning a panic into a Python `RuntimeError` (it never reaches the interpreter).
fn guard<T>(f: impl FnOnce() -> PyResult<T>) -> PyResult<T> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(r) => r,
        Err(payload) => {
            let msg = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".to_string());
            Err(PyRuntimeError::new_err(format!(
                "internal error in the Rust MPE: {msg}"
            )))
        }
    }
}

/// An environment error as a Python exception: wrong kinds of action are `TypeError`s, the rest
/// `ValueError`s; the message is the Rust one.
fn py_err(e: Error) -> PyErr {
    match e {
        Error::WrongActionKind { .. } => PyTypeError::new_err(e.to_string()),
        _ => PyValueError::new_err(e.to_string()),
    }
}

fn build_env(scenario: &str, flavour: &str, args: &[(String, String)]) -> PyResult<Env> {
    let flavour: Flavour = flavour.parse().map_err(py_err)?;
    let mut config = EnvConfig::new(scenario.parse().map_err(py_err)?, flavour);
    for (k, v) in args {
        config.set(k, v).map_err(py_err)?;
    }
    Env::new(config).map_err(py_err)
}

fn space_tuple(s: &Space) -> (&'static str, usize) {
    match s {
        Space::Box { dim, .. } => ("box", *dim),
        Space::Discrete(n) => ("discrete", *n),
    }
}

fn dtype_name(obj: &Bound<'_, PyAny>) -> String {
    obj.getattr("dtype")
        .and_then(|d| d.str().map(|s| s.to_string()))
        .unwrap_or_else(|_| {
            obj.get_type()
                .name()
                .map(|n| n.to_string())
                .unwrap_or_default()
        })
}

/// Reads one agent's action vector: a 1-d float32/float64/integer numpy array or a sequence of
/// numbers; anything else is a `TypeError`. Lengths and values are checked by the environment.
fn read_vector(agent: &str, obj: &Bound<'_, PyAny>, out: &mut Vec<f32>) -> PyResult<()> {
    out.clear();
    if let Ok(a) = obj.cast::<PyArrayDyn<f32>>() {
        let a = a.readonly();
        if a.ndim() != 1 {
            return Err(PyValueError::new_err(format!(
                "action for {agent} must be 1-dimensional, got shape {:?}",
                a.shape()
            )));
        }
        out.extend(a.as_array().iter().copied());
        return Ok(());
    }
    if let Ok(a) = obj.cast::<PyArrayDyn<f64>>() {
        let a = a.readonly();
        if a.ndim() != 1 {
            return Err(PyValueError::new_err(format!(
                "action for {agent} must be 1-dimensional, got shape {:?}",
                a.shape()
            )));
        }
        out.extend(a.as_array().iter().map(|&x| x as f32));
        return Ok(());
    }
    let is_array = obj.hasattr("dtype")? && obj.hasattr("shape")?;
    if is_array {
        let kind: String = obj.getattr("dtype")?.getattr("kind")?.extract()?;
        if kind == "i" || kind == "u" || kind == "f" {
            let np = obj.py().import("numpy")?;
            let f = np
                .getattr("asarray")?
                .call1((obj, np.getattr("float32")?))?;
            return read_vector(agent, &f, out);
        }
        return Err(PyTypeError::new_err(format!(
            "action for {agent} must be a float array (its action space is a Box), got dtype {}",
            dtype_name(obj)
        )));
    }
    if obj.is_instance_of::<PyString>() {
        return Err(PyTypeError::new_err(format!(
            "action for {agent} must be a float array (its action space is a Box), got a str"
        )));
    }
    match obj.extract::<Vec<f64>>() {
        Ok(v) => {
            out.extend(v.into_iter().map(|x| x as f32));
            Ok(())
        }
        Err(_) => Err(PyTypeError::new_err(format!(
            "action for {agent} must be a float array (its action space is a Box), got {}",
            obj.get_type()
                .name()
                .map(|n| n.to_string())
                .unwrap_or_default()
        ))),
    }
}

/// An integer argument read through `__index__` (Python ints, numpy integers and 0-d integer
/// arrays; not floats): `Ok(Some(v))`, `Ok(None)` for an integer beyond `i64` (outside every
/// range this module takes), or the error of a value that is not an integer.
fn int_arg(obj: &Bound<'_, PyAny>) -> PyResult<Option<i64>> {
    match obj.extract::<i64>() {
        Ok(v) => Ok(Some(v)),
        Err(e) if e.is_instance_of::<PyOverflowError>(obj.py()) => Ok(None),
        Err(e) => Err(e),
    }
}

/// The name of an object's type, or of its dtype for numpy values.
fn type_or_dtype(obj: &Bound<'_, PyAny>) -> String {
    if obj.hasattr("dtype").unwrap_or(false) {
        dtype_name(obj)
    } else {
        obj.get_type()
            .name()
            .map(|n| n.to_string())
            .unwrap_or_default()
    }
}

/// The error of a discrete action outside its space, with the value as given.
fn index_out_of_range(agent: &str, value: impl std::fmt::Display, n: usize) -> PyErr {
    PyValueError::new_err(format!(
        "action {value} for {agent} is out of range: its action space is Discrete({n}), valid indices 0..={}",
        n.saturating_sub(1)
    ))
}

/// Reads one agent's discrete action: a Python int, a numpy integer or a 0-d integer array.
fn read_index(agent: &str, obj: &Bound<'_, PyAny>, n: usize) -> PyResult<usize> {
    match int_arg(obj) {
        Ok(Some(v)) if (0..n as i64).contains(&v) => Ok(v as usize),
        Ok(_) => Err(index_out_of_range(agent, obj.str()?, n)),
        Err(_) => Err(PyTypeError::new_err(format!(
            "action for {agent} must be an integer (its action space is Discrete({n})), got {}",
            type_or_dtype(obj)
        ))),
    }
}

/// The largest frame width or height `render` draws (as the command line's `--size`).
const MAX_FRAME_SIDE: u32 = 4096;

/// Reads a frame width or height: an integer in `1..=MAX_FRAME_SIDE`, checked before anything
/// is allocated (a frame of 100000 × 100000 would not fit in memory).
fn frame_side(name: &str, obj: &Bound<'_, PyAny>) -> PyResult<u32> {
    match int_arg(obj) {
        Ok(Some(v)) if (1..=i64::from(MAX_FRAME_SIDE)).contains(&v) => Ok(v as u32),
        Ok(_) => Err(PyValueError::new_err(format!(
            "{name} = {} is out of range; valid: 1..={MAX_FRAME_SIDE} pixels",
            obj.str()?
        ))),
        Err(_) => Err(PyTypeError::new_err(format!(
            "{name} must be an integer number of pixels, got {}",
            type_or_dtype(obj)
        ))),
    }
}

/// One environment: the engine of `pcmarl.mpe`'s PettingZoo classes.
///
/// `Env(scenario, flavour, args)` with `args` a list of `(name, text)` pairs of mpe2's keyword
/// arguments (`N`, `num_good`, `local_ratio`, `max_cycles`, `continuous_actions`, …).
#[pyclass(module = "pcmarl._native", name = "Env")]
pub struct PyEnv {
    env: Env,
    names: Vec<Py<PyString>>,
    offsets: Vec<usize>,
    obs: Vec<f32>,
    rewards: Vec<f64>,
    actions: Vec<f32>,
    indices: Vec<usize>,
    act_offsets: Vec<usize>,
    continuous: bool,
    done: bool,
    cam0: f64,
    scratch: Vec<f32>,
}

impl PyEnv {
    fn obs_array<'py>(&self, py: Python<'py>, i: usize) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, &self.obs[self.offsets[i]..self.offsets[i + 1]])
    }

    fn record_reset(&mut self) {
        self.done = false;
        self.cam0 = cam_range(&self.env.render_circles());
    }

    /// Parses agent `i`'s action into the pending buffers (checked by the environment's rules).
    fn set_pending(&mut self, i: usize, obj: &Bound<'_, PyAny>) -> PyResult<()> {
        let PyEnv {
            env,
            scratch,
            actions,
            act_offsets,
            indices,
            ..
        } = self;
        let agent = env.agents()[i].as_str();
        match *env.action_space(i) {
            Space::Discrete(n) => {
                indices[i] = read_index(agent, obj, n)?;
            }
            Space::Box { dim, .. } => {
                read_vector(agent, obj, scratch)?;
                if scratch.len() != dim {
                    return Err(py_err(Error::WrongActionLength {
                        agent: agent.to_string(),
                        expected: dim,
                        got: scratch.len(),
                        space: env.action_space(i).to_string(),
                    }));
                }
                if let Some(k) = scratch.iter().position(|x| !x.is_finite()) {
                    return Err(py_err(Error::NonFiniteAction {
                        agent: agent.to_string(),
                        index: k,
                        value: scratch[k],
                    }));
                }
                actions[act_offsets[i]..act_offsets[i + 1]].copy_from_slice(scratch);
            }
        }
        Ok(())
    }

    fn step_pending_inner(&mut self) -> PyResult<(bool, bool)> {
        let status = if self.continuous {
            self.env
                .step_flat(&self.actions, &mut self.obs, &mut self.rewards)
        } else {
            self.env
                .step_discrete(&self.indices, &mut self.obs, &mut self.rewards)
        }
        .map_err(py_err)?;
        self.done = status.done();
        Ok((status.terminated, status.truncated))
    }

    fn check_running(&self) -> PyResult<()> {
        if self.done {
            return Err(py_err(Error::NeedsReset {
                steps: self.env.steps(),
                max_cycles: self.env.config().max_cycles.unwrap_or(self.env.steps()),
            }));
        }
        Ok(())
    }
}

#[pymethods]
impl PyEnv {
    #[new]
    #[pyo3(signature = (scenario, flavour = "mpe2", args = Vec::new()))]
    fn new(
        py: Python<'_>,
        scenario: &str,
        flavour: &str,
        args: Vec<(String, String)>,
    ) -> PyResult<Self> {
        guard(|| {
            let env = build_env(scenario, flavour, &args)?;
            let n = env.num_agents();
            let mut offsets = vec![0];
            for i in 0..n {
                offsets.push(offsets[i] + env.obs_dim(i));
            }
            let mut act_offsets = vec![0];
            for i in 0..n {
                act_offsets.push(act_offsets[i] + env.action_dim(i));
            }
            let continuous = env.config().continuous_actions;
            let mut obs = vec![0.0; env.total_obs_dim()];
            for (i, o) in env.observations().into_iter().enumerate() {
                obs[offsets[i]..offsets[i + 1]].copy_from_slice(&o);
            }
            let mut me = PyEnv {
                names: env
                    .agents()
                    .iter()
                    .map(|a| PyString::intern(py, a).unbind())
                    .collect(),
                offsets,
                obs,
                rewards: vec![0.0; n],
                actions: vec![0.0; env.total_action_dim()],
                indices: vec![0; n],
                act_offsets,
                continuous,
                done: false,
                cam0: 1.0,
                scratch: Vec::new(),
                env,
            };
            me.record_reset();
            Ok(me)
        })
    }

    /// Agent names in order (PettingZoo's `possible_agents`).
    #[getter]
    fn agents(&self) -> Vec<String> {
        self.env.agents().to_vec()
    }

    /// Observation length of each agent.
    #[getter]
    fn obs_dims(&self) -> Vec<usize> {
        self.env.obs_dims().to_vec()
    }

    /// Each agent's action space as `("box", dim)` or `("discrete", n)`.
    #[getter]
    fn action_spaces(&self) -> Vec<(&'static str, usize)> {
        (0..self.env.num_agents())
            .map(|i| space_tuple(self.env.action_space(i)))
            .collect()
    }

    /// Whether each agent is on the adversary team.
    #[getter]
    fn adversaries(&self) -> Vec<bool> {
        (0..self.env.num_agents())
            .map(|i| self.env.is_adversary(i))
            .collect()
    }

    /// The step limit (`None`: no limit).
    #[getter]
    fn max_cycles(&self) -> Option<usize> {
        self.env.config().max_cycles
    }

    /// Whether actions are vectors (`Box`) rather than indices (`Discrete`).
    #[getter]
    fn continuous(&self) -> bool {
        self.continuous
    }

    /// `"mpe2"` or `"openai"`.
    #[getter]
    fn flavour(&self) -> &'static str {
        self.env.config().flavour.name()
    }

    /// Steps taken in the current episode.
    #[getter]
    fn steps(&self) -> usize {
        self.env.steps()
    }

    /// Whether the episode has ended (a reset must come next).
    #[getter]
    fn done(&self) -> bool {
        self.done
    }

    /// Starts an episode: `seed` as mpe2's `reset(seed=…)`, `None` continues the random stream.
    /// Returns all observations concatenated (float32).
    #[pyo3(signature = (seed = None))]
    fn reset<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        guard(|| {
            self.env.reset_flat(seed, &mut self.obs).map_err(py_err)?;
            self.record_reset();
            Ok(PyArray1::from_slice(py, &self.obs))
        })
    }

    /// All agents' current observations concatenated (float32): PettingZoo's `state()`.
    fn state<'py>(&self, py: Python<'py>) -> Bound<'py, PyArray1<f32>> {
        PyArray1::from_slice(py, &self.obs)
    }

    /// Agent `i`'s current observation (a new float32 array).
    fn observe<'py>(&self, py: Python<'py>, i: usize) -> PyResult<Bound<'py, PyArray1<f32>>> {
        if i >= self.env.num_agents() {
            return Err(PyValueError::new_err(format!(
                "agent index {i} is out of range; there are {} agents",
                self.env.num_agents()
            )));
        }
        Ok(self.obs_array(py, i))
    }

    /// The current observations as a dict keyed by agent name.
    fn observations<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        for (i, name) in self.names.iter().enumerate() {
            d.set_item(name.bind(py), self.obs_array(py, i))?;
        }
        Ok(d)
    }

    /// The rewards of the last step (float64, agent order).
    fn last_rewards(&self) -> Vec<f64> {
        self.rewards.clone()
    }

    /// Every agent's benchmark data on the current state (agent order), as mpe2's
    /// `scenario.benchmark_data` returns it: numpy float64 scalars and arrays, ints, `None`,
    /// tuples of them, or `{}` where the scenario has none.
    fn benchmark_data<'py>(&self, py: Python<'py>) -> PyResult<Vec<Bound<'py, PyAny>>> {
        guard(|| {
            let float64 = py.import("numpy")?.getattr("float64")?;
            let value = |v: BenchmarkValue| -> PyResult<Bound<'py, PyAny>> {
                Ok(match v {
                    BenchmarkValue::Float(x) => float64.call1((x,))?,
                    BenchmarkValue::Int(k) => k.into_pyobject(py)?.into_any(),
                    BenchmarkValue::Null => py.None().into_bound(py),
                    BenchmarkValue::Array(a) => PyArray1::from_vec(py, a).into_any(),
                })
            };
            (0..self.env.num_agents())
                .map(|i| match self.env.benchmark_data(i) {
                    Benchmark::Empty => Ok(PyDict::new(py).into_any()),
                    Benchmark::Value(v) => value(v),
                    Benchmark::Tuple(vs) => {
                        let items = vs.into_iter().map(&value).collect::<PyResult<Vec<_>>>()?;
                        Ok(PyTuple::new(py, items)?.into_any())
                    }
                })
                .collect()
        })
    }

    /// The curriculum stage (simple_spread), `None` for a scenario without one.
    #[getter]
    fn curriculum_stage(&self) -> Option<usize> {
        self.env.curriculum_stage()
    }

    /// Sets the curriculum stage, clamped to 0 and 1 as mpe2 clamps it.
    fn set_curriculum_stage(&mut self, stage: i64) -> PyResult<()> {
        guard(|| self.env.set_curriculum_stage(stage).map_err(py_err))
    }

    /// Checks agent `i`'s action and keeps it for the next [`PyEnv::step_pending`] (the AEC path).
    fn set_action(&mut self, i: usize, action: &Bound<'_, PyAny>) -> PyResult<()> {
        guard(|| {
            self.check_running()?;
            if i >= self.env.num_agents() {
                return Err(PyValueError::new_err(format!(
                    "agent index {i} is out of range; there are {} agents",
                    self.env.num_agents()
                )));
            }
            self.set_pending(i, action)
        })
    }

    /// Steps with the actions given by `set_action`; returns `(terminated, truncated)`.
    fn step_pending(&mut self) -> PyResult<(bool, bool)> {
        guard(|| {
            self.check_running()?;
            self.step_pending_inner()
        })
    }

    /// PettingZoo's parallel step: `actions` maps every agent name to its action. Returns
    /// `(observations, rewards, terminations, truncations, infos)` as dicts.
    #[allow(clippy::type_complexity)]
    fn step<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
    ) -> PyResult<(
        Bound<'py, PyDict>,
        Bound<'py, PyDict>,
        Bound<'py, PyDict>,
        Bound<'py, PyDict>,
        Bound<'py, PyDict>,
    )> {
        guard(|| {
            self.check_running()?;
            let actions = actions.cast::<PyDict>().map_err(|_| {
                PyTypeError::new_err(format!(
                    "actions must be a dict mapping agent names to actions, got {}",
                    actions
                        .get_type()
                        .name()
                        .map(|n| n.to_string())
                        .unwrap_or_default()
                ))
            })?;
            let n = self.env.num_agents();
            let mut found = 0;
            for i in 0..n {
                let name = self.names[i].bind(py).clone();
                if let Some(a) = actions.get_item(&name)? {
                    self.set_pending(i, &a)?;
                    found += 1;
                }
            }
            if found != n || actions.len() != n {
                let names = self.env.agents();
                let mut unknown = Vec::new();
                for k in actions.keys() {
                    let s = k.str()?.to_string();
                    if !k.is_instance_of::<PyString>() || !names.contains(&s) {
                        unknown.push(k.repr()?.to_string());
                    }
                }
                let missing: Vec<&str> = names
                    .iter()
                    .filter(|a| !actions.contains(a.as_str()).unwrap_or(false))
                    .map(String::as_str)
                    .collect();
                return Err(py_err(Error::AgentNames(format!(
                    "actions must name every agent exactly once (agents: {}); unknown: [{}], missing: [{}]",
                    names.join(", "),
                    unknown.join(", "),
                    missing.join(", ")
                ))));
            }
            let (term, trunc) = self.step_pending_inner()?;
            let obs = PyDict::new(py);
            let rew = PyDict::new(py);
            let terms = PyDict::new(py);
            let truncs = PyDict::new(py);
            let infos = PyDict::new(py);
            for (i, name) in self.names.iter().enumerate() {
                let name = name.bind(py);
                obs.set_item(name, self.obs_array(py, i))?;
                rew.set_item(name, self.rewards[i])?;
                terms.set_item(name, term)?;
                truncs.set_item(name, trunc)?;
                infos.set_item(name, PyDict::new(py))?;
            }
            Ok((obs, rew, terms, truncs, infos))
        })
    }

    /// Draws the current state as mpe2 does: an `(height, width, 3)` uint8 array. `width` and
    /// `height` are integers in `1..=4096` (`MAX_FRAME_SIDE`).
    #[pyo3(signature = (width, height, dynamic_rescaling = true))]
    fn render<'py>(
        &self,
        py: Python<'py>,
        width: &Bound<'py, PyAny>,
        height: &Bound<'py, PyAny>,
        dynamic_rescaling: bool,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        guard(|| {
            let (width, height) = (frame_side("width", width)?, frame_side("height", height)?);
            let opts = RenderOptions {
                width,
                height,
                dynamic_rescaling,
                original_cam_range: Some(self.cam0),
            };
            let rgb = self.env.render(&opts).to_rgb();
            let flat = PyArray1::from_vec(py, rgb);
            Ok(flat
                .reshape([height as usize, width as usize, 3])?
                .cast_into::<PyArray3<u8>>()?)
        })
    }

    /// Positions, velocities (every entity) and comm states (every agent), as lists.
    #[allow(clippy::type_complexity)]
    fn world(&self) -> (Vec<[f64; 2]>, Vec<[f64; 2]>, Vec<Vec<f64>>) {
        let w = self.env.world();
        (
            w.pos.clone(),
            w.vel.clone(),
            (0..w.n_agents).map(|i| w.comm_of(i).to_vec()).collect(),
        )
    }

    /// Every entity's colour (RGB in [0, 1]).
    fn colors(&self) -> Vec<Vec<f64>> {
        self.env
            .world()
            .entities
            .iter()
            .map(|e| e.color.clone())
            .collect()
    }

    /// Replaces the dynamic state (positions, velocities, comm, goals) and starts the episode at
    /// step 0, as a recorded reset state is injected.
    #[pyo3(signature = (pos, vel, comm, goal_landmark = None, key_landmark = None, goal_b = Vec::new()))]
    fn set_world(
        &mut self,
        pos: Vec<[f64; 2]>,
        vel: Vec<[f64; 2]>,
        comm: Vec<Vec<f64>>,
        goal_landmark: Option<usize>,
        key_landmark: Option<usize>,
        goal_b: Vec<usize>,
    ) -> PyResult<()> {
        guard(|| {
            let s = self.env.get_state();
            let state = WorldState {
                pos,
                vel,
                comm,
                goals: Goals {
                    goal_landmark,
                    key_landmark,
                    goal_b,
                    ..s.goals
                },
                steps: 0,
                ended: false,
                rng: s.rng,
            };
            self.env.set_state(&state).map_err(py_err)?;
            let obs = self.env.observations();
            for (i, o) in obs.into_iter().enumerate() {
                self.obs[self.offsets[i]..self.offsets[i + 1]].copy_from_slice(&o);
            }
            self.record_reset();
            Ok(())
        })
    }
}

/// A byte count for messages, in the largest unit that keeps it at 1 or more.
struct Bytes(u128);

impl std::fmt::Display for Bytes {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let units = ["bytes", "KiB", "MiB", "GiB", "TiB", "PiB", "EiB"];
        let mut v = self.0 as f64;
        let mut unit = 0;
        while v >= 1024.0 && unit + 1 < units.len() {
            v /= 1024.0;
            unit += 1;
        }
        if unit == 0 {
            write!(f, "{} bytes", self.0)
        } else {
            write!(f, "{v:.1} {}", units[unit])
        }
    }
}

/// The number in column `column` after `key` on the line of a /proc file that starts with
/// `key`, times `scale`.
fn proc_field(path: &str, key: &str, column: usize, scale: u128) -> Option<u128> {
    let text = std::fs::read_to_string(path).ok()?;
    let line = text.lines().find(|l| l.starts_with(key))?;
    let value: u128 = line[key.len()..]
        .split_whitespace()
        .nth(column)?
        .parse()
        .ok()?;
    Some(value * scale)
}

/// Memory this process can still take: the system's available memory (`MemAvailable`), or
/// less where an address-space limit (`ulimit -v`) leaves less; 2^44 bytes where neither is
/// known, so that absurd sizes still fail.
fn available_memory() -> u128 {
    let system = proc_field("/proc/meminfo", "MemAvailable:", 0, 1024);
    // `Max address space  <soft> <hard> bytes`; "unlimited" does not parse.
    let headroom = proc_field("/proc/self/limits", "Max address space", 0, 1).map(|limit| {
        limit.saturating_sub(proc_field("/proc/self/status", "VmSize:", 0, 1024).unwrap_or(0))
    });
    [system, headroom]
        .into_iter()
        .flatten()
        .min()
        .unwrap_or(1 << 44)
}

/// Makes room for `len` elements in all: a `MemoryError` where there is none, instead of the
/// abort of a failed allocation.
fn reserve<T>(v: &mut Vec<T>, len: usize) -> PyResult<()> {
    v.try_reserve_exact(len.saturating_sub(v.len()))
        .map_err(|_| {
            PyMemoryError::new_err(format!(
                "cannot allocate {} for a VecEnv",
                Bytes(len as u128 * std::mem::size_of::<T>() as u128)
            ))
        })
}

/// A batch of environments stepped together from numpy arrays (see the Python `VecEnv`).
#[pyclass(module = "pcmarl._native", name = "VecEnv")]
pub struct PyVecEnv {
    envs: Vec<Env>,
    n_agents: usize,
    obs_dims: Vec<usize>,
    total_obs: usize,
    act_dims: Vec<usize>,
    total_act: usize,
    action_n: Vec<usize>,
    continuous: bool,
    flat: bool,
    max_obs: usize,
    max_act: usize,
    threads: usize,
    /// The `threads − 1` workers beside the calling thread, started once (`None` for one thread).
    pool: Option<rayon::ThreadPool>,
    fin: Vec<f32>,
}

/// Where one environment's observation goes in a batch row.
#[derive(Clone, Copy)]
struct Layout<'a> {
    obs_dims: &'a [usize],
    row: usize,
    stride: usize,
    direct: bool,
}

impl Layout<'_> {
    /// Copies an env-flat observation into a row (padding stays as it is: zero).
    fn scatter(&self, src: &[f32], row: &mut [f32]) {
        if self.direct {
            row.copy_from_slice(src);
            return;
        }
        let mut off = 0;
        for (i, &d) in self.obs_dims.iter().enumerate() {
            row[i * self.stride..i * self.stride + d].copy_from_slice(&src[off..off + d]);
            off += d;
        }
    }
}

enum BatchActions<'a> {
    Vectors(&'a [f32]),
    Indices(&'a [usize]),
}

/// The most threads a `VecEnv` takes.
const MAX_THREADS: usize = 1024;

/// The workers that step a batch beside the calling thread: `threads − 1` of them, started once
/// and kept (idle workers sleep), or none for one thread.
fn step_pool(threads: usize) -> PyResult<Option<rayon::ThreadPool>> {
    if threads <= 1 {
        return Ok(None);
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads - 1)
        .thread_name(|i| format!("pcmarl-vecenv-{i}"))
        .build()
        .map(Some)
        .map_err(|e| PyRuntimeError::new_err(format!("cannot start {threads} threads: {e}")))
}

#[allow(clippy::too_many_arguments)]
fn step_chunk(
    envs: &mut [Env],
    actions: BatchActions<'_>,
    act_row: usize,
    layout: Layout<'_>,
    obs: &mut [f32],
    rewards: &mut [f64],
    term: &mut [bool],
    trunc: &mut [bool],
    fin: &mut [f32],
    done: &mut [bool],
) -> Result<(), Error> {
    let n = rewards.len() / envs.len().max(1);
    let total_obs: usize = layout.obs_dims.iter().sum();
    let mut scratch = if layout.direct {
        Vec::new()
    } else {
        vec![0.0f32; total_obs]
    };
    for (k, env) in envs.iter_mut().enumerate() {
        let row = &mut obs[k * layout.row..(k + 1) * layout.row];
        let r = &mut rewards[k * n..(k + 1) * n];
        let target: &mut [f32] = if layout.direct { row } else { &mut scratch };
        let status = match actions {
            BatchActions::Vectors(a) => {
                env.step_flat(&a[k * act_row..(k + 1) * act_row], target, r)?
            }
            BatchActions::Indices(a) => env.step_discrete(&a[k * n..(k + 1) * n], target, r)?,
        };
        let row = &mut obs[k * layout.row..(k + 1) * layout.row];
        if !layout.direct {
            layout.scatter(&scratch, row);
        }
        term[k * n..(k + 1) * n].fill(status.terminated);
        trunc[k * n..(k + 1) * n].fill(status.truncated);
        done[k] = status.done();
        if status.done() {
            fin[k * layout.row..(k + 1) * layout.row].copy_from_slice(row);
            if layout.direct {
                env.reset_flat(None, row)?;
            } else {
                env.reset_flat(None, &mut scratch)?;
                layout.scatter(&scratch, row);
            }
        }
    }
    Ok(())
}

impl PyVecEnv {
    /// Bytes one environment of the batch takes: the environment itself and its rows of what
    /// `reset` and `step` allocate (observations, final observations and their buffer, rewards
    /// and flags, the actions as given and as read).
    fn bytes_per_env(&self) -> u128 {
        let row = self.row_layout(&self.obs_dims).row as u128;
        let n = self.n_agents as u128;
        let actions = self.total_act.max(self.n_agents) as u128;
        self.envs[0].memory_bytes() as u128 + 3 * 4 * row + n * (8 + 1 + 1) + 1 + 2 * 8 * actions
    }

    /// Refuses a batch of `num_envs` environments like the first one that would not fit in
    /// the memory left to this process: a `MemoryError` with the figures, before anything else
    /// is allocated (a failed allocation would abort the interpreter).
    fn check_memory(&self, num_envs: usize) -> PyResult<()> {
        let per = self.bytes_per_env();
        let need = per * num_envs as u128;
        let limit = available_memory();
        if need <= limit {
            return Ok(());
        }
        Err(PyMemoryError::new_err(format!(
            "a VecEnv of {num_envs} {} environments needs about {} ({} each) but about {} of \
             memory is available; lower num_envs (about {} fit)",
            self.envs[0].config().scenario,
            Bytes(need),
            Bytes(per),
            Bytes(limit),
            limit / per
        )))
    }

    fn row_layout<'a>(&self, obs_dims: &'a [usize]) -> Layout<'a> {
        let direct = self.flat || self.obs_dims.iter().all(|&d| d == self.max_obs);
        Layout {
            obs_dims,
            row: if self.flat {
                self.total_obs
            } else {
                self.n_agents * self.max_obs
            },
            stride: self.max_obs,
            direct,
        }
    }

    fn obs_shape(&self) -> Vec<usize> {
        if self.flat {
            vec![self.envs.len(), self.total_obs]
        } else {
            vec![self.envs.len(), self.n_agents, self.max_obs]
        }
    }

    fn new_obs<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f32>> {
        PyArrayDyn::zeros(py, self.obs_shape(), false)
    }

    /// Reads continuous batch actions into env-flat rows (`total_act` per env).
    fn read_vectors(&self, actions: &Bound<'_, PyAny>, out: &mut Vec<f32>) -> PyResult<()> {
        if let Ok(a) = actions.cast::<PyArrayDyn<f32>>() {
            return self.gather_vectors(a.readonly().as_array(), |x| x, out);
        }
        if let Ok(a) = actions.cast::<PyArrayDyn<f64>>() {
            return self.gather_vectors(a.readonly().as_array(), |x| x as f32, out);
        }
        Err(PyTypeError::new_err(format!(
            "actions must be a float32 (or float64) numpy array of shape {:?}, got {}",
            self.vector_shape(),
            dtype_name(actions)
        )))
    }

    /// Shape of the continuous action array.
    fn vector_shape(&self) -> Vec<usize> {
        let b = self.envs.len();
        if self.flat {
            vec![b, self.total_act]
        } else {
            vec![b, self.n_agents, self.max_act]
        }
    }

    /// Copies a continuous action array (converted by `convert`) into env-flat rows.
    fn gather_vectors<T: Copy>(
        &self,
        view: numpy::ndarray::ArrayViewD<'_, T>,
        convert: impl Fn(T) -> f32,
        out: &mut Vec<f32>,
    ) -> PyResult<()> {
        let expected = self.vector_shape();
        if view.shape() != expected.as_slice() {
            return Err(PyValueError::new_err(format!(
                "actions must have shape {expected:?} ({}), got {:?}",
                if self.flat {
                    "num_envs, all agents' action vectors concatenated"
                } else {
                    "num_envs, agents, action dim padded to the largest"
                },
                view.shape()
            )));
        }
        let b = self.envs.len();
        out.clear();
        reserve(out, b * self.total_act)?;
        if self.flat || self.act_dims.iter().all(|&d| d == self.max_act) {
            out.extend(view.iter().map(|&x| convert(x)));
        } else {
            let view = view
                .into_shape_with_order((b, self.n_agents, self.max_act))
                .map_err(|e| PyValueError::new_err(e.to_string()))?;
            for k in 0..b {
                for (i, &d) in self.act_dims.iter().enumerate() {
                    out.extend((0..d).map(|j| convert(view[[k, i, j]])));
                }
            }
        }
        Ok(())
    }

    /// Reads discrete batch actions: any integer dtype; uint64 is read as such, the others as
    /// int64, so that no value changes on the way (2**63 stays 2**63, not a negative index).
    fn read_indices(&self, actions: &Bound<'_, PyAny>, out: &mut Vec<usize>) -> PyResult<()> {
        if let Ok(a) = actions.cast::<PyArrayDyn<i64>>() {
            return self.gather_indices(a.readonly().as_array(), out);
        }
        if let Ok(a) = actions.cast::<PyArrayDyn<u64>>() {
            return self.gather_indices(a.readonly().as_array(), out);
        }
        let kind = if actions.hasattr("dtype")? {
            actions
                .getattr("dtype")?
                .getattr("kind")?
                .extract::<String>()?
        } else {
            String::new()
        };
        let wide = match kind.as_str() {
            "i" => "int64",
            "u" => "uint64",
            _ => {
                return Err(PyTypeError::new_err(format!(
                    "actions must be an integer numpy array of shape {:?} (Discrete action indices), got {}",
                    [self.envs.len(), self.n_agents],
                    dtype_name(actions)
                )))
            }
        };
        let np = actions.py().import("numpy")?;
        let converted = np.getattr("asarray")?.call1((actions, np.getattr(wide)?))?;
        self.read_indices(&converted, out)
    }

    /// Checks discrete batch actions against each agent's space and copies them out.
    fn gather_indices<T: Copy + Into<i128> + std::fmt::Display>(
        &self,
        view: numpy::ndarray::ArrayViewD<'_, T>,
        out: &mut Vec<usize>,
    ) -> PyResult<()> {
        let expected = [self.envs.len(), self.n_agents];
        if view.shape() != expected {
            return Err(PyValueError::new_err(format!(
                "actions must have shape {expected:?} (num_envs, agents), got {:?}",
                view.shape()
            )));
        }
        out.clear();
        reserve(out, view.len())?;
        for (j, &x) in view.iter().enumerate() {
            let i = j % self.n_agents;
            let n = self.action_n[i];
            let v: i128 = x.into();
            if !(0..n as i128).contains(&v) {
                let agent = format!(
                    "{} in environment {}",
                    self.envs[0].agents()[i],
                    j / self.n_agents
                );
                return Err(index_out_of_range(&agent, x, n));
            }
            out.push(v as usize);
        }
        Ok(())
    }
}

#[pymethods]
impl PyVecEnv {
    #[new]
    #[pyo3(signature = (scenario, num_envs, flavour = "mpe2", args = Vec::new(), threads = 1, layout = "padded"))]
    fn new(
        scenario: &str,
        num_envs: usize,
        flavour: &str,
        args: Vec<(String, String)>,
        threads: usize,
        layout: &str,
    ) -> PyResult<Self> {
        guard(|| {
            if num_envs == 0 {
                return Err(PyValueError::new_err("num_envs must be at least 1"));
            }
            if !(1..=MAX_THREADS).contains(&threads) {
                return Err(PyValueError::new_err(format!(
                    "threads must be in 1..={MAX_THREADS}, got {threads}"
                )));
            }
            let flat = match layout {
                "padded" => false,
                "flat" => true,
                other => {
                    return Err(PyValueError::new_err(format!(
                        "unknown layout `{other}`; valid layouts: padded, flat"
                    )))
                }
            };
            // One environment first: the batch is sized from it before the others are built.
            let e = build_env(scenario, flavour, &args)?;
            let n = e.num_agents();
            let obs_dims = e.obs_dims().to_vec();
            let act_dims: Vec<usize> = (0..n).map(|i| e.action_dim(i)).collect();
            let action_n = (0..n)
                .map(|i| match e.action_space(i) {
                    Space::Discrete(k) => *k,
                    Space::Box { dim, .. } => *dim,
                })
                .collect();
            let mut me = PyVecEnv {
                n_agents: n,
                total_obs: e.total_obs_dim(),
                total_act: e.total_action_dim(),
                max_obs: obs_dims.iter().copied().max().unwrap_or(0),
                max_act: act_dims.iter().copied().max().unwrap_or(0),
                continuous: e.config().continuous_actions,
                obs_dims,
                act_dims,
                action_n,
                flat,
                threads,
                pool: step_pool(threads.min(num_envs))?,
                fin: Vec::new(),
                envs: vec![e],
            };
            me.check_memory(num_envs)?;
            reserve(&mut me.envs, num_envs)?;
            for _ in 1..num_envs {
                me.envs.push(build_env(scenario, flavour, &args)?);
            }
            Ok(me)
        })
    }

    /// Number of environments.
    #[getter]
    fn num_envs(&self) -> usize {
        self.envs.len()
    }

    /// Agent names in order.
    #[getter]
    fn agents(&self) -> Vec<String> {
        self.envs[0].agents().to_vec()
    }

    /// Observation length of each agent.
    #[getter]
    fn obs_dims(&self) -> Vec<usize> {
        self.obs_dims.clone()
    }

    /// Each agent's action space as `("box", dim)` or `("discrete", n)`.
    #[getter]
    fn action_spaces(&self) -> Vec<(&'static str, usize)> {
        (0..self.n_agents)
            .map(|i| space_tuple(self.envs[0].action_space(i)))
            .collect()
    }

    /// Whether actions are vectors.
    #[getter]
    fn continuous(&self) -> bool {
        self.continuous
    }

    /// The step limit (`None`: none).
    #[getter]
    fn max_cycles(&self) -> Option<usize> {
        self.envs[0].config().max_cycles
    }

    /// `"padded"` or `"flat"`.
    #[getter]
    fn layout(&self) -> &'static str {
        if self.flat {
            "flat"
        } else {
            "padded"
        }
    }

    /// Worker threads used by `step`.
    #[getter]
    fn threads(&self) -> usize {
        self.threads
    }

    /// Shape of the observation array.
    #[getter]
    fn observation_shape(&self) -> Vec<usize> {
        self.obs_shape()
    }

    /// Shape of the (continuous) action array.
    #[getter]
    fn action_shape(&self) -> Vec<usize> {
        if self.continuous {
            self.vector_shape()
        } else {
            vec![self.envs.len(), self.n_agents]
        }
    }

    /// Resets the environments: with `seed`, environment `k` as `reset(seed=seed + k)`; with
    /// `seeds` (one per environment, `None` entries allowed), environment `k` as
    /// `reset(seed=seeds[k])`; without either, each continues its own random stream. With `mask`
    /// (a bool array of one entry per environment) only the environments it marks are reset; the
    /// others keep their state and their rows are their current observations. Returns the
    /// observations.
    #[pyo3(signature = (seed = None, seeds = None, mask = None))]
    fn reset<'py>(
        slf: &Bound<'py, Self>,
        seed: Option<u64>,
        seeds: Option<Vec<Option<u64>>>,
        mask: Option<PyReadonlyArray1<'py, bool>>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
        guard(|| {
            let mask = match &mask {
                Some(m) => Some(
                    m.as_slice()
                        .map_err(|e| PyValueError::new_err(format!("mask: {e}")))?,
                ),
                None => None,
            };
            exclusive(slf)?.reset_some(slf.py(), seed, seeds.as_deref(), mask)
        })
    }

    /// Steps every environment (the interpreter is released meanwhile). Ended episodes restart
    /// at once. Returns `(obs, rewards, terminations, truncations, final_obs, ended)`; `final_obs`
    /// is `None` unless some episode ended, otherwise the observation each environment reached
    /// (the last one of an ended episode, `obs` for the others).
    fn step<'py>(slf: &Bound<'py, Self>, actions: &Bound<'py, PyAny>) -> PyResult<StepOutput<'py>> {
        guard(|| exclusive(slf)?.step_all(slf.py(), actions))
    }
}

/// What `VecEnv.step` returns: `(obs, rewards, terminations, truncations, final_obs, ended)`.
type StepOutput<'py> = (
    Bound<'py, PyArrayDyn<f32>>,
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray2<bool>>,
    Bound<'py, PyArray2<bool>>,
    Option<Bound<'py, PyArrayDyn<f32>>>,
    Bound<'py, PyArray1<bool>>,
);

/// The batch, borrowed for a call that changes it. While one thread is inside `step` (which
/// releases the interpreter) another thread's call is refused with this message instead of
/// PyO3's bare "Already borrowed".
fn exclusive<'py>(slf: &Bound<'py, PyVecEnv>) -> PyResult<PyRefMut<'py, PyVecEnv>> {
    slf.try_borrow_mut().map_err(|_| {
        PyRuntimeError::new_err(
            "this VecEnv is being used by another thread; a VecEnv is not shared between \
             threads: make one per thread",
        )
    })
}

impl PyVecEnv {
    /// Resets the environments `mask` marks (all without one): environment `k` with `seed + k`,
    /// `seeds[k]` or, without either, continuing its random stream. The rows of the others are
    /// their current observations. Returns the observations.
    fn reset_some<'py>(
        &mut self,
        py: Python<'py>,
        seed: Option<u64>,
        seeds: Option<&[Option<u64>]>,
        mask: Option<&[bool]>,
    ) -> PyResult<Bound<'py, PyArrayDyn<f32>>> {
        let b = self.envs.len() as u64;
        if seed.is_some() && seeds.is_some() {
            return Err(PyValueError::new_err(
                "give seed (environment k gets seed + k) or seeds (one per environment), not both",
            ));
        }
        for (what, len) in [
            ("seeds", seeds.map(<[_]>::len)),
            ("mask", mask.map(<[_]>::len)),
        ] {
            if let Some(len) = len {
                if len as u64 != b {
                    return Err(PyValueError::new_err(format!(
                        "{what} must have one entry per environment ({b}), got {len}"
                    )));
                }
            }
        }
        if let Some(s) = seed {
            // Environment k is reset with seed + k: the last one must not wrap around.
            if s.checked_add(b - 1).is_none() {
                return Err(PyValueError::new_err(format!(
                    "seed {s} is too large for num_envs = {b}: environment k is reset with seed + k, \
                     which must stay below 2**64; use a seed of at most 2**64 - {b}"
                )));
            }
        }
        let out = self.new_obs(py);
        let dims = self.obs_dims.clone();
        let layout = self.row_layout(&dims);
        let mut scratch = vec![0.0f32; self.total_obs];
        {
            // SAFETY: `out` was created above, is contiguous and not shared yet.
            let o = unsafe { out.as_slice_mut() }
                .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
            for (k, env) in self.envs.iter_mut().enumerate() {
                if mask.is_none_or(|m| m[k]) {
                    let s = match seeds {
                        Some(seeds) => seeds[k],
                        None => seed.map(|s| s + k as u64),
                    };
                    env.reset_flat(s, &mut scratch).map_err(py_err)?;
                } else {
                    for (o, &x) in scratch.iter_mut().zip(env.observations_f64()) {
                        *o = x as f32;
                    }
                }
                layout.scatter(&scratch, &mut o[k * layout.row..(k + 1) * layout.row]);
            }
        }
        Ok(out)
    }

    /// Steps every environment (the interpreter is released meanwhile). Ended episodes restart
    /// at once. Returns `(obs, rewards, terminations, truncations, final_obs, ended)`; `final_obs`
    /// is `None` unless some episode ended, otherwise the observation each environment reached
    /// (the last one of an ended episode, `obs` for the others).
    fn step_all<'py>(
        &mut self,
        py: Python<'py>,
        actions: &Bound<'py, PyAny>,
    ) -> PyResult<StepOutput<'py>> {
        let b = self.envs.len();
        let n = self.n_agents;
        let mut vectors = Vec::new();
        let mut indices = Vec::new();
        if self.continuous {
            self.read_vectors(actions, &mut vectors)?;
            if let Some(j) = vectors.iter().position(|x| !x.is_finite()) {
                let (k, mut rest) = (j / self.total_act, j % self.total_act);
                let mut i = 0;
                while rest >= self.act_dims[i] {
                    rest -= self.act_dims[i];
                    i += 1;
                }
                return Err(py_err(Error::NonFiniteAction {
                    agent: format!("{} in environment {k}", self.envs[0].agents()[i]),
                    index: rest,
                    value: vectors[j],
                }));
            }
        } else {
            self.read_indices(actions, &mut indices)?;
        }
        let dims = self.obs_dims.clone();
        let layout = self.row_layout(&dims);
        let obs = if layout.direct {
            // SAFETY: every element is written below before the array is returned (a direct
            // layout fills each row completely); on error the array is dropped unread.
            unsafe { PyArrayDyn::<f32>::new(py, self.obs_shape(), false) }
        } else {
            self.new_obs(py)
        };
        let rewards = PyArray2::<f64>::zeros(py, [b, n], false);
        let term = PyArray2::<bool>::zeros(py, [b, n], false);
        let trunc = PyArray2::<bool>::zeros(py, [b, n], false);
        let done = PyArray1::<bool>::zeros(py, b, false);
        let mut fin = std::mem::take(&mut self.fin);
        reserve(&mut fin, b * layout.row)?;
        fin.resize(b * layout.row, 0.0);
        let act_row = self.total_act;
        let threads = self.threads.min(b).max(1);
        // SAFETY: the arrays were created above, are contiguous and not shared yet.
        let (o, r, te, tr, d) = unsafe {
            (
                obs.as_slice_mut(),
                rewards.as_slice_mut(),
                term.as_slice_mut(),
                trunc.as_slice_mut(),
                done.as_slice_mut(),
            )
        };
        let err = |e: numpy::AsSliceError| PyRuntimeError::new_err(e.to_string());
        let (o, r, te, tr, d) = (
            o.map_err(err)?,
            r.map_err(err)?,
            te.map_err(err)?,
            tr.map_err(err)?,
            d.map_err(err)?,
        );
        let envs = &mut self.envs;
        let pool = self.pool.as_ref();
        let fin_ref = &mut fin;
        let result: Result<(), Error> = py.detach(|| {
            let acts = |lo: usize, hi: usize| {
                if vectors.is_empty() && !indices.is_empty() {
                    BatchActions::Indices(&indices[lo * n..hi * n])
                } else {
                    BatchActions::Vectors(&vectors[lo * act_row..hi * act_row])
                }
            };
            let pool = match pool {
                Some(pool) if threads > 1 => pool,
                _ => {
                    return step_chunk(envs, acts(0, b), act_row, layout, o, r, te, tr, fin_ref, d)
                }
            };
            let per = b.div_ceil(threads);
            let mut chunks = envs
                .chunks_mut(per)
                .zip(o.chunks_mut(per * layout.row))
                .zip(r.chunks_mut(per * n))
                .zip(te.chunks_mut(per * n))
                .zip(tr.chunks_mut(per * n))
                .zip(fin_ref.chunks_mut(per * layout.row))
                .zip(d.chunks_mut(per))
                .enumerate()
                .map(|(c, ((((((e, o), r), te), tr), f), d))| {
                    let lo = c * per;
                    let a = acts(lo, lo + e.len());
                    move || step_chunk(e, a, act_row, layout, o, r, te, tr, f, d)
                });
            // The calling thread steps the first chunk itself, the pool's workers the others; a
            // worker's panic reaches the caller when the scope ends.
            let first = chunks.next();
            let results = std::sync::Mutex::new(Ok(()));
            pool.in_place_scope(|s| {
                for job in chunks {
                    let results = &results;
                    s.spawn(move |_| {
                        let r = job();
                        let mut all = results.lock().unwrap_or_else(|p| p.into_inner());
                        *all = std::mem::replace(&mut *all, Ok(())).and(r);
                    });
                }
                let mine = first.map_or(Ok(()), |job| job());
                let mut all = results.lock().unwrap_or_else(|p| p.into_inner());
                *all = mine.and(std::mem::replace(&mut *all, Ok(())));
            });
            results.into_inner().unwrap_or_else(|p| p.into_inner())
        });
        result.map_err(py_err)?;
        let any_done = d.iter().any(|&x| x);
        let final_obs = if any_done {
            for (k, &dk) in d.iter().enumerate() {
                if !dk {
                    fin[k * layout.row..(k + 1) * layout.row]
                        .copy_from_slice(&o[k * layout.row..(k + 1) * layout.row]);
                }
            }
            let f = PyArray1::from_slice(py, &fin)
                .reshape(self.obs_shape())?
                .cast_into::<PyArrayDyn<f32>>()?;
            Some(f)
        } else {
            None
        };
        self.fin = fin;
        Ok((obs, rewards, term, trunc, final_obs, done))
    }
}

/// Panics on purpose, to show that a panic becomes a `RuntimeError` (used by the tests).
#[pyfunction]
fn _panic_for_test(message: &str) -> PyResult<()> {
    guard(|| panic!("{message}"))
}

/// Panics on purpose on a worker thread with the interpreter released (used by the tests).
#[pyfunction]
fn _panic_detached_for_test(py: Python<'_>, message: &str) -> PyResult<()> {
    guard(|| {
        py.detach(|| {
            std::thread::scope(|s| {
                s.spawn(|| panic!("{message}"))
                    .join()
                    .unwrap_or_else(|p| std::panic::resume_unwind(p))
            })
        });
        Ok(())
    })
}

/// The twelve scenario names.
#[pyfunction]
fn scenarios() -> Vec<&'static str> {
    mpe::ScenarioKind::NAMES.to_vec()
}

/// The argument names a scenario takes in a flavour.
#[pyfunction]
#[pyo3(signature = (scenario, flavour = "mpe2"))]
fn scenario_args(scenario: &str, flavour: &str) -> PyResult<Vec<&'static str>> {
    guard(|| {
        let f: Flavour = flavour.parse().map_err(py_err)?;
        Ok(EnvConfig::new(scenario.parse().map_err(py_err)?, f).valid_keys())
    })
}

#[pymodule]
fn _native(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<PyEnv>()?;
    m.add_class::<PyVecEnv>()?;
    m.add_class::<trainer::PyPolicy>()?;
    m.add_function(wrap_pyfunction!(trainer::check_external, m)?)?;
    m.add_function(wrap_pyfunction!(trainer::check_particle, m)?)?;
    m.add_function(wrap_pyfunction!(trainer::train_external, m)?)?;
    m.add_function(wrap_pyfunction!(trainer::train_particle, m)?)?;
    m.add_function(wrap_pyfunction!(trainer::request_stop, m)?)?;
    m.add_function(wrap_pyfunction!(_panic_for_test, m)?)?;
    m.add_function(wrap_pyfunction!(_panic_detached_for_test, m)?)?;
    m.add_function(wrap_pyfunction!(scenarios, m)?)?;
    m.add_function(wrap_pyfunction!(scenario_args, m)?)?;
    m.add("MAX_FRAME_SIDE", MAX_FRAME_SIDE)?;
    Ok(())
}

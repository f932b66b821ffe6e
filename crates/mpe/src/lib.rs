//! A faithful, fast Rust port of the Multi-agent Particle Environment (MPE).
//!
//! Twelve scenarios (the original code's nine and mpe2's `collect_treasure`, `simple_formation`,
//! `simple_line`), two flavours:
//! - [`Flavour::Mpe2`] (default): the maintained Farama `mpe2` 1.1.1 package (1.2.0 for its three
//!   scenarios of its own), through PettingZoo's parallel API — explicit Euler integration,
//!   `u_x = a[2] − a[1]`, role names, `max_cycles` truncation, PCG64 seeding identical to
//!   `reset(seed=…)`, float32 observations.
//! - [`Flavour::OpenAi`]: the original `openai/multiagent-particle-envs` code that the MADDPG and
//!   MADDPG-PC papers ran — velocity-first integration, `u_x = a[1] − a[2]`, shared (summed) rewards
//!   in the collaborative scenarios, squared distances where the original squares, `agent i` names,
//!   no step limit unless `max_cycles` is given. It has the nine original scenarios only.
//!
//! ```
//! use mpe::{Action, Env, Flavour};
//! let mut env = Env::from_args("simple_spread", Flavour::Mpe2, &[("N", "3"), ("continuous_actions", "true")]).unwrap();
//! let obs = env.reset(Some(42));
//! assert_eq!(obs.len(), 3);
//! let actions = vec![Action::Continuous(vec![0.0, 1.0, 0.0, 0.0, 0.0]); 3];
//! let out = env.step(&actions).unwrap();
//! assert_eq!(out.rewards.len(), 3);
//! ```
//!
//! Two Cargo features, both on by default, add weight the environment itself does not need:
//! `render` (the `render` module and `Env::render`, on tiny-skia, png and gif) and
//! `conformance` (the `conformance` module, which replays recorded JSON fixtures, on
//! serde_json). With `default-features = false` the crate depends on `thiserror` alone.

#[cfg(feature = "conformance")]
pub mod conformance;
mod env;
mod error;
#[cfg(feature = "render")]
pub mod render;
pub mod rng;
pub mod scenarios;
pub mod world;

pub use env::{Action, Env, EnvConfig, StepResult, StepStatus, WorldState};
pub use error::Error;
pub use scenarios::{
    Benchmark, BenchmarkValue, Goals, Indicators, Layout, Params, ScenarioKind, Sensing,
};

/// Which MPE implementation to reproduce.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Flavour {
    /// Farama's maintained `mpe2` package (PettingZoo parallel API).
    #[default]
    Mpe2,
    /// The original `openai/multiagent-particle-envs` code of the MADDPG paper.
    OpenAi,
}

impl Flavour {
    /// The flavour's name as used on the command line and in configs.
    pub fn name(self) -> &'static str {
        match self {
            Flavour::Mpe2 => "mpe2",
            Flavour::OpenAi => "openai",
        }
    }
}

impl std::str::FromStr for Flavour {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self, Error> {
        match s {
            "mpe2" => Ok(Flavour::Mpe2),
            "openai" => Ok(Flavour::OpenAi),
            other => Err(Error::UnknownFlavour(other.to_string())),
        }
    }
}

impl std::fmt::Display for Flavour {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// An observation or action space.
#[derive(Clone, Debug, PartialEq)]
pub enum Space {
    /// `Box(low, high, (dim,), float32)`.
    Box {
        /// Lower bound of every component.
        low: f32,
        /// Upper bound of every component.
        high: f32,
        /// Number of components.
        dim: usize,
    },
    /// `Discrete(n)`: an index in `0..n`.
    Discrete(usize),
}

impl Space {
    /// Number of f32 values this space takes in a flat buffer (1 for Discrete).
    pub fn flat_dim(&self) -> usize {
        match self {
            Space::Box { dim, .. } => *dim,
            Space::Discrete(_) => 1,
        }
    }
}

impl std::fmt::Display for Space {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Space::Box { low, high, dim } => write!(f, "Box({low}, {high}, ({dim},), float32)"),
            Space::Discrete(n) => write!(f, "Discrete({n})"),
        }
    }
}

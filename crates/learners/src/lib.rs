//! MADDPG-family learners: MADDPG, DDPG agents, MATD3 and MADDPG-PC as settings of one
//! learner, on a small MLP core (Linear/ReLU on flat buffers; matrix products by a hand-written
//! AVX-512 kernel, or by `gemm` where it does not apply) with Adam; update rounds run on any
//! number of threads with bit-identical results.
//!
//! ```no_run
//! use learners::{train, AgentSettings, Algorithm, Learner, Settings};
//! # fn env() -> mpe::Env { unimplemented!() }
//! // One algorithm for all agents, paper defaults otherwise:
//! let settings = Settings { seed: 1, ..Settings::with_algorithm("maddpg-3pc".parse::<Algorithm>()?) };
//! // Or per agent (e.g. two MADDPG-PC adversaries and a DDPG prey):
//! let mixed = Settings {
//!     agents: vec![AgentSettings::maddpg_pc(3), AgentSettings::maddpg_pc(3), AgentSettings::ddpg()],
//!     ..Settings::default()
//! };
//! let learner: Learner = Learner::new(&mixed, &[16, 16, 14], &[5, 5, 5])?;
//! // The training loop over any `MultiAgentEnv` (here the particle environment):
//! let (trained, episodes) = train(env(), &settings, Some(1), 8000)?;
//! # Ok::<(), learners::Error>(())
//! ```
//!
//! Three episodes of cooperative navigation, step by step:
//!
//! ```
//! use learners::{Algorithm, Settings, Trainer};
//! let env = mpe::Env::from_args("simple_spread", mpe::Flavour::OpenAi, &[]).unwrap();
//! let settings = Settings::with_algorithm("maddpg-3pc".parse::<Algorithm>().unwrap());
//! let mut trainer = Trainer::new(env, &settings, Some(1)).unwrap();
//! let mut returns = Vec::new();
//! trainer.run(3, |ep| returns.push(ep.total_return)).unwrap();
//! assert_eq!(returns.len(), 3);
//! ```
//!
//! The mathematics (`learner`, `critics`, `gumbel`, `noise`, `mlp`, `adam`) is written on
//! [`MatRef`] / [`MatMut`] views of the batch buffers; the machine-level code (SIMD loops,
//! fast `ln`/`exp`, the matrix product, prefetching) lives apart in one `kernels` module.
//! `docs/update-round.md` walks through one update round, equation by equation.

mod adam;
pub mod bench;
mod box_head;
mod critics;
mod diagnostics;
mod draws;
mod env;
mod error;
mod gumbel;
mod kernels;
mod learner;
mod linalg;
mod mlp;
mod mpe_env;
mod noise;
mod real;
mod replay;
mod rng;
mod settings;
mod train;

pub use critics::CriticSet;
pub use diagnostics::Diagnostics;
pub use env::{action_dims, action_kinds, obs_dims, ActionKind, Ending, EnvError, MultiAgentEnv};
pub use error::Error;
pub use learner::{AgentLosses, Learner, LearnerState};
pub use linalg::{MatMut, MatRef};
pub use mlp::{InputGrad, Mlp, MlpWork};
pub use real::Real;
pub use replay::{Replay, ReplayArrays, ReplayColumns};
pub use rng::Rng;
pub use settings::{
    AgentSettings, Algorithm, Combine, CriticInput, CriticLoss, NoiseGeometry, Settings, Smoothing,
    TargetInit,
};
pub use train::{train, EpisodeReport, Trainer};

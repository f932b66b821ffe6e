//! The harness of `pcmarl`: training runs on disk, checkpoints, configurations, experiment
//! grids, evaluation and benchmarks, as a library that the `pcmarl` binary dispatches to.
//!
//! - [`config`]: the one typed training configuration and its validator.
//! - [`run`]: a run directory — start, resume, the CSV log, checkpoints, the summary, the lock.
//! - [`grid`]: experiment files and grids of runs (`pcmarl reproduce`); [`slurm`]: the same
//!   grids as Slurm job arrays.
//! - [`evaluate`]: trained policies played again (`pcmarl eval`, `pcmarl render`).
//! - [`args`] and [`commands`]: the command line and one function per subcommand.

pub mod args;
pub mod bench_env;
pub mod checkpoint;
pub mod commands;
pub mod config;
pub mod evaluate;
pub mod grid;
pub mod memory;
pub mod run;
pub mod signals;
pub mod slurm;
pub mod tracked_env;
pub mod unbuffered;

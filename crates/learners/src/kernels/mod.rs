//! The machine-level half of the crate, kept apart from the mathematics: the rest of the
//! crate calls these functions and never shows SIMD, target features or prefetch hints.
//!
//! - [`simd`]: element-wise loops compiled three times, for the baseline target, AVX2 and
//!   AVX-512, chosen at run time (bias and ReLU, column sums, the softmax, Gumbel and
//!   Box–Muller transforms, clipped noise);
//! - [`fastmath`]: branch-free `ln`, `exp` and `cos`/`sin` for `f32` that vectorise;
//! - [`gemm`]: the one matrix product everything uses (one thread per call), with a
//!   column-major path for narrow outputs;
//! - [`panel`]: the hand-written AVX-512 (or AVX2) product of the hidden layers, with the
//!   bias, ReLU or ReLU mask fused in (the `gemm` crate does the rest);
//! - [`prefetch`]: cache hints for gathering scattered replay rows, and huge pages for the
//!   buffer;
//! - [`par`]: the split of a pass over a learner's threads, the same for any thread count;
//! - [`denormal`]: subnormal floats flushed to zero while an update round runs.

pub(crate) mod denormal;
pub(crate) mod fastmath;
pub(crate) mod gemm;
pub(crate) mod panel;
pub(crate) mod par;
pub(crate) mod prefetch;
pub(crate) mod simd;

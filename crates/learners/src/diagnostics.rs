//! What an agent's critic ensemble looked like in its last update (docs/algorithms.md,
//! section 9): the critics' losses, values and disagreement, the targets' spread, the TD error,
//! the gradient norms before clipping and the size of the smoothing noise.
//!
//! [`crate::Learner::set_diagnostics`] turns them on (they are off by default). They are sums
//! taken inside the passes of the update that compute the values anyway: each piece of rows
//! adds its rows into a slot of its own, and the slots are added in piece order afterwards, so
//! the diagnostics are bit-identical for any thread count (`kernels/par.rs`). They only read
//! what the update computes: the networks, the optimisers and the random stream are the same,
//! bit for bit, with diagnostics on or off.

/// One agent's diagnostics of one update: its last ([`crate::Learner::diagnostics`]).
///
/// Over the minibatch `b = 1 … B` and the critics `j = 1 … U`, with `Q_j = Q_j(x_b)` on the
/// critic inputs `x = (o, a)` before the critic step, `Q_mean = (1/U)·Σ_j Q_j`, and `y`, `y_j`
/// the shared and the private targets of [`crate::CriticSet::targets`]. A standard deviation
/// across the critics is the population one, `√((1/U)·Σ_j (v_j − v̄)²)` (0 for one critic);
/// over the batch likewise with `1/B`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Diagnostics {
    /// The agent's critic update these are of (1 for its first update; it counts on across a
    /// checkpoint and its resumption).
    pub update: u64,
    /// Each critic's own loss `L_j = mean_b (Q_j − t_j)²`, the term of critic j in the
    /// objective: `t_j = y_j` for `Combine::Mean`, `t_j = y` for `Combine::Min` (and U = 1,
    /// where `y_1 = y`).
    pub critic_losses: Vec<f64>,
    /// The shared loss `L_PC = mean_b (Q_mean − y)²` (with one critic, `L_1`).
    pub shared_loss: f64,
    /// `mean_b Q_j` for each critic.
    pub q_means: Vec<f64>,
    /// `mean_b Q_mean`.
    pub q_mean: f64,
    /// The critics' disagreement `mean_b std_j Q_j`.
    pub disagreement: f64,
    /// `mean_b y`.
    pub y_mean: f64,
    /// `std_b y`.
    pub y_std: f64,
    /// The spread of the private targets, `mean_b std_j y_j` (the target critics'
    /// disagreement on the next inputs, times `γ·(1 − done)`).
    pub yj_spread: f64,
    /// The mean absolute TD error `mean_b |y − Q_mean|`.
    pub td_abs: f64,
    /// The L2 norm of the critics' gradient before clipping, over every tensor of every
    /// critic: `√(Σ_j ‖∇_{θ_j}‖²)`.
    pub critic_grad_norm: f64,
    /// The L2 norm of the actor's gradient before clipping, over its tensors, when the actor
    /// updated (policy delay).
    pub actor_grad_norm: Option<f64>,
    /// The mean absolute target smoothing noise per entry of the smoothed target actions
    /// `ã'_k − a'_k` before any clamp to [0, 1]: `e = clip(σ·ε, −λ, λ)`, or `e − mean(e)` for
    /// the simplex geometry; when the agent smooths.
    pub smoothing_abs: Option<f64>,
}

/// The per-piece sums an update's critic pass adds up, one slot of [`Sums::len`] values per
/// piece of rows: fixed entries, then `(Q_j − t_j)²` and `Q_j` for each critic.
pub(crate) struct Sums;

impl Sums {
    /// `(Q_mean − y)²`.
    pub const SHARED: usize = 0;
    /// `Q_mean`.
    pub const Q_MEAN: usize = 1;
    /// `std_j Q_j`.
    pub const DISAGREEMENT: usize = 2;
    /// `|y − Q_mean|`.
    pub const TD_ABS: usize = 3;
    /// `std_j y_j`.
    pub const YJ_SPREAD: usize = 4;
    /// `|e|` over the smoothed entries of the piece's rows.
    pub const SMOOTHING: usize = 5;
    const FIXED: usize = 6;

    /// Values per slot for `u` critics.
    pub const fn len(u: usize) -> usize {
        Self::FIXED + 2 * u
    }

    /// `(Q_j − t_j)²`.
    pub const fn own_loss(j: usize) -> usize {
        Self::FIXED + j
    }

    /// `Q_j`, for `u` critics.
    pub const fn q(u: usize, j: usize) -> usize {
        Self::FIXED + u + j
    }
}

/// The population mean and standard deviation of `values` (two passes, in order).
pub(crate) fn mean_std(values: impl Iterator<Item = f64> + Clone) -> (f64, f64) {
    let (n, sum) = values
        .clone()
        .fold((0usize, 0.0), |(n, s), v| (n + 1, s + v));
    if n == 0 {
        return (0.0, 0.0);
    }
    let mean = sum / n as f64;
    let var = values.map(|v| (v - mean) * (v - mean)).sum::<f64>() / n as f64;
    (mean, var.sqrt())
}

//! An agent's U critics and their U targets as one unit: targets, the mixed loss and its
//! gradient, the actor's gradient through the critics, clipping, Adam and soft updates.

use std::ops::Range;
use std::sync::Mutex;

use crate::adam::{clip_tensor, soft_update, Adam};
use crate::diagnostics::{mean_std, Diagnostics, Sums};
use smallvec::SmallVec;

use crate::kernels::par;
use crate::linalg::{MatMut, MatRef};
use crate::mlp::{InputGrad, Mlp, MlpWork, NetPiece, NetPieces};
use crate::real::Real;
use crate::rng::Rng;
use crate::settings::{AgentSettings, Combine, TargetInit};

/// U critics `Q_1 … Q_U` (one Adam each) with targets `Q'_1 … Q'_U`, evaluated one by one on
/// a shared input matrix.
#[derive(Clone, Debug)]
pub struct CriticSet<T> {
    pub(crate) online: Vec<Mlp<T>>,
    pub(crate) target: Vec<Mlp<T>>,
    pub(crate) adam: Vec<Adam<T>>,
    pub(crate) grads: Vec<Vec<T>>,
    combine: Combine,
    phi: f64,
    /// `U` for [`CriticLoss::Sum`], 1 for [`CriticLoss::PerCritic`]: the factor on `φ·L_PC`.
    ///
    /// [`CriticLoss::Sum`]: crate::settings::CriticLoss::Sum
    /// [`CriticLoss::PerCritic`]: crate::settings::CriticLoss::PerCritic
    shared_scale: f64,
    works: Vec<MlpWork<T>>,
    target_works: Vec<MlpWork<T>>,
    y: Vec<T>,
    y_private: Vec<Vec<T>>,
    q_mean: Vec<T>,
    /// Each piece's share of the critic loss.
    loss_shares: Vec<f64>,
    /// Each critic's `‖∇‖²` before clipping, of the last critic step.
    grad_norms_sq: Vec<f64>,
    /// The diagnostics' per-piece sums and the last update's diagnostics, when on.
    diagnostics: Option<DiagnosticsWork>,
}

/// What [`Diagnostics`] are computed in: a slot of [`Sums`] per piece of rows.
#[derive(Clone, Debug)]
struct DiagnosticsWork {
    sums: Vec<f64>,
    last: Option<Diagnostics>,
}

/// Critics kept inline (without allocating) in a parallel pass over the critics of a set.
const INLINE: usize = 8;
/// A piece of rows of each of several networks ([`par::Each`]).
type Pieces<'a, T> = par::EachPart<NetPiece<'a, T>>;

/// Adam hyper-parameters shared by all networks.
#[derive(Clone, Copy, Debug)]
pub(crate) struct AdamConfig {
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
}

impl AdamConfig {
    pub fn build<T: Real>(&self, n: usize) -> Adam<T> {
        Adam {
            beta1: self.beta1,
            beta2: self.beta2,
            eps: self.eps,
            ..Adam::new(n, self.lr)
        }
    }
}

impl<T: Real> CriticSet<T> {
    /// `cfg.critics` critics of layer sizes `sizes` (output 1), for batches of up to `batch` rows.
    /// Draws, for each j in order, critic j then (if independent) target j.
    pub(crate) fn new(
        sizes: &[usize],
        cfg: &AgentSettings,
        init: TargetInit,
        adam: AdamConfig,
        batch: usize,
        rng: &mut Rng,
    ) -> Self {
        let (u, combine, phi) = (cfg.critics, cfg.combine, cfg.phi);
        let mut online = Vec::with_capacity(u);
        let mut target = Vec::with_capacity(u);
        for _ in 0..u {
            let q = Mlp::glorot(sizes, rng);
            target.push(match init {
                TargetInit::Independent => Mlp::glorot(sizes, rng),
                TargetInit::Copy => q.clone(),
            });
            online.push(q);
        }
        let n = online[0].params().len();
        CriticSet {
            adam: (0..u).map(|_| adam.build(n)).collect(),
            grads: vec![vec![T::ZERO; n]; u],
            works: online.iter().map(|q| q.work(batch)).collect(),
            target_works: target.iter().map(|q| q.work(batch)).collect(),
            online,
            target,
            combine,
            phi,
            shared_scale: match cfg.critic_loss {
                crate::settings::CriticLoss::PerCritic => 1.0,
                crate::settings::CriticLoss::Sum => u as f64,
            },
            y: vec![T::ZERO; batch],
            y_private: vec![vec![T::ZERO; batch]; u],
            q_mean: vec![T::ZERO; batch],
            loss_shares: vec![0.0; batch.div_ceil(par::ROW_CHUNK)],
            grad_norms_sq: vec![0.0; u],
            diagnostics: None,
        }
    }

    /// Turns the diagnostics of the updates on or off (off: no diagnostics kept).
    pub(crate) fn set_diagnostics(&mut self, on: bool) {
        match (on, &self.diagnostics) {
            (true, None) => {
                let pieces = self.y.len().div_ceil(par::ROW_CHUNK);
                self.diagnostics = Some(DiagnosticsWork {
                    sums: vec![0.0; pieces * Sums::len(self.len())],
                    last: None,
                });
            }
            (false, _) => self.diagnostics = None,
            (true, Some(_)) => {}
        }
    }

    /// The diagnostics of the last update, when they are on and an update ran since.
    pub(crate) fn diagnostics(&self) -> Option<&Diagnostics> {
        self.diagnostics.as_ref().and_then(|d| d.last.as_ref())
    }

    /// The same, to add what the actor step computes.
    pub(crate) fn diagnostics_mut(&mut self) -> Option<&mut Diagnostics> {
        self.diagnostics.as_mut().and_then(|d| d.last.as_mut())
    }

    /// After the critic step of update number `update` on `rows` rows: the diagnostics from
    /// the pieces' sums of its [`CriticPass`] (added in piece order), the targets and the
    /// gradient norms; `smoothed` entries of target actions took smoothing noise. Nothing when
    /// the diagnostics are off.
    pub(crate) fn record_diagnostics(&mut self, rows: usize, update: u64, smoothed: Option<usize>) {
        let u = self.len();
        let Some(work) = &mut self.diagnostics else {
            return;
        };
        let width = Sums::len(u);
        let pieces = rows.div_ceil(par::ROW_CHUNK);
        let total = |k: usize| -> f64 {
            work.sums[..pieces * width]
                .chunks_exact(width)
                .map(|slot| slot[k])
                .sum()
        };
        let inv_b = 1.0 / rows as f64;
        let (y_mean, y_std) = mean_std(self.y[..rows].iter().map(|v| v.to_f64()));
        let grad_sq: f64 = self.grad_norms_sq.iter().sum();
        // The per-critic vectors of the last diagnostics, refilled (no allocation per update).
        let (mut critic_losses, mut q_means) = work
            .last
            .take()
            .map_or_else(Default::default, |d| (d.critic_losses, d.q_means));
        critic_losses.clear();
        critic_losses.extend((0..u).map(|j| total(Sums::own_loss(j)) * inv_b));
        q_means.clear();
        q_means.extend((0..u).map(|j| total(Sums::q(u, j)) * inv_b));
        work.last = Some(Diagnostics {
            update,
            critic_losses,
            shared_loss: total(Sums::SHARED) * inv_b,
            q_means,
            q_mean: total(Sums::Q_MEAN) * inv_b,
            disagreement: total(Sums::DISAGREEMENT) * inv_b,
            y_mean,
            y_std,
            yj_spread: total(Sums::YJ_SPREAD) * inv_b,
            td_abs: total(Sums::TD_ABS) * inv_b,
            critic_grad_norm: grad_sq.sqrt(),
            actor_grad_norm: None,
            smoothing_abs: smoothed.map(|n| total(Sums::SMOOTHING) / n.max(1) as f64),
        });
    }

    /// Number of critics U.
    pub fn len(&self) -> usize {
        self.online.len()
    }

    /// Critic `j`.
    pub fn online(&self, j: usize) -> &Mlp<T> {
        &self.online[j]
    }

    /// Target critic `j`.
    pub fn target(&self, j: usize) -> &Mlp<T> {
        &self.target[j]
    }

    /// Always false (U ≥ 1).
    pub fn is_empty(&self) -> bool {
        self.online.is_empty()
    }

    /// Shared target `y` and private targets `y_j` of the last update (its step 3).
    pub fn targets(&self, rows: usize) -> (&[T], Vec<&[T]>) {
        (
            &self.y[..rows],
            self.y_private.iter().map(|v| &v[..rows]).collect(),
        )
    }

    /// Targets on the next inputs `x′ = (o′, a′)`: the shared `y = r + disc·Q′_comb(x′)` and
    /// the private `y_j = r + disc·Q′_j(x′)`, with `disc = γ·(1 − done)` per row and `Q′_comb`
    /// the mean (MADDPG-PC) or the minimum (MATD3) of the U target critics; with `loss`, also
    /// the critic objective and its gradient on the inputs `x = (o, a)` of the same rows.
    /// Cut into the pieces of a parallel pass over `rows` rows ([`CriticPiece::targets`],
    /// then [`CriticPiece::loss`] on the same piece); [`CriticSet::finish_loss`] after it.
    pub(crate) fn target_pass(&mut self, rows: usize, loss: bool) -> CriticPass<'_, T> {
        let u = self.len();
        if loss {
            crate::mlp::transpose_all(self.online.iter().zip(self.works.iter_mut()));
        }
        let CriticSet {
            online,
            target,
            works,
            target_works,
            y,
            y_private,
            q_mean,
            loss_shares,
            combine,
            phi,
            shared_scale,
            diagnostics,
            ..
        } = self;
        let pieces = rows.div_ceil(par::ROW_CHUNK);
        let diagnosing = loss && diagnostics.is_some();
        let loss = loss.then(|| {
            (
                online
                    .iter()
                    .zip(works.iter_mut())
                    .map(|(q, w)| q.pieces(w, rows, true, true))
                    .collect(),
                par::RowPieces::new(q_mean, rows, 1),
                par::Slots::new(&mut loss_shares[..], 1, pieces),
                diagnostics
                    .as_mut()
                    .map(|d| par::Slots::new(&mut d.sums, Sums::len(u), pieces)),
            )
        });
        CriticPass {
            fields: (
                target
                    .iter()
                    .zip(target_works.iter_mut())
                    .map(|(q, w)| q.pieces(w, rows, false, false))
                    .collect(),
                par::RowPieces::new(y, rows, 1),
                y_private
                    .iter_mut()
                    .map(|v| par::RowPieces::new(v, rows, 1))
                    .collect(),
                loss,
            ),
            combine: *combine,
            inv_u: T::from_f64(1.0 / u as f64),
            weights: LossWeights::new(rows, u, *phi, *shared_scale, *combine),
            diagnosing,
        }
    }

    /// After the parallel pass of a [`CriticSet::target_pass`] with `loss` on `rows` rows:
    /// each critic's gradient from the pieces' shares, and the objective (the pieces' losses
    /// added in piece order).
    pub(crate) fn finish_loss(&mut self, rows: usize) -> f64 {
        crate::mlp::finish_all(
            rows,
            self.works
                .iter()
                .zip(self.grads.iter_mut())
                .map(|(w, g)| (w, &mut g[..])),
        );
        self.loss_shares[..rows.div_ceil(par::ROW_CHUNK)]
            .iter()
            .sum()
    }

    /// The critic objective on `inputs` (`x = (o, a)`) and its gradient (into the per-critic
    /// gradient buffers), with the targets of the last [`CriticSet::target_pass`]: one
    /// parallel pass of [`CriticPiece::loss`].
    #[cfg(test)]
    pub(crate) fn loss_and_grad(&mut self, inputs: MatRef<'_, T>) -> f64 {
        let rows = inputs.rows();
        par::for_each(self.target_pass(rows, true), |p, mut piece| {
            let first = p * par::ROW_CHUNK;
            piece.loss(inputs.row_band(first, piece.rows()), 0.0);
        });
        self.finish_loss(rows)
    }
}

impl<T: Real> CriticSet<T> {
    /// How many critics the actor ascends: all (`Q_mean`) or the first (MATD3's `Q_1`).
    fn ascended(&self) -> usize {
        match self.combine {
            Combine::Mean => self.len(),
            Combine::Min => 1,
        }
    }

    /// The critics [`CriticSet::ascent`] back-propagates through, with their workspaces (for
    /// [`crate::mlp::transpose_all`]).
    pub(crate) fn ascended_nets(&mut self) -> impl Iterator<Item = (&Mlp<T>, &mut MlpWork<T>)> {
        let ascended = self.ascended();
        self.online.iter().zip(self.works.iter_mut()).take(ascended)
    }

    /// For the actor loss: the critics the actor ascends (all U for Mean, `Q_1` for Min), cut
    /// into the pieces of a parallel pass over `rows` rows ([`AscentPiece`]).
    pub(crate) fn ascent(&mut self, rows: usize) -> Ascent<'_, T> {
        let ascended = self.ascended();
        let nets = self
            .online
            .iter()
            .zip(self.works.iter_mut())
            .take(ascended)
            .map(|(q, w)| q.pieces(w, rows, true, false))
            .collect();
        Ascent {
            nets,
            dq: T::from_f64(-1.0 / (rows as f64 * ascended as f64)),
        }
    }

    /// `mean_b Q` of the critics ascended on `rows` rows, from the pieces' sums of Q
    /// ([`AscentPiece::q_and_action_grad`]), added in piece order.
    pub(crate) fn ascent_mean(&self, rows: usize, sums: impl Iterator<Item = f64>) -> f64 {
        sums.sum::<f64>() * (1.0 / (rows as f64 * self.ascended() as f64))
    }

    /// Clips each gradient tensor to L2 norm `clip` and takes one Adam step per critic, and
    /// runs `beside` (an independent task): one parallel call whose pieces are `beside` and
    /// each critic's step, so that U critics' steps spread over the team (a critic's step is
    /// the same whichever thread takes it). Keeps each critic's `‖∇‖²` before clipping (the
    /// sum of its tensors', which the clipping computes).
    pub(crate) fn apply_grads(&mut self, clip: f64, beside: impl FnOnce() + Send) {
        type Step<'a, T> =
            Mutex<Option<(&'a mut Mlp<T>, &'a mut Vec<T>, &'a mut Adam<T>, &'a mut f64)>>;
        let steps: SmallVec<[Step<'_, T>; INLINE]> = self
            .online
            .iter_mut()
            .zip(&mut self.grads)
            .zip(&mut self.adam)
            .zip(&mut self.grad_norms_sq)
            .map(|(((q, g), adam), norm_sq)| Mutex::new(Some((q, g, adam, norm_sq))))
            .collect();
        let beside = Mutex::new(Some(beside));
        par::for_each_piece(steps.len() + 1, &|i| {
            if i == 0 {
                if let Some(f) = par::take_once(&beside) {
                    f();
                }
            } else if let Some((q, g, adam, norm_sq)) = par::take_once(&steps[i - 1]) {
                *norm_sq = 0.0;
                q.for_each_range(|r| *norm_sq += clip_tensor(g, r, clip));
                adam.step(q.params_mut(), g);
            }
        });
    }

    /// Soft update of every target critic toward its critic.
    pub(crate) fn soft_update(&mut self, tau: f64) {
        for (t, q) in self.target.iter_mut().zip(&self.online) {
            soft_update(t.params_mut(), q.params(), tau);
        }
    }
}

/// The critics an actor ascends, in pieces of rows ([`CriticSet::ascent`]).
pub(crate) struct Ascent<'w, T> {
    nets: par::Each<NetPieces<'w, T>>,
    /// d(−mean Q)/dQ for each row and critic.
    dq: T,
}

/// One piece of rows of an [`Ascent`].
pub(crate) struct AscentPiece<'p, T> {
    nets: Pieces<'p, T>,
    dq: T,
}

impl<'p, T: Real> par::Part<'p> for Ascent<'_, T> {
    type Out = AscentPiece<'p, T>;
}

impl<'w, T: Real> par::Compose for Ascent<'w, T> {
    type Fields = par::Each<NetPieces<'w, T>>;

    fn fields(&self) -> &Self::Fields {
        &self.nets
    }

    fn compose<'p>(&'p self, nets: par::PartOf<'p, Self::Fields>) -> AscentPiece<'p, T> {
        AscentPiece { nets, dq: self.dq }
    }
}

impl<T: Real> AscentPiece<'_, T> {
    /// Evaluates the critics on the piece's rows `x` and writes `∇ₐ(−mean_b Q)` for the input
    /// columns `action` into `da` (its rows × `action.len()`); returns the sum of Q over these
    /// rows and the critics.
    pub(crate) fn q_and_action_grad(
        &mut self,
        x: MatRef<'_, T>,
        action: Range<usize>,
        mut da: MatMut<'_, T>,
    ) -> f64 {
        let mut q_sum = 0.0;
        for (j, piece) in self.nets.iter_mut().enumerate() {
            piece.forward_band(x);
            let (q, out_grad) = piece.output_and_out_grad();
            q_sum += q.iter().map(|v| v.to_f64()).sum::<f64>();
            out_grad.fill(self.dq);
            piece.backward_band(
                x,
                Some(InputGrad {
                    out: da.rb_mut(),
                    cols: action.clone(),
                    accumulate: j > 0,
                }),
            );
        }
        q_sum
    }
}

/// The weights of the critic objective's terms for a batch of `rows` rows and U critics.
#[derive(Clone, Copy)]
pub(crate) struct LossWeights<T> {
    inv_b: f64,
    two_over_b: T,
    inv_u: T,
    phi: f64,
    /// φ per critic, or φ·U for one summed objective: the factor on `L_PC`.
    shared: f64,
    /// d L_PC / d Q_j = 2/(B·U)·(Q_mean − y), times `shared`.
    pc_weight: T,
    /// d L_j / d Q_j = 2/B·(Q_j − y_j), times 1 − φ.
    own_weight: T,
    /// One target for every critic (U = 1, or MATD3's minimum).
    single: bool,
}

impl<T: Real> LossWeights<T> {
    fn new(rows: usize, u: usize, phi: f64, shared_scale: f64, combine: Combine) -> Self {
        let inv_b = 1.0 / rows as f64;
        let shared = phi * shared_scale;
        LossWeights {
            inv_b,
            two_over_b: T::from_f64(2.0 * inv_b),
            inv_u: T::from_f64(1.0 / u as f64),
            phi,
            shared,
            pc_weight: T::from_f64(shared * 2.0 * inv_b / u as f64),
            own_weight: T::from_f64((1.0 - phi) * 2.0 * inv_b),
            single: u == 1 || combine == Combine::Min,
        }
    }
}

/// A critic set's targets and, with the loss, its objective and gradient, in pieces of rows
/// ([`CriticSet::target_pass`]).
pub(crate) struct CriticPass<'w, T> {
    fields: CriticFields<'w, T>,
    combine: Combine,
    inv_u: T,
    weights: LossWeights<T>,
    diagnosing: bool,
}

/// The parts of a [`CriticPass`]: the target critics' pieces, the rows of `y` and of each
/// `y_j`, and, with the loss, the critics' pieces, the rows of `Q_mean`, the slot of the
/// piece's loss and that of its diagnostics' sums.
type CriticFields<'w, T> = (
    par::Each<NetPieces<'w, T>>,
    par::RowPieces<'w, T>,
    par::Each<par::RowPieces<'w, T>>,
    Option<LossFields<'w, T>>,
);

type LossFields<'w, T> = (
    par::Each<NetPieces<'w, T>>,
    par::RowPieces<'w, T>,
    par::Slots<'w, f64>,
    Option<par::Slots<'w, f64>>,
);

impl<T> CriticPass<'_, T> {
    /// Whether the pieces add up diagnostics ([`CriticPiece::loss`]'s `smoothed`).
    pub(crate) fn diagnosing(&self) -> bool {
        self.diagnosing
    }
}

impl<'p, T: Real> par::Part<'p> for CriticPass<'_, T> {
    type Out = CriticPiece<'p, T>;
}

impl<'w, T: Real> par::Compose for CriticPass<'w, T> {
    type Fields = CriticFields<'w, T>;

    fn fields(&self) -> &Self::Fields {
        &self.fields
    }

    fn compose<'p>(
        &'p self,
        (targets, (_, y), y_private, loss): par::PartOf<'p, Self::Fields>,
    ) -> CriticPiece<'p, T> {
        CriticPiece {
            targets,
            y,
            y_private: y_private.into_iter().map(|(_, y_j)| y_j).collect(),
            combine: self.combine,
            inv_u: self.inv_u,
            loss: loss.map(|(nets, (_, q_mean), loss, sums)| LossPiece {
                nets,
                q_mean,
                loss: &mut loss[0],
                sums,
                weights: &self.weights,
            }),
        }
    }
}

/// One piece of rows of a [`CriticPass`].
pub(crate) struct CriticPiece<'p, T> {
    targets: Pieces<'p, T>,
    y: &'p mut [T],
    y_private: par::EachPart<&'p mut [T]>,
    combine: Combine,
    inv_u: T,
    loss: Option<LossPiece<'p, T>>,
}

/// The loss's part of a [`CriticPiece`].
struct LossPiece<'p, T> {
    nets: Pieces<'p, T>,
    q_mean: &'p mut [T],
    loss: &'p mut f64,
    sums: Option<&'p mut [f64]>,
    weights: &'p LossWeights<T>,
}

impl<T: Real> CriticPiece<'_, T> {
    /// The piece's number of rows.
    #[cfg(test)]
    pub(crate) fn rows(&self) -> usize {
        self.y.len()
    }

    /// Step 3 on the piece's rows: `x_next` through every target critic, then `y` and `y_j`
    /// from the rewards and discounts of these rows.
    pub(crate) fn targets(&mut self, x_next: MatRef<'_, T>, reward: &[T], discount: &[T]) {
        let u = self.targets.len();
        let n = self.y.len();
        assert!(x_next.rows() == n && reward.len() == n && discount.len() == n);
        for piece in &mut self.targets {
            piece.forward_band(x_next);
        }
        let pieces = &self.targets;
        let q = |j: usize, b: usize| pieces[j].output()[b];
        for b in 0..n {
            let q_next_combined = match self.combine {
                Combine::Mean if u == 1 => q(0, b),
                Combine::Mean => (0..u).fold(T::ZERO, |s, j| s + q(j, b)) * self.inv_u,
                Combine::Min => (1..u).fold(q(0, b), |m, j| m.min(q(j, b))),
            };
            self.y[b] = reward[b] + discount[b] * q_next_combined;
        }
        for (j, y_j) in self.y_private.iter_mut().enumerate() {
            for b in 0..n {
                y_j[b] = reward[b] + discount[b] * q(j, b);
            }
        }
    }

    /// Step 4 on the piece's rows `x` of the inputs (after [`CriticPiece::targets`]): through
    /// every critic, their errors against the targets, and back to the piece's share of each
    /// critic's gradient; with the diagnostics on, also the piece's sums of them, `smoothed`
    /// (the sum of `|e|` over the smoothing noise of its rows' target actions) among them.
    pub(crate) fn loss(&mut self, x: MatRef<'_, T>, smoothed: f64) {
        let CriticPiece {
            y, y_private, loss, ..
        } = self;
        let (y, y_private) = (&**y, &y_private[..]);
        let piece = loss.as_mut().expect("a pass with the loss");
        let single = piece.weights.single;
        assert_eq!(x.rows(), y.len());
        for net in piece.nets.iter_mut() {
            net.forward_band(x);
        }
        if let Some(slot) = piece.sums.as_deref_mut() {
            let y_private: par::EachPart<&[T]> = y_private.iter().map(|y_j| &**y_j).collect();
            add_sums(slot, &piece.nets, y, &y_private, single, smoothed);
        }
        *piece.loss = match single {
            true => errors_against(&mut piece.nets, y, piece.weights),
            false => pc_errors(&mut piece.nets, piece.q_mean, y, y_private, piece.weights),
        };
        for net in piece.nets.iter_mut() {
            net.backward_band(x, None);
        }
    }
}

/// With one target for every critic: each critic's `mean (Q_j − y)²` over the piece's rows
/// (the rows' share of the objective, returned) and its gradient `2/B·(Q_j − y)` into each
/// critic's output gradient.
pub(crate) fn errors_against<T: Real>(
    nets: &mut [NetPiece<'_, T>],
    y: &[T],
    w: &LossWeights<T>,
) -> f64 {
    let mut loss = 0.0;
    for net in nets {
        let (q, dq) = net.output_and_out_grad();
        for b in 0..y.len() {
            let error = q[b] - y[b];
            loss += error.to_f64() * error.to_f64() * w.inv_b;
            dq[b] = w.two_over_b * error;
        }
    }
    loss
}

/// The parallel critics' objective on the piece's rows, `φ·L_PC + (1 − φ)·Σ_j L_j` (the rows'
/// share, returned), with `Q_mean` into `q_mean` and the gradient with respect to each `Q_j`,
/// `2φ/(B·U)·(Q_mean − y) + 2(1 − φ)/B·(Q_j − y_j)`, into each critic's output gradient.
pub(crate) fn pc_errors<T: Real>(
    nets: &mut [NetPiece<'_, T>],
    q_mean: &mut [T],
    y: &[T],
    y_private: &[&mut [T]],
    w: &LossWeights<T>,
) -> f64 {
    let n = y.len();
    // Q_mean = (Q_1 + … + Q_U) · (1/U), summed in critic order.
    for (b, m) in q_mean.iter_mut().enumerate() {
        *m = nets.iter().fold(T::ZERO, |s, net| s + net.output()[b]) * w.inv_u;
    }
    let mut loss = 0.0;
    for b in 0..n {
        let error = (q_mean[b] - y[b]).to_f64();
        loss += w.shared * error * error * w.inv_b;
    }
    for (net, y_j) in nets.iter_mut().zip(y_private) {
        let (q, dq) = net.output_and_out_grad();
        for b in 0..n {
            let error = q[b] - y_j[b];
            loss += (1.0 - w.phi) * error.to_f64() * error.to_f64() * w.inv_b;
            dq[b] = w.pc_weight * (q_mean[b] - y[b]) + w.own_weight * error;
        }
    }
    loss
}

/// The diagnostics' sums ([`Sums`]) over the `n` rows of one piece into its `slot`: the
/// critics' outputs on the piece's rows, its targets `y` and `y_private`, whether every critic
/// has the target `y` (`single`), and the piece's sum of `|e|` of the smoothing noise.
fn add_sums<T: Real>(
    slot: &mut [f64],
    pieces: &[NetPiece<'_, T>],
    y: &[T],
    y_private: &[&[T]],
    single: bool,
    smoothed: f64,
) {
    let u = pieces.len();
    let inv_u = 1.0 / u as f64;
    slot.fill(0.0);
    slot[Sums::SMOOTHING] = smoothed;
    for (b, &y_b) in y.iter().enumerate() {
        let y_b = y_b.to_f64();
        let q = |j: usize| pieces[j].output()[b].to_f64();
        let q_mean = (0..u).map(q).sum::<f64>() * inv_u;
        let q_var = (0..u).map(|j| (q(j) - q_mean).powi(2)).sum::<f64>() * inv_u;
        let y_j = |j: usize| y_private[j][b].to_f64();
        let y_j_mean = (0..u).map(y_j).sum::<f64>() * inv_u;
        let y_j_var = (0..u).map(|j| (y_j(j) - y_j_mean).powi(2)).sum::<f64>() * inv_u;
        slot[Sums::SHARED] += (q_mean - y_b).powi(2);
        slot[Sums::Q_MEAN] += q_mean;
        slot[Sums::DISAGREEMENT] += q_var.sqrt();
        slot[Sums::TD_ABS] += (y_b - q_mean).abs();
        slot[Sums::YJ_SPREAD] += y_j_var.sqrt();
        for j in 0..u {
            let t_j = if single { y_b } else { y_j(j) };
            slot[Sums::own_loss(j)] += (q(j) - t_j).powi(2);
            slot[Sums::q(u, j)] += q(j);
        }
    }
}

//! An agent's U critics and their U targets as one unit: targets, the mixed loss and its
//! gradient, the actor's gradient through the critics, clipping, Adam and soft updates.

use std::ops::Range;

use crate::adam::{clip_tensor, soft_update, Adam};
use crate::linalg::{MatMut, MatRef};
use crate::mlp::{InputGrad, Mlp, MlpWork};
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
    shared_scale: f64,
    works: Vec<MlpWork<T>>,
    target_works: Vec<MlpWork<T>>,
    y: Vec<T>,
    y_private: Vec<Vec<T>>,
    q_mean: Vec<T>,
}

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
        }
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
    /// the mean (MADDPG-PC) or the minimum (MATD3) of the U target critics.
    pub(crate) fn compute_targets(
        &mut self,
        next_inputs: MatRef<'_, T>,
        reward: &[T],
        discount: &[T],
    ) {
        let rows = next_inputs.rows();
        let u = self.len();
        for j in 0..u {
            let q_next = self.target[j].forward(next_inputs, &mut self.target_works[j]);
            self.y_private[j][..rows].copy_from_slice(q_next.as_slice());
        }
        let inv_u = T::from_f64(1.0 / u as f64);
        for b in 0..rows {
            let q_next_combined = match self.combine {
                Combine::Mean if u == 1 => self.y_private[0][b],
                Combine::Mean => {
                    let sum = self.y_private.iter().fold(T::ZERO, |s, q| s + q[b]);
                    sum * inv_u
                }
                Combine::Min => self
                    .y_private
                    .iter()
                    .skip(1)
                    .fold(self.y_private[0][b], |m, q| m.min(q[b])),
            };
            self.y[b] = reward[b] + discount[b] * q_next_combined;
            for y_j in &mut self.y_private {
                y_j[b] = reward[b] + discount[b] * y_j[b];
            }
        }
    }

    /// The critic objective on `inputs` (`x = (o, a)`) and its gradient (into the per-critic
    /// gradient buffers). Mean: `φ·L_PC + (1−φ)·Σ_j L_j` with `L_PC = mean (Q_mean − y)²` and
    /// `L_j = mean (Q_j − y_j)²`; Min: `Σ_j mean (Q_j − y)²`; with U = 1 both are
    /// `mean (Q − y)²`.
    pub(crate) fn loss_and_grad(&mut self, inputs: MatRef<'_, T>) -> f64 {
        let rows = inputs.rows();
        let u = self.len();
        for j in 0..u {
            self.online[j].forward(inputs, &mut self.works[j]);
        }
        let inv_b = 1.0 / rows as f64;
        let two_over_b = T::from_f64(2.0 * inv_b);
        let mut loss = 0.0;
        if u == 1 || self.combine == Combine::Min {
            for work in &mut self.works {
                let (q, dq) = work.output_and_out_grad(rows);
                let (q, dq) = (q.as_slice(), dq.into_slice());
                for b in 0..rows {
                    let error = q[b] - self.y[b];
                    loss += error.to_f64() * error.to_f64() * inv_b;
                    dq[b] = two_over_b * error;
                }
            }
        } else {
            // Q_mean = (Q_1 + … + Q_U) · (1/U), summed in critic order.
            let inv_u = T::from_f64(1.0 / u as f64);
            let q_mean = &mut self.q_mean[..rows];
            q_mean.fill(T::ZERO);
            for work in &self.works {
                for (m, &q) in q_mean.iter_mut().zip(work.output(rows).as_slice()) {
                    *m += q;
                }
            }
            for m in q_mean.iter_mut() {
                *m *= inv_u;
            }
            let phi = self.phi;
            let shared = phi * self.shared_scale;
            // d L_PC / d Q_j = 2/(B·U)·(Q_mean − y); d L_j / d Q_j = 2/B·(Q_j − y_j); the shared
            // term carries φ (per critic) or φ·U (one summed objective).
            let pc_weight = T::from_f64(shared * 2.0 * inv_b / u as f64);
            let own_weight = T::from_f64((1.0 - phi) * 2.0 * inv_b);
            for b in 0..rows {
                let error = (self.q_mean[b] - self.y[b]).to_f64();
                loss += shared * error * error * inv_b;
            }
            for (work, y_j) in self.works.iter_mut().zip(&self.y_private) {
                let (q, dq) = work.output_and_out_grad(rows);
                let (q, dq) = (q.as_slice(), dq.into_slice());
                for b in 0..rows {
                    let error = q[b] - y_j[b];
                    loss += (1.0 - phi) * error.to_f64() * error.to_f64() * inv_b;
                    dq[b] = pc_weight * (self.q_mean[b] - self.y[b]) + own_weight * error;
                }
            }
        }
        for j in 0..u {
            self.online[j].backward(inputs, &mut self.works[j], Some(&mut self.grads[j]), None);
        }
        loss
    }
}

impl<T: Real> CriticSet<T> {
    /// For the actor loss: evaluates the critics the actor ascends (all U for Mean, `Q_1` for
    /// Min) on `inputs`, and writes `∇ₐ(−mean_b Q)` for the input columns `action` into `da`
    /// (`rows × action.len()`). Returns `mean_b Q` of the combination.
    pub(crate) fn actor_grad(
        &mut self,
        inputs: MatRef<'_, T>,
        action: Range<usize>,
        mut da: MatMut<'_, T>,
    ) -> f64 {
        let rows = inputs.rows();
        let ascended = match self.combine {
            Combine::Mean => self.len(),
            Combine::Min => 1,
        };
        let dq = T::from_f64(-1.0 / (rows as f64 * ascended as f64));
        let mut q_sum = 0.0;
        for j in 0..ascended {
            self.online[j].forward(inputs, &mut self.works[j]);
            let (q, out_grad) = self.works[j].output_and_out_grad(rows);
            q_sum += q.as_slice().iter().map(|v| v.to_f64()).sum::<f64>();
            out_grad.into_slice().fill(dq);
            self.online[j].backward(
                inputs,
                &mut self.works[j],
                None,
                Some(InputGrad {
                    out: da.rb_mut(),
                    cols: action.clone(),
                    accumulate: j > 0,
                }),
            );
        }
        q_sum / (rows as f64 * ascended as f64)
    }

    /// Clips each gradient tensor to L2 norm `clip` and takes one Adam step per critic.
    pub(crate) fn apply_grads(&mut self, clip: f64) {
        for ((q, g), adam) in self
            .online
            .iter_mut()
            .zip(&mut self.grads)
            .zip(&mut self.adam)
        {
            q.for_each_range(|r| clip_tensor(g, r, clip));
            adam.step(q.params_mut(), g);
        }
    }

    /// Soft update of every target critic toward its critic.
    pub(crate) fn soft_update(&mut self, tau: f64) {
        for (t, q) in self.target.iter_mut().zip(&self.online) {
            soft_update(t.params_mut(), q.params(), tau);
        }
    }
}

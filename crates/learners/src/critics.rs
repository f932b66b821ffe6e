//! An agent's U critics and their U targets as one unit: targets, the mixed loss and its
//! gradient, the actor's gradient through the critics, clipping, Adam and soft updates.

use std::ops::Range;

use crate::adam::{clip_tensor, soft_update, Adam};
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

    /// Shared target `y` and private targets `y_j` of the last `compute_targets`.
    pub fn targets(&self, rows: usize) -> (&[T], Vec<&[T]>) {
        (
            &self.y[..rows],
            self.y_private.iter().map(|v| &v[..rows]).collect(),
        )
    }

    /// `y = r + disc·Q'_comb(x')` and `y_j = r + disc·Q'_j(x')` where `disc = γ·(1 − done)`.
    pub(crate) fn compute_targets(
        &mut self,
        x_next: &[T],
        ld: usize,
        rows: usize,
        r: &[T],
        disc: &[T],
    ) {
        let u = self.len();
        for j in 0..u {
            let q = self.target[j].forward(x_next, ld, rows, &mut self.target_works[j]);
            self.y_private[j][..rows].copy_from_slice(&q[..rows]);
        }
        let inv_u = T::from_f64(1.0 / u as f64);
        for b in 0..rows {
            let comb = match self.combine {
                Combine::Mean if u == 1 => self.y_private[0][b],
                Combine::Mean => {
                    let s = self.y_private.iter().fold(T::ZERO, |s, q| s + q[b]);
                    s * inv_u
                }
                Combine::Min => self
                    .y_private
                    .iter()
                    .skip(1)
                    .fold(self.y_private[0][b], |m, q| m.min(q[b])),
            };
            self.y[b] = r[b] + disc[b] * comb;
            for yj in &mut self.y_private {
                yj[b] = r[b] + disc[b] * yj[b];
            }
        }
    }

    /// The critic objective on input `x` and its gradient (into the per-critic gradient
    /// buffers). Mean: `φ·L_PC + (1−φ)·Σ_j L_j`; Min: `Σ_j mean (Q_j − y)²`; with U = 1 both
    /// are `mean (Q − y)²`.
    pub(crate) fn loss_and_grad(&mut self, x: &[T], ld: usize, rows: usize) -> f64 {
        let u = self.len();
        for j in 0..u {
            self.online[j].forward(x, ld, rows, &mut self.works[j]);
        }
        let inv_b = 1.0 / rows as f64;
        let two_b = T::from_f64(2.0 * inv_b);
        let mut loss = 0.0;
        if u == 1 || self.combine == Combine::Min {
            for w in &mut self.works {
                let (q, delta) = w.output_and_out_grad(rows);
                for b in 0..rows {
                    let e = q[b] - self.y[b];
                    loss += e.to_f64() * e.to_f64() * inv_b;
                    delta[b] = two_b * e;
                }
            }
        } else {
            let inv_u = T::from_f64(1.0 / u as f64);
            for b in 0..rows {
                let s = self
                    .works
                    .iter()
                    .fold(T::ZERO, |s, w| s + w.output(rows)[b]);
                self.q_mean[b] = s * inv_u;
            }
            let phi = self.phi;
            let g_pc = T::from_f64(phi * 2.0 * inv_b / u as f64);
            let g_own = T::from_f64((1.0 - phi) * 2.0 * inv_b);
            for b in 0..rows {
                let e = (self.q_mean[b] - self.y[b]).to_f64();
                loss += phi * e * e * inv_b;
            }
            for (w, yj) in self.works.iter_mut().zip(&self.y_private) {
                let (q, delta) = w.output_and_out_grad(rows);
                for b in 0..rows {
                    let e = q[b] - yj[b];
                    loss += (1.0 - phi) * e.to_f64() * e.to_f64() * inv_b;
                    delta[b] = g_pc * (self.q_mean[b] - self.y[b]) + g_own * e;
                }
            }
        }
        for j in 0..u {
            self.online[j].backward(
                x,
                ld,
                rows,
                &mut self.works[j],
                Some(&mut self.grads[j]),
                None,
            );
        }
        loss
    }
}

impl<T: Real> CriticSet<T> {
    /// For the actor loss: evaluates the critics the actor ascends (all U for Mean, `Q_1` for
    /// Min) on `x`, and writes d(−mean_b Q)/d(x[:, cols]) into `dx` (`rows × cols.len()`, dense).
    /// Returns `mean_b Q` of the combination.
    pub(crate) fn actor_grad(
        &mut self,
        x: &[T],
        ld: usize,
        rows: usize,
        cols: Range<usize>,
        dx: &mut [T],
    ) -> f64 {
        let n = match self.combine {
            Combine::Mean => self.len(),
            Combine::Min => 1,
        };
        let g = T::from_f64(-1.0 / (rows as f64 * n as f64));
        let mut q_sum = 0.0;
        let width = cols.len();
        for j in 0..n {
            self.online[j].forward(x, ld, rows, &mut self.works[j]);
            let (q, delta) = self.works[j].output_and_out_grad(rows);
            q_sum += q.iter().map(|v| v.to_f64()).sum::<f64>();
            delta.fill(g);
            self.online[j].backward(
                x,
                ld,
                rows,
                &mut self.works[j],
                None,
                Some(InputGrad {
                    out: &mut dx[..rows * width],
                    ld: width,
                    cols: cols.clone(),
                    accumulate: j > 0,
                }),
            );
        }
        q_sum / (rows as f64 * n as f64)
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

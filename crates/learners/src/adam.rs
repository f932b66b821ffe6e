//! Adam (the TensorFlow 1 formulation the original MADDPG code uses), per-tensor gradient
//! clipping and soft target updates.

use std::ops::Range;

use crate::kernels::simd;
use crate::real::Real;

/// Adam with β₁ = 0.9, β₂ = 0.999, ε = 1e-8 by default, in TensorFlow 1's form:
/// `lr_t = lr·√(1−β₂ᵗ)/(1−β₁ᵗ)`, `θ −= lr_t·m/(√v + ε)`.
#[derive(Clone, Debug, PartialEq)]
pub struct Adam<T> {
    /// Learning rate.
    pub lr: f64,
    /// First-moment decay.
    pub beta1: f64,
    /// Second-moment decay.
    pub beta2: f64,
    /// Denominator offset.
    pub eps: f64,
    /// Steps taken so far.
    pub t: u64,
    /// First moments, one per parameter.
    pub m: Vec<T>,
    /// Second moments, one per parameter.
    pub v: Vec<T>,
}

impl<T: Real> Adam<T> {
    /// Zero moments for `n` parameters.
    pub fn new(n: usize, lr: f64) -> Self {
        Adam {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            t: 0,
            m: vec![T::ZERO; n],
            v: vec![T::ZERO; n],
        }
    }

    /// One step: `params -= lr_t · m / (√v + ε)` after updating the moments with `grad`.
    pub fn step(&mut self, params: &mut [T], grad: &[T]) {
        assert!(params.len() == self.m.len() && grad.len() == self.m.len());
        self.t += 1;
        let t = self.t as i32;
        let lr_t = self.lr * (1.0 - self.beta2.powi(t)).sqrt() / (1.0 - self.beta1.powi(t));
        let (b1, b2) = (T::from_f64(self.beta1), T::from_f64(self.beta2));
        let (c1, c2) = (T::from_f64(1.0 - self.beta1), T::from_f64(1.0 - self.beta2));
        let (lr_t, eps) = (T::from_f64(lr_t), T::from_f64(self.eps));
        simd::adam_step(
            params,
            grad,
            &mut self.m,
            &mut self.v,
            (b1, b2),
            (c1, c2),
            (lr_t, eps),
        );
    }
}

/// Scales `grad[range]` to L2 norm at most `max_norm` (TensorFlow's `clip_by_norm`:
/// `g · max_norm / max(‖g‖, max_norm)`). Applied to each tensor separately, never globally.
/// Returns `‖g‖²` before clipping.
pub fn clip_tensor<T: Real>(grad: &mut [T], range: Range<usize>, max_norm: f64) -> f64 {
    let g = &mut grad[range];
    let norm_sq = g.iter().map(|&x| x.to_f64() * x.to_f64()).sum::<f64>();
    let norm = norm_sq.sqrt();
    if norm > max_norm {
        let s = T::from_f64(max_norm / norm);
        for x in g {
            *x *= s;
        }
    }
    norm_sq
}

/// `target ← (1−τ)·target + τ·online`, element-wise.
pub fn soft_update<T: Real>(target: &mut [T], online: &[T], tau: f64) {
    assert_eq!(target.len(), online.len());
    simd::blend(target, online, T::from_f64(1.0 - tau), T::from_f64(tau));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn adam_first_two_steps_match_hand_computation() {
        let mut adam: Adam<f64> = Adam::new(2, 0.01);
        let mut p = vec![1.0, -2.0];
        adam.step(&mut p, &[0.5, -4.0]);
        // t = 1: m = 0.1 g, v = 0.001 g², lr_t = 0.01·√0.001/0.1.
        let lr1 = 0.01 * 0.001f64.sqrt() / 0.1;
        let e0 = 1.0 - lr1 * 0.05 / ((0.001f64 * 0.25).sqrt() + 1e-8);
        let e1 = -2.0 - lr1 * -0.4 / ((0.001f64 * 16.0).sqrt() + 1e-8);
        assert!((p[0] - e0).abs() < 1e-15 && (p[1] - e1).abs() < 1e-15);
        adam.step(&mut p, &[0.0, 1.0]);
        let lr2 = 0.01 * (1.0 - 0.999f64.powi(2)).sqrt() / (1.0 - 0.81);
        let (m0, v0) = (0.9 * 0.05, 0.999 * 0.00025);
        let (m1, v1) = (0.9 * -0.4 + 0.1, 0.999 * 0.016 + 0.001);
        assert!((p[0] - (e0 - lr2 * m0 / (v0.sqrt() + 1e-8))).abs() < 1e-15);
        assert!((p[1] - (e1 - lr2 * m1 / (f64::sqrt(v1) + 1e-8))).abs() < 1e-15);
    }

    #[test]
    fn clipping_is_per_tensor_not_global() {
        // Two tensors: [3, 4] (norm 5) and [0.3, 0.4] (norm 0.5). A global clip to 0.5 would
        // shrink the second one too; per-tensor clipping leaves it untouched.
        let mut g = vec![3.0f64, 4.0, 0.3, 0.4, 0.1];
        for r in [0..2, 2..4, 4..5] {
            clip_tensor(&mut g, r, 0.5);
        }
        assert!((g[0] - 0.3).abs() < 1e-15 && (g[1] - 0.4).abs() < 1e-15);
        assert_eq!(&g[2..], &[0.3, 0.4, 0.1]);
    }

    #[test]
    fn soft_update_moves_a_fraction_tau() {
        let mut t = vec![1.0f64, 0.0];
        soft_update(&mut t, &[0.0, 1.0], 0.01);
        assert_eq!(t, vec![0.99, 0.01]);
    }
}

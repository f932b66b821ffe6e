//! The actor head of [`ActionKind::Box`](crate::ActionKind::Box) agents, the deterministic
//! continuous actor of continuous MADDPG, MATD3 and TD3: the action is `a = tanh(z)` ∈ (−1, 1)ⁿ
//! of the actor's output `z`; training actions add Gaussian exploration noise and are clipped
//! back to [−1, 1]; the actor step differentiates through the `tanh`.

use crate::linalg::{MatMut, MatRef};
use crate::real::Real;

/// `out_r = tanh(z_r)` for each row `z_r` of the dense outputs `z`: an evaluation action, a
/// target action `a′ = tanh(μ′(o′))`, or the actor step's own action `tanh(μ(o))`.
pub(crate) fn squash<T: Real>(z: &[T], mut out: MatMut<'_, T>) {
    let cols = out.cols();
    assert_eq!(z.len(), out.rows() * cols, "one output per entry");
    for (r, zr) in z.chunks_exact(cols).enumerate() {
        for (a, &v) in out.row_mut(r).iter_mut().zip(zr) {
            *a = v.tanh();
        }
    }
}

/// Gaussian exploration: `a ← clip(a + σ_e·ε, −1, 1)` element-wise, `ε ~ N(0, 1)` the normals
/// drawn beforehand (one per entry of `a`).
pub(crate) fn explore<T: Real>(a: &mut [T], eps: &[f32], sigma: f32) {
    assert_eq!(a.len(), eps.len(), "one normal per entry");
    for (x, &e) in a.iter_mut().zip(eps) {
        *x = clip_unit(*x + T::from_f32(sigma * e));
    }
}

/// `clip(v, −1, 1)`.
#[inline]
pub(crate) fn clip_unit<T: Real>(v: T) -> T {
    v.max(-T::ONE).min(T::ONE)
}

/// Backward of `a = tanh(z)`: `dz = da ⊙ (1 − a²)`, row by row.
pub(crate) fn squash_backward<T: Real>(a: MatRef<'_, T>, da: MatRef<'_, T>, mut dz: MatMut<'_, T>) {
    for r in 0..a.rows() {
        for ((d, &x), &g) in dz.row_mut(r).iter_mut().zip(a.row(r)).zip(da.row(r)) {
            *d = g * (T::ONE - x * x);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn backward_matches_finite_differences() {
        let z = [-2.0f64, -0.3, 0.0, 0.7, 1.9, 4.0];
        let c = [0.5f64, -1.0, 2.0, 0.25, -0.75, 1.5];
        let f = |z: &[f64]| {
            let mut a = [0.0; 6];
            squash(z, MatMut::dense(&mut a, 2, 3));
            a.iter().zip(&c).map(|(x, y)| x * y).sum::<f64>()
        };
        let mut a = [0.0; 6];
        squash(&z, MatMut::dense(&mut a, 2, 3));
        let mut dz = [0.0; 6];
        squash_backward(
            MatRef::dense(&a, 2, 3),
            MatRef::dense(&c, 2, 3),
            MatMut::dense(&mut dz, 2, 3),
        );
        for k in 0..6 {
            let (mut zp, mut zm) = (z, z);
            zp[k] += 1e-6;
            zm[k] -= 1e-6;
            let fd = (f(&zp) - f(&zm)) / 2e-6;
            assert!((fd - dz[k]).abs() < 1e-8, "{k}: {fd} vs {}", dz[k]);
        }
    }

    #[test]
    fn exploration_stays_in_the_box() {
        let mut a = [0.95f32, -0.95, 0.0];
        explore(&mut a, &[1.0, -1.0, 0.5], 0.1);
        assert_eq!(a, [1.0, -1.0, 0.05]);
    }
}

//! Soft Gumbel-softmax samples (temperature 1, no straight-through) and their backward pass.

use crate::kernels::simd::{gumbel_perturb, softmax_rows};
use crate::linalg::{MatMut, MatRef};
use crate::real::Real;
use crate::rng::Rng;

/// `out_r = softmax(z_r + g_r)` with `g = −ln(−ln U)`, `U ~ Uniform(0, 1)`
/// ([`Real::uniform_open`]), for each row `z_r` of the dense `logits`. Noise is drawn row by
/// row, component by component; `scratch` holds at least `rows × dim` values. On the calling
/// thread: this is acting's sample, a row per agent (an update round's samples are pieces of
/// its parallel passes, through [`draw`] and [`transform`]).
pub(crate) fn soft_sample<T: Real>(
    logits: MatRef<'_, T>,
    rng: &mut Rng,
    out: MatMut<'_, T>,
    scratch: &mut [T],
) {
    let z = logits.as_slice();
    let perturbed = &mut scratch[..z.len()];
    draw(rng, perturbed);
    transform(perturbed, z, out);
}

/// The uniforms `U` of [`soft_sample`], drawn in order into `u`.
pub(crate) fn draw<T: Real>(rng: &mut Rng, u: &mut [T]) {
    for v in u.iter_mut() {
        *v = T::uniform_open(rng);
    }
}

/// [`soft_sample`] from its uniforms `u` (overwritten) for some rows: `out_r = softmax(z_r +
/// g_r)`, `z` the dense logits of the same rows.
pub(crate) fn transform<T: Real>(u: &mut [T], z: &[T], out: MatMut<'_, T>) {
    gumbel_perturb(u, z);
    softmax_rows(u, out);
}

/// `out_r = softmax(z_r)` (deterministic; for evaluation); `scratch` as in [`soft_sample`].
pub(crate) fn softmax<T: Real>(logits: MatRef<'_, T>, out: MatMut<'_, T>, scratch: &mut [T]) {
    let z = logits.as_slice();
    let v = &mut scratch[..z.len()];
    v.copy_from_slice(z);
    softmax_rows(v, out);
}

/// Backward of `a = softmax(z + g)` with the noise `g` held fixed:
/// `dz = a ⊙ (da − ⟨a, da⟩)`, row by row.
pub(crate) fn softmax_backward<T: Real>(
    a: MatRef<'_, T>,
    da: MatRef<'_, T>,
    mut dz: MatMut<'_, T>,
) {
    for r in 0..a.rows() {
        let (ar, dar) = (a.row(r), da.row(r));
        let dot = ar.iter().zip(dar).fold(T::ZERO, |s, (&x, &y)| s + x * y);
        for ((d, &x), &y) in dz.row_mut(r).iter_mut().zip(ar).zip(dar) {
            *d = x * (y - dot);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_are_probability_vectors_with_the_softmax_mean() {
        let z = [1.0f64, 0.0, -1.0];
        let mut rng = Rng::new(2);
        let n = 40_000;
        let mut out = vec![0.0; 3];
        let mut argmax_counts = [0usize; 3];
        for _ in 0..n {
            soft_sample(
                MatRef::dense(&z, 1, 3),
                &mut rng,
                MatMut::dense(&mut out, 1, 3),
                &mut [0.0; 3],
            );
            assert!((out.iter().sum::<f64>() - 1.0).abs() < 1e-12 && out.iter().all(|&p| p > 0.0));
            let k = (0..3).max_by(|&a, &b| out[a].total_cmp(&out[b])).unwrap();
            argmax_counts[k] += 1;
        }
        // The argmax of a Gumbel-perturbed vector is a sample of softmax(z).
        let mut p = vec![0.0; 3];
        softmax(
            MatRef::dense(&z, 1, 3),
            MatMut::dense(&mut p, 1, 3),
            &mut [0.0; 3],
        );
        for k in 0..3 {
            let f = argmax_counts[k] as f64 / n as f64;
            assert!((f - p[k]).abs() < 0.01, "{k}: {f} vs {}", p[k]);
        }
    }

    #[test]
    fn backward_matches_finite_differences() {
        let mut rng = Rng::new(4);
        let z: Vec<f64> = (0..8).map(|_| rng.uniform(-2.0, 2.0)).collect();
        let c: Vec<f64> = (0..8).map(|_| rng.uniform(-1.0, 1.0)).collect();
        let state = rng.state();
        let f = |z: &[f64]| {
            let mut r = Rng::new(0);
            r.set_state(state);
            let mut a = vec![0.0; 8];
            soft_sample(
                MatRef::dense(z, 2, 4),
                &mut r,
                MatMut::dense(&mut a, 2, 4),
                &mut [0.0; 8],
            );
            a.iter().zip(&c).map(|(x, y)| x * y).sum::<f64>()
        };
        let mut r = Rng::new(0);
        r.set_state(state);
        let mut a = vec![0.0; 8];
        soft_sample(
            MatRef::dense(&z, 2, 4),
            &mut r,
            MatMut::dense(&mut a, 2, 4),
            &mut [0.0; 8],
        );
        let mut dz = vec![0.0; 8];
        softmax_backward(
            MatRef::dense(&a, 2, 4),
            MatRef::dense(&c, 2, 4),
            MatMut::dense(&mut dz, 2, 4),
        );
        for k in 0..8 {
            let mut zp = z.clone();
            zp[k] += 1e-6;
            let mut zm = z.clone();
            zm[k] -= 1e-6;
            let fd = (f(&zp) - f(&zm)) / 2e-6;
            assert!((fd - dz[k]).abs() < 1e-8, "{k}: {fd} vs {}", dz[k]);
        }
    }
}

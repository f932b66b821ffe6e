//! Clipped Gaussian target policy smoothing.

use crate::box_head::clip_unit;
use crate::env::ActionKind;
use crate::kernels::simd::{add_clipped_noise, box_muller};
use crate::linalg::MatMut;
use crate::real::Real;
use crate::rng::Rng;
use crate::settings::{NoiseGeometry, Smoothing};

/// Writes `z.len()` standard normal samples into `z` (f32 Box–Muller: pair `p` takes uniforms
/// `u₁ = U[2p]`, `u₂ = U[2p+1]` of the stream and gives `z[2p] = r·cos θ`, `z[2p+1] = r·sin θ`
/// with `r = √(−2 ln u₁)`, `θ = 2π(u₂ − ½)`; an odd last entry uses the cosine only).
/// `scratch` holds at least `z.len() + 1` values.
#[cfg(test)]
pub(crate) fn normals(rng: &mut Rng, z: &mut [f32], scratch: &mut [f32]) {
    let pairs = z.len().div_ceil(2);
    normals_from(rng, &mut scratch[..2 * pairs], z);
}

/// `normals` of whole pairs: the `u.len()` (even) uniforms drawn into `u`, then their
/// Box–Muller transform, of which the first `z.len() ≤ u.len()` values go into `z`. Pairs
/// are independent, so a run of pairs may be transformed alone.
pub(crate) fn normals_from(rng: &mut Rng, u: &mut [f32], z: &mut [f32]) {
    assert!(u.len().is_multiple_of(2) && z.len() <= u.len());
    for v in u.iter_mut() {
        *v = f32::uniform_open(rng);
    }
    box_muller(u, z);
}

/// Preallocated buffers of [`smooth`] for up to `n` entries.
#[cfg(test)]
#[derive(Clone, Debug)]
pub(crate) struct NoiseWork {
    z: Vec<f32>,
    u: Vec<f32>,
}

#[cfg(test)]
impl NoiseWork {
    /// Buffers for up to `n` noisy entries.
    pub(crate) fn new(n: usize) -> Self {
        NoiseWork {
            z: vec![0.0; n + 1],
            u: vec![0.0; n + 1],
        }
    }
}

/// `normals` for the entries of `a`, then [`apply`] (the tests' way to smooth in one go).
#[cfg(test)]
pub(crate) fn smooth<T: Real>(
    a: MatMut<'_, T>,
    s: &Smoothing,
    rng: &mut Rng,
    work: &mut NoiseWork,
) {
    let z = &mut work.z[..a.rows() * a.cols()];
    normals(rng, z, &mut work.u);
    apply(a, z, s);
}

/// Target policy smoothing: `a ← a + e` with `e = clip(σ·z, −λ, λ)`, `z ~ N(0, 1)` the
/// `normals` drawn beforehand over the entries of `a` row after row (`z` is overwritten) —
/// or, for [`NoiseGeometry::Simplex`], `e − mean(e)` over each row, so that every row keeps
/// its sum; clamps the result to [0, 1] when the settings ask for it. Rows are independent: a
/// piece of rows may be smoothed with its own rows of `z`.
pub(crate) fn apply<T: Real>(mut a: MatMut<'_, T>, z: &mut [f32], s: &Smoothing) {
    let cols = a.cols();
    assert_eq!(z.len(), a.rows() * cols, "one normal sample per entry");
    let (sigma, clip) = (s.sigma as f32, s.noise_clip as f32);
    match s.geometry {
        NoiseGeometry::Elementwise => add_clipped_noise(a, z, sigma, clip, s.clamp_noisy_actions),
        NoiseGeometry::Simplex => {
            for (r, noise) in z.chunks_exact_mut(cols).enumerate() {
                let mut mean = 0.0f32;
                for e in noise.iter_mut() {
                    *e = (sigma * *e).clamp(-clip, clip);
                    mean += *e;
                }
                mean /= cols as f32;
                for (x, &e) in a.row_mut(r).iter_mut().zip(noise.iter()) {
                    let v = *x + T::from_f32(e - mean);
                    *x = if s.clamp_noisy_actions {
                        v.max(T::ZERO).min(T::ONE)
                    } else {
                        v
                    };
                }
            }
        }
    }
}

/// `Σ |ã − a|` over the entries that [`apply`] with `z` (as it left it) and `s` moved, before
/// any clamp to [0, 1]: `Σ |clip(σ·z, −λ, λ)|`, or for [`NoiseGeometry::Simplex`] (whose `z`
/// [`apply`] overwrote with `e`) `Σ |e − mean(e)|` over the rows of `cols` entries. The same
/// f32 operations as [`apply`].
pub(crate) fn applied_abs_sum(z: &[f32], cols: usize, s: &Smoothing) -> f64 {
    let (sigma, clip) = (s.sigma as f32, s.noise_clip as f32);
    match s.geometry {
        NoiseGeometry::Elementwise => z
            .iter()
            .map(|&z| f64::from((sigma * z).clamp(-clip, clip).abs()))
            .sum(),
        NoiseGeometry::Simplex => z
            .chunks_exact(cols)
            .map(|e| {
                let mut mean = 0.0f32;
                for &v in e {
                    mean += v;
                }
                mean /= cols as f32;
                e.iter().map(|&v| f64::from((v - mean).abs())).sum::<f64>()
            })
            .sum(),
    }
}

/// [`applied_abs_sum`] for agents whose actions are of `kind` (a Box agent's noise is
/// element-wise whatever the geometry: [`apply_box`]).
pub(crate) fn applied_abs_sum_for(kind: ActionKind, z: &[f32], cols: usize, s: &Smoothing) -> f64 {
    match kind {
        ActionKind::Simplex => applied_abs_sum(z, cols, s),
        ActionKind::Box => applied_abs_sum(
            z,
            cols,
            &Smoothing {
                geometry: NoiseGeometry::Elementwise,
                ..*s
            },
        ),
    }
}

/// Target policy smoothing of agents whose actions are of `kind`: [`apply`] for
/// [`ActionKind::Simplex`], [`apply_box`] for [`ActionKind::Box`].
pub(crate) fn apply_to<T: Real>(kind: ActionKind, a: MatMut<'_, T>, z: &mut [f32], s: &Smoothing) {
    match kind {
        ActionKind::Simplex => apply(a, z, s),
        ActionKind::Box => apply_box(a, z, s),
    }
}

/// Target policy smoothing of actions in [−1, 1] (TD3's): `a ← clip(a + e, −1, 1)` with
/// `e = clip(σ·z, −λ, λ)` per entry, `z ~ N(0, 1)` drawn beforehand over the entries of `a` row
/// after row. Element-wise whatever `s.geometry` says (the sum-preserving noise is a simplex's),
/// and always clipped to the action box (`s.clamp_noisy_actions`, a clamp to the simplex's
/// [0, 1], is not read). Rows are independent, as in [`apply`].
pub(crate) fn apply_box<T: Real>(mut a: MatMut<'_, T>, z: &[f32], s: &Smoothing) {
    let cols = a.cols();
    assert_eq!(z.len(), a.rows() * cols, "one normal sample per entry");
    let (sigma, clip) = (s.sigma as f32, s.noise_clip as f32);
    for (r, zr) in z.chunks_exact(cols).enumerate() {
        for (x, &zz) in a.row_mut(r).iter_mut().zip(zr) {
            let e = (sigma * zz).clamp(-clip, clip);
            *x = clip_unit(*x + T::from_f32(e));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn simplex_noise_keeps_every_rows_sum_and_stays_within_twice_the_clip() {
        let mut rng = Rng::new(3);
        let s = Smoothing {
            sigma: 0.2,
            noise_clip: 0.5,
            geometry: NoiseGeometry::Simplex,
            ..Smoothing::default()
        };
        let (rows, cols) = (256, 5);
        let before: Vec<f32> = (0..rows * cols)
            .map(|k| ((k % cols) as f32 + 1.0) / 15.0)
            .collect();
        let mut a = before.clone();
        let mut work = NoiseWork::new(rows * cols);
        smooth(MatMut::dense(&mut a, rows, cols), &s, &mut rng, &mut work);
        let mut moved = 0.0f32;
        for r in 0..rows {
            let row = &a[r * cols..(r + 1) * cols];
            let sum: f32 = row.iter().sum();
            assert!((sum - 1.0).abs() < 1e-5, "row {r} sums to {sum}");
            for (x, b) in row.iter().zip(&before[r * cols..]) {
                assert!((x - b).abs() <= 2.0 * 0.5 + 1e-6);
                moved += (x - b).abs();
            }
        }
        assert!(moved / (rows * cols) as f32 > 0.05, "the noise did nothing");
        // The element-wise noise moves the sums.
        let mut b = before.clone();
        let elementwise = Smoothing {
            geometry: NoiseGeometry::Elementwise,
            ..s
        };
        smooth(
            MatMut::dense(&mut b, rows, cols),
            &elementwise,
            &mut rng,
            &mut work,
        );
        let off = (0..rows)
            .filter(|r| (b[r * cols..(r + 1) * cols].iter().sum::<f32>() - 1.0).abs() > 1e-3)
            .count();
        assert!(off > rows / 2, "{off}");
    }

    #[test]
    fn box_noise_is_elementwise_clipped_and_kept_in_the_box() {
        let mut rng = Rng::new(4);
        let (rows, cols) = (2000, 3);
        for geometry in [NoiseGeometry::Elementwise, NoiseGeometry::Simplex] {
            let s = Smoothing {
                sigma: 0.3,
                noise_clip: 0.2,
                geometry,
                ..Smoothing::default()
            };
            let before: Vec<f64> = (0..rows * cols).map(|k| [0.0, 0.9, -0.95][k % 3]).collect();
            let mut a = before.clone();
            let mut z = vec![0.0f32; rows * cols];
            normals(&mut rng, &mut z, &mut vec![0.0; rows * cols + 1]);
            apply_box(MatMut::dense(&mut a, rows, cols), &z, &s);
            for ((x, b), zz) in a.iter().zip(&before).zip(&z) {
                let e = (0.3f32 * zz).clamp(-0.2, 0.2) as f64;
                assert_eq!(*x, (b + e).clamp(-1.0, 1.0), "{geometry}");
            }
            assert!(a.contains(&1.0) && a.contains(&-1.0));
        }
    }

    #[test]
    fn noise_is_clipped_centred_and_optionally_clamped() {
        let mut rng = Rng::new(9);
        let s = Smoothing {
            sigma: 0.2,
            noise_clip: 0.3,
            clamp_noisy_actions: false,
            ..Smoothing::default()
        };
        let mut a = vec![0.5f64; 3 * 10_000];
        let mut work = NoiseWork::new(20_000);
        smooth(MatMut::new(&mut a, 10_000, 2, 3), &s, &mut rng, &mut work);
        let noise: Vec<f64> = a.chunks(3).flat_map(|r| [r[0] - 0.5, r[1] - 0.5]).collect();
        assert!(
            a.chunks(3).all(|r| r[2] == 0.5),
            "column outside dim touched"
        );
        assert!(noise.iter().all(|e| e.abs() <= 0.3 + 1e-6));
        assert!(
            noise.iter().any(|e| e.abs() >= 0.3 - 1e-12),
            "clip never reached"
        );
        let mean = noise.iter().sum::<f64>() / noise.len() as f64;
        assert!(mean.abs() < 0.01);
        let mut zs = vec![0.0f32; 100_001];
        normals(&mut rng, &mut zs, &mut vec![0.0; 100_002]);
        let m = zs.iter().map(|&v| v as f64).sum::<f64>() / zs.len() as f64;
        let var = zs.iter().map(|&v| (v as f64 - m).powi(2)).sum::<f64>() / zs.len() as f64;
        assert!(m.abs() < 0.01 && (var - 1.0).abs() < 0.02, "{m} {var}");
        let mut b = vec![0.9f32; 1000];
        let unit = Smoothing {
            clamp_noisy_actions: true,
            ..s
        };
        smooth(MatMut::dense(&mut b, 1000, 1), &unit, &mut rng, &mut work);
        assert!(b.iter().all(|&x| (0.0..=1.0).contains(&x)) && b.contains(&1.0));
    }
}

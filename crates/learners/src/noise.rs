//! Clipped Gaussian target policy smoothing.

use crate::kernels::simd::{add_clipped_noise, box_muller};
use crate::linalg::MatMut;
use crate::real::Real;
use crate::rng::Rng;
use crate::settings::Smoothing;

/// Writes `z.len()` standard normal samples into `z` (f32 Box–Muller: pair `p` takes uniforms
/// `u₁ = U[2p]`, `u₂ = U[2p+1]` of the stream and gives `z[2p] = r·cos θ`, `z[2p+1] = r·sin θ`
/// with `r = √(−2 ln u₁)`, `θ = 2π(u₂ − ½)`; an odd last entry uses the cosine only).
/// `scratch` holds at least `z.len() + 1` values.
pub(crate) fn normals(rng: &mut Rng, z: &mut [f32], scratch: &mut [f32]) {
    let pairs = z.len().div_ceil(2);
    let u = &mut scratch[..2 * pairs];
    for v in u.iter_mut() {
        *v = f32::uniform_open(rng);
    }
    box_muller(u, z);
}

/// Preallocated buffers of [`smooth`] for up to `n` entries.
#[derive(Clone, Debug)]
pub(crate) struct NoiseWork {
    z: Vec<f32>,
    u: Vec<f32>,
}

impl NoiseWork {
    /// Buffers for up to `n` noisy entries.
    pub(crate) fn new(n: usize) -> Self {
        NoiseWork {
            z: vec![0.0; n + 1],
            u: vec![0.0; n + 1],
        }
    }
}

/// Target policy smoothing: `a ← a + clip(σ·z, −λ, λ)` with `z ~ N(0, 1)` from [`normals`],
/// drawn over the entries of `a` row after row; clamps the result to [0, 1] when the settings
/// ask for it.
pub(crate) fn smooth<T: Real>(
    a: MatMut<'_, T>,
    s: &Smoothing,
    rng: &mut Rng,
    work: &mut NoiseWork,
) {
    let z = &mut work.z[..a.rows() * a.cols()];
    normals(rng, z, &mut work.u);
    add_clipped_noise(a, z, s.sigma as f32, s.noise_clip as f32, s.clamp_noisy_actions);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noise_is_clipped_centred_and_optionally_clamped() {
        let mut rng = Rng::new(9);
        let s = Smoothing {
            sigma: 0.2,
            noise_clip: 0.3,
            clamp_noisy_actions: false,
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

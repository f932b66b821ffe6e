//! Element-wise kernels compiled three times, for the baseline target, for AVX2 and for
//! AVX-512, and chosen at run time. All versions perform the same operations in the same
//! order (no fused multiply-add contraction, no reassociation), so results are bit-identical
//! either way.

use super::fastmath::{cos_sin_f32, ln_f32};
use crate::linalg::MatMut;
use crate::real::Real;

/// Tests set this to run the baseline versions and compare.
#[cfg(test)]
pub(crate) static FORCE_BASELINE: std::sync::atomic::AtomicBool =
    std::sync::atomic::AtomicBool::new(false);

/// Whether the AVX-512 versions may run.
#[cfg(target_arch = "x86_64")]
#[inline]
pub(crate) fn wide_available() -> bool {
    !forced_baseline()
        && std::arch::is_x86_feature_detected!("avx512f")
        && std::arch::is_x86_feature_detected!("avx512vl")
        && std::arch::is_x86_feature_detected!("avx512dq")
}

/// Whether the AVX2 versions may run (where the AVX-512 ones may not).
#[cfg(target_arch = "x86_64")]
#[inline]
pub(crate) fn mid_available() -> bool {
    !forced_baseline() && std::arch::is_x86_feature_detected!("avx2")
}

/// Whether a test asks for the baseline versions (`FORCE_BASELINE`); never outside tests.
#[inline]
fn forced_baseline() -> bool {
    #[cfg(test)]
    return FORCE_BASELINE.load(std::sync::atomic::Ordering::Relaxed);
    #[cfg(not(test))]
    false
}

/// Defines `pub(crate) fn name(args)` (optionally generic over `T: Real`) that runs `body`
/// with AVX-512 enabled when the processor has it, else with AVX2 when it has that.
macro_rules! multiversion {
    ($(#[$meta:meta])* fn $name:ident<$t:ident: Real>($($arg:ident: $ty:ty),* $(,)?) $body:block) => {
        $(#[$meta])*
        pub(crate) fn $name<$t: Real>($($arg: $ty),*) {
            #[inline(always)]
            fn imp<$t: Real>($($arg: $ty),*) $body
            #[cfg(target_arch = "x86_64")]
            {
                /// # Safety
                /// The processor has AVX-512F, VL and DQ.
                #[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2")]
                unsafe fn wide<$t: Real>($($arg: $ty),*) {
                    imp($($arg),*)
                }
                /// # Safety
                /// The processor has AVX2.
                #[target_feature(enable = "avx2")]
                unsafe fn mid<$t: Real>($($arg: $ty),*) {
                    imp($($arg),*)
                }
                if $crate::kernels::simd::wide_available() {
                    // SAFETY: the processor supports the enabled features (checked above).
                    return unsafe { wide($($arg),*) };
                }
                if $crate::kernels::simd::mid_available() {
                    // SAFETY: as above.
                    return unsafe { mid($($arg),*) };
                }
            }
            imp($($arg),*)
        }
    };
    ($(#[$meta:meta])* fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $body:block) => {
        $(#[$meta])*
        pub(crate) fn $name($($arg: $ty),*) {
            #[inline(always)]
            fn imp($($arg: $ty),*) $body
            #[cfg(target_arch = "x86_64")]
            {
                /// # Safety
                /// The processor has AVX-512F, VL and DQ.
                #[target_feature(enable = "avx512f,avx512vl,avx512dq,avx2")]
                unsafe fn wide($($arg: $ty),*) {
                    imp($($arg),*)
                }
                /// # Safety
                /// The processor has AVX2.
                #[target_feature(enable = "avx2")]
                unsafe fn mid($($arg: $ty),*) {
                    imp($($arg),*)
                }
                if $crate::kernels::simd::wide_available() {
                    // SAFETY: the processor supports the enabled features (checked above).
                    return unsafe { wide($($arg),*) };
                }
                if $crate::kernels::simd::mid_available() {
                    // SAFETY: as above.
                    return unsafe { mid($($arg),*) };
                }
            }
            imp($($arg),*)
        }
    };
}

multiversion! {
    /// `y ← max(y + b, 0)` (or `y + b` without `relu`) for every row of `out` (`b.len()` wide).
    fn bias_act<T: Real>(out: &mut [T], b: &[T], relu: bool) {
        let o = b.len();
        if relu {
            for row in out.chunks_exact_mut(o) {
                for (y, &bb) in row.iter_mut().zip(b) {
                    let v = *y + bb;
                    *y = if v > T::ZERO { v } else { T::ZERO };
                }
            }
        } else {
            for row in out.chunks_exact_mut(o) {
                for (y, &bb) in row.iter_mut().zip(b) {
                    *y += bb;
                }
            }
        }
    }
}

multiversion! {
    /// `sum ← Σ_rows m[row]` for a dense matrix `m` of `sum.len()` columns.
    fn column_sums<T: Real>(m: &[T], sum: &mut [T]) {
        sum.fill(T::ZERO);
        for row in m.chunks_exact(sum.len()) {
            for (s, &d) in sum.iter_mut().zip(row) {
                *s += d;
            }
        }
    }
}

multiversion! {
    /// `acc ← acc + v`, element by element.
    fn add_assign<T: Real>(acc: &mut [T], v: &[T]) {
        assert_eq!(acc.len(), v.len());
        for (a, &b) in acc.iter_mut().zip(v) {
            *a += b;
        }
    }
}

multiversion! {
    /// `d ← d` where `a > 0`, else 0 (back-propagation through ReLU outputs `a`).
    fn relu_mask<T: Real>(d: &mut [T], a: &[T]) {
        for (d, &a) in d.iter_mut().zip(a) {
            *d = if a > T::ZERO { *d } else { T::ZERO };
        }
    }
}

/// Rows per block of [`softmax_rows`].
const SOFTMAX_BLOCK: usize = 16;

multiversion! {
    /// Row-wise softmax of the dense `rows × dim` values in `v` (overwritten), written to the
    /// `rows × dim` view `out`: per row, `e = exp(x − max x)` and `e · (1 / Σ e)`, the sum in
    /// column order. Rows of an action (a handful of values) are too short to vectorise along,
    /// so blocks of 16 rows of up to 8 values are turned to columns and computed 16 rows at a
    /// time ([`softmax_block`]); the operations and their order per row are the same as one
    /// row after another.
    fn softmax_rows<T: Real>(v: &mut [T], out: MatMut<'_, T>) {
        let (dim, stride) = (out.cols, out.row_stride);
        let rows = v.len() / dim;
        let blocks = match dim {
            1..=8 => rows / SOFTMAX_BLOCK,
            _ => 0,
        };
        for b in 0..blocks {
            let first = b * SOFTMAX_BLOCK;
            let block = &v[first * dim..(first + SOFTMAX_BLOCK) * dim];
            let out = &mut out.data[first * stride..];
            match dim {
                1 => softmax_block::<T, 1>(block, out, stride),
                2 => softmax_block::<T, 2>(block, out, stride),
                3 => softmax_block::<T, 3>(block, out, stride),
                4 => softmax_block::<T, 4>(block, out, stride),
                5 => softmax_block::<T, 5>(block, out, stride),
                6 => softmax_block::<T, 6>(block, out, stride),
                7 => softmax_block::<T, 7>(block, out, stride),
                _ => softmax_block::<T, 8>(block, out, stride),
            }
        }
        let blocked = blocks * SOFTMAX_BLOCK;
        let rest = &mut v[blocked * dim..];
        for row in rest.chunks_exact_mut(dim) {
            let m = row.iter().fold(row[0], |m, &x| if x > m { x } else { m });
            row.iter_mut().for_each(|x| *x -= m);
        }
        T::exp_in_place(rest);
        for (r, row) in rest.chunks_exact(dim).enumerate() {
            let r = blocked + r;
            let inv = T::ONE / row.iter().fold(T::ZERO, |s, &x| s + x);
            for (o, &x) in out.data[r * stride..r * stride + dim].iter_mut().zip(row) {
                *o = x * inv;
            }
        }
    }
}

/// [`softmax_rows`] of 16 dense rows of `D` values in `block`, into rows `stride` apart in
/// `out`: turned to `D` columns of 16, each step done on a whole column.
#[inline(always)]
fn softmax_block<T: Real, const D: usize>(block: &[T], out: &mut [T], stride: usize) {
    const L: usize = SOFTMAX_BLOCK;
    let mut t = [[T::ZERO; L]; D];
    for (c, col) in t.iter_mut().enumerate() {
        for (r, x) in col.iter_mut().enumerate() {
            *x = block[r * D + c];
        }
    }
    let mut m = t[0];
    for col in &t[1..] {
        for (m, &x) in m.iter_mut().zip(col) {
            *m = if x > *m { x } else { *m };
        }
    }
    let mut sum = [T::ZERO; L];
    for col in t.iter_mut() {
        for (x, &m) in col.iter_mut().zip(&m) {
            *x -= m;
        }
        T::exp_in_place(col);
        for (s, &x) in sum.iter_mut().zip(col.iter()) {
            *s += x;
        }
    }
    let inv = sum.map(|s| T::ONE / s);
    for (r, &inv) in inv.iter().enumerate() {
        let o = &mut out[r * stride..r * stride + D];
        for (o, col) in o.iter_mut().zip(&t) {
            *o = col[r] * inv;
        }
    }
}

multiversion! {
    /// `v ← z − ln(−ln v)`: turns uniforms into Gumbel-perturbed logits.
    fn gumbel_perturb<T: Real>(v: &mut [T], z: &[T]) {
        T::neg_ln_in_place(v);
        T::neg_ln_in_place(v);
        for (v, &z) in v.iter_mut().zip(z) {
            *v += z;
        }
    }
}

multiversion! {
    /// Box–Muller on pairs of uniforms `(u₁, u₂)` in `u`, in place:
    /// `(r·cos θ, r·sin θ)` with `r = √(−2 ln u₁)`, `θ = 2π(u₂ − ½)`; then the first
    /// `z.len()` results are copied to `z`.
    fn box_muller(u: &mut [f32], z: &mut [f32]) {
        for p in u.chunks_exact_mut(2) {
            let r = (-2.0 * ln_f32(p[0])).sqrt();
            let (c, s) = cos_sin_f32(std::f32::consts::TAU * (p[1] - 0.5));
            p[0] = r * c;
            p[1] = r * s;
        }
        let n = z.len();
        z.copy_from_slice(&u[..n]);
    }
}

multiversion! {
    /// `a ← a + clip(σ·z, −clip, clip)` for the `rows × cols` view `a` and dense `z`; then
    /// clamped to [0, 1] when `unit`.
    fn add_clipped_noise<T: Real>(a: MatMut<'_, T>, z: &[f32], sigma: f32, clip: f32, unit: bool) {
        let (dim, stride) = (a.cols, a.row_stride);
        for (r, zr) in z.chunks_exact(dim).enumerate() {
            for (x, &zz) in a.data[r * stride..r * stride + dim].iter_mut().zip(zr) {
                let e = (sigma * zz).clamp(-clip, clip);
                let v = *x + T::from_f32(e);
                *x = if unit { v.max(T::ZERO).min(T::ONE) } else { v };
            }
        }
    }
}

multiversion! {
    /// One Adam step over a parameter vector (see `adam::Adam::step`, which computes the
    /// scalars): `m ← b1·m + c1·g`, `v ← b2·v + c2·g·g`, `p ← p − lr·m / (√v + eps)`.
    fn adam_step<T: Real>(
        params: &mut [T],
        grad: &[T],
        m: &mut [T],
        v: &mut [T],
        decay: (T, T),
        gain: (T, T),
        lr_eps: (T, T),
    ) {
        let ((b1, b2), (c1, c2), (lr, eps)) = (decay, gain, lr_eps);
        for (((p, &g), m), v) in params.iter_mut().zip(grad).zip(m).zip(v) {
            *m = b1 * *m + c1 * g;
            *v = b2 * *v + c2 * g * g;
            *p -= lr * *m / (v.sqrt() + eps);
        }
    }
}

multiversion! {
    /// `target ← a·target + b·online`, element-wise.
    fn blend<T: Real>(target: &mut [T], online: &[T], a: T, b: T) {
        for (t, &o) in target.iter_mut().zip(online) {
            *t = a * *t + b * o;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernels_compute_what_they_say() {
        let mut y = vec![1.0f32, -2.0, 3.0, -4.0];
        bias_act(&mut y, &[0.5, 1.0], true);
        assert_eq!(y, vec![1.5, 0.0, 3.5, 0.0]);
        bias_act(&mut y, &[0.5, 1.0], false);
        assert_eq!(y, vec![2.0, 1.0, 4.0, 1.0]);
        let mut s = vec![9.0f64; 2];
        column_sums(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0], &mut s);
        assert_eq!(s, vec![9.0, 12.0]);
        let mut d = vec![1.0f32, 2.0, 3.0];
        relu_mask(&mut d, &[0.0, 0.1, -1.0]);
        assert_eq!(d, vec![0.0, 2.0, 0.0]);
    }

    /// The softmax of one row after another, as written in its documentation.
    fn softmax_by_rows(v: &[f32], dim: usize) -> Vec<f32> {
        let mut out = Vec::new();
        for row in v.chunks_exact(dim) {
            let m = row.iter().fold(row[0], |m, &x| if x > m { x } else { m });
            let e: Vec<f32> = row
                .iter()
                .map(|&x| super::super::fastmath::exp_f32(x - m))
                .collect();
            let inv = 1.0 / e.iter().fold(0.0f32, |s, &x| s + x);
            out.extend(e.iter().map(|&x| x * inv));
        }
        out
    }

    #[test]
    fn softmax_in_blocks_of_rows_has_the_bits_of_row_after_row() {
        let mut rng = crate::rng::Rng::new(11);
        for baseline in [false, true] {
            FORCE_BASELINE.store(baseline, std::sync::atomic::Ordering::Relaxed);
            for dim in [1, 2, 3, 5, 9, 16, 17] {
                for rows in [1, 15, 16, 37, 256] {
                    let v: Vec<f32> = (0..rows * dim)
                        .map(|k| match k % 7 {
                            0 => 3.0, // ties
                            1 => rng.uniform(-90.0, 90.0) as f32,
                            _ => rng.uniform(-4.0, 4.0) as f32,
                        })
                        .collect();
                    let stride = dim + 3;
                    let mut out = vec![-1.0f32; rows * stride];
                    let mut scratch = v.clone();
                    softmax_rows(
                        &mut scratch,
                        MatMut {
                            data: &mut out,
                            rows,
                            cols: dim,
                            row_stride: stride,
                            col_stride: 1,
                        },
                    );
                    let want = softmax_by_rows(&v, dim);
                    for r in 0..rows {
                        for c in 0..stride {
                            let got = out[r * stride + c];
                            if c < dim {
                                let w = want[r * dim + c];
                                assert_eq!(
                                    got.to_bits(),
                                    w.to_bits(),
                                    "dim {dim} rows {rows} ({r}, {c})"
                                );
                            } else {
                                assert_eq!(got, -1.0, "outside the view");
                            }
                        }
                    }
                }
            }
        }
        FORCE_BASELINE.store(false, std::sync::atomic::Ordering::Relaxed);
    }
}

//! The one matrix product everything uses, each call on one thread (the parallelism is across
//! calls, see [`super::par`]): [`super::panel`]'s kernel where it applies (the hidden layers,
//! with their bias, ReLU or ReLU mask fused in), the `gemm` crate on strided views elsewhere.

use super::panel::{self, Then};
use super::simd;
use crate::linalg::{extent, MatMut, MatRef};
use crate::real::Real;

/// `dst = lhs · rhs`, or `dst += lhs · rhs` when `accumulate`.
pub(crate) fn matmul<T: Real>(
    dst: MatMut<'_, T>,
    lhs: MatRef<'_, T>,
    rhs: MatRef<'_, T>,
    accumulate: bool,
) {
    let mut dst = dst;
    if !panel::product(&mut dst, lhs, rhs, plain(accumulate)) {
        by_gemm(dst, lhs, rhs, accumulate);
    }
}

/// Widths below this are computed column-major by the `gemm` crate (see [`matmul_rows`]).
pub(crate) const NARROW: usize = 16;

/// Like [`matmul`] for a row-major `dst`. Where the product goes to the `gemm` crate, which
/// computes a row-major product as its transpose, whose `dst.cols` rows fill its 16-lane
/// kernels poorly when there are only a few, `1 < dst.cols < NARROW` goes column-major into
/// `tmp` (at least `rows × cols` long) and is then transposed into `dst`.
pub(crate) fn matmul_rows<T: Real>(
    dst: MatMut<'_, T>,
    lhs: MatRef<'_, T>,
    rhs: MatRef<'_, T>,
    accumulate: bool,
    tmp: &mut [T],
) {
    let mut dst = dst;
    if !panel::product(&mut dst, lhs, rhs, plain(accumulate)) {
        by_gemm_rows(dst, lhs, rhs, accumulate, tmp);
    }
}

/// `dst = then(lhs · rhs)` for a dense row-major `dst`: fused in [`panel`]'s kernel where it
/// applies, else the `gemm` crate (column-major for narrow outputs when `tmp` holds `dst`)
/// followed by the element-wise pass (the same bits either way for the same product).
pub(crate) fn matmul_then<T: Real>(
    dst: MatMut<'_, T>,
    lhs: MatRef<'_, T>,
    rhs: MatRef<'_, T>,
    then: Then<'_, T>,
    tmp: &mut [T],
) {
    assert!(
        dst.col_stride == 1 && dst.row_stride == dst.cols,
        "matmul_then: dense output"
    );
    let mut dst = dst;
    if dst.rows == 0 || dst.cols == 0 || panel::product(&mut dst, lhs, rhs, then) {
        return;
    }
    let accumulate = matches!(then, Then::Add);
    let n = dst.rows * dst.cols;
    let out = MatMut::dense(&mut dst.data[..n], dst.rows, dst.cols);
    if tmp.len() >= n {
        by_gemm_rows(out, lhs, rhs, accumulate, tmp);
    } else {
        by_gemm(out, lhs, rhs, accumulate);
    }
    match then {
        Then::Store | Then::Add => {}
        Then::Bias { bias, relu } => simd::bias_act(&mut dst.data[..n], bias, relu),
        Then::Mask(act) => simd::relu_mask(&mut dst.data[..n], &act[..n]),
    }
}

/// A weight gradient `dst = lhs · rhs` (`lhs` a transposed input, `rhs` the dense
/// d(loss)/d(output) of a layer) and its bias gradient `sums = Σ_rows rhs`: in one pass in
/// [`panel`]'s kernel where it applies, else [`matmul`] then `simd::column_sums` (the same
/// bits either way).
pub(crate) fn weight_gradient<T: Real>(
    dst: MatMut<'_, T>,
    lhs: MatRef<'_, T>,
    rhs: MatRef<'_, T>,
    sums: &mut [T],
) {
    let mut dst = dst;
    if panel::gradient(&mut dst, lhs, rhs, sums) {
        return;
    }
    assert!(
        rhs.col_stride == 1 && rhs.row_stride == rhs.cols,
        "weight_gradient: dense right operand"
    );
    let values = &rhs.data[..rhs.rows * rhs.cols];
    matmul(dst, lhs, rhs, false);
    simd::column_sums(values, sums);
}

/// The epilogue of a plain product.
fn plain<'a, T>(accumulate: bool) -> Then<'a, T> {
    if accumulate {
        Then::Add
    } else {
        Then::Store
    }
}

/// [`matmul`] by the `gemm` crate.
fn by_gemm<T: Real>(dst: MatMut<'_, T>, lhs: MatRef<'_, T>, rhs: MatRef<'_, T>, accumulate: bool) {
    assert_eq!(dst.rows, lhs.rows, "matmul: row mismatch");
    assert_eq!(dst.cols, rhs.cols, "matmul: column mismatch");
    assert_eq!(lhs.cols, rhs.rows, "matmul: inner mismatch");
    assert!(extent(dst.rows, dst.cols, dst.row_stride, dst.col_stride) <= dst.data.len());
    assert!(extent(lhs.rows, lhs.cols, lhs.row_stride, lhs.col_stride) <= lhs.data.len());
    assert!(extent(rhs.rows, rhs.cols, rhs.row_stride, rhs.col_stride) <= rhs.data.len());
    if dst.rows == 0 || dst.cols == 0 {
        return;
    }
    // SAFETY: the assertions above keep every strided access inside the three slices, and
    // `dst` is borrowed mutably, so it cannot alias `lhs` or `rhs`.
    unsafe {
        gemm::gemm(
            dst.rows,
            dst.cols,
            lhs.cols,
            dst.data.as_mut_ptr(),
            dst.col_stride as isize,
            dst.row_stride as isize,
            accumulate,
            lhs.data.as_ptr(),
            lhs.col_stride as isize,
            lhs.row_stride as isize,
            rhs.data.as_ptr(),
            rhs.col_stride as isize,
            rhs.row_stride as isize,
            T::ONE,
            T::ONE,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// [`matmul_rows`] by the `gemm` crate.
fn by_gemm_rows<T: Real>(
    dst: MatMut<'_, T>,
    lhs: MatRef<'_, T>,
    rhs: MatRef<'_, T>,
    accumulate: bool,
    tmp: &mut [T],
) {
    let (rows, cols) = (dst.rows, dst.cols);
    if cols <= 1 || cols >= NARROW || dst.col_stride != 1 {
        return by_gemm(dst, lhs, rhs, accumulate);
    }
    let column_major = &mut tmp[..rows * cols];
    by_gemm(
        MatMut::column_major(column_major, rows, cols),
        lhs,
        rhs,
        false,
    );
    let row_stride = dst.row_stride;
    for r in 0..rows {
        let row = &mut dst.data[r * row_stride..r * row_stride + cols];
        for (c, v) in row.iter_mut().enumerate() {
            let x = column_major[c * rows + r];
            *v = if accumulate { *v + x } else { x };
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn narrow_products_match_the_plain_path() {
        let a: Vec<f64> = (0..40 * 7).map(|x| ((x * 37) % 11) as f64 - 5.0).collect(); // 40×7
        let b: Vec<f64> = (0..7 * 5).map(|x| ((x * 13) % 7) as f64 * 0.5).collect(); // 7×5
        let mut want = vec![1.0f64; 40 * 6];
        let mut got = want.clone();
        let mut tmp = vec![0.0; 40 * 5];
        for acc in [false, true] {
            matmul(
                MatMut::new(&mut want, 40, 5, 6),
                MatRef::new(&a, 40, 7, 7),
                MatRef::new(&b, 7, 5, 5),
                acc,
            );
            matmul_rows(
                MatMut::new(&mut got, 40, 5, 6),
                MatRef::new(&a, 40, 7, 7),
                MatRef::new(&b, 7, 5, 5),
                acc,
                &mut tmp,
            );
            assert_eq!(want, got);
        }
    }

    #[test]
    fn strided_products_match_naive_loops() {
        let a: Vec<f64> = (0..12).map(|x| x as f64 * 0.5 - 2.0).collect(); // 3×4
        let b: Vec<f64> = (0..8).map(|x| 1.0 - x as f64 * 0.25).collect(); // 4×2
        let mut c = vec![1.0f64; 6];
        matmul(
            MatMut::new(&mut c, 3, 2, 2),
            MatRef::new(&a, 3, 4, 4),
            MatRef::new(&b, 4, 2, 2),
            true,
        );
        for i in 0..3 {
            for j in 0..2 {
                let want: f64 = 1.0 + (0..4).map(|k| a[i * 4 + k] * b[k * 2 + j]).sum::<f64>();
                assert!((c[i * 2 + j] - want).abs() < 1e-12);
            }
        }
        // aᵀ · a through a transposed view: 4×4.
        let mut g = vec![0.0f64; 16];
        let av = MatRef::new(&a, 3, 4, 4);
        matmul(MatMut::new(&mut g, 4, 4, 4), av.t(), av, false);
        for i in 0..4 {
            for j in 0..4 {
                let want: f64 = (0..3).map(|k| a[k * 4 + i] * a[k * 4 + j]).sum();
                assert!((g[i * 4 + j] - want).abs() < 1e-12);
            }
        }
    }
}

//! Products whose output is at least 16 columns wide and whose inner dimension or output
//! height is short: every hidden layer of these networks, forward and backward. A
//! hand-written AVX-512 kernel keeps six output rows of up to 64 columns in 24 registers,
//! reads the right operand row by row (it stays in L1: `k × 64` floats) and broadcasts the
//! left operand element by element, so nothing is packed or allocated. The bias and ReLU
//! (forward) or the ReLU mask (backward) are applied while the rows are still in registers.
//!
//! Every output element is one chain of fused multiply-adds over `k = 0, 1, …` in order, so
//! a row's result does not depend on the rows around it: cutting a product into pieces of
//! rows (or bands of rows of a weight gradient) gives the same bits as one product.
//!
//! Only `f32`, on processors with AVX-512 or with AVX2 and FMA ([`avx2`]: 16 registers, so
//! panels of 16 columns, and the same bits, since each element's chain of multiply-adds and
//! each dot product's order of additions is the same); [`product`] says when it does not
//! apply and the caller uses the `gemm` crate.

use std::any::TypeId;

use crate::linalg::{MatMut, MatRef};
use crate::real::Real;

/// What is done with a block of `lhs · rhs` before it is stored.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Then<'a, T> {
    /// `dst = lhs · rhs`.
    Store,
    /// `dst = dst + lhs · rhs`.
    Add,
    /// `dst = lhs · rhs + bias` (one bias per column), then `max(·, 0)` when `relu`.
    Bias { bias: &'a [T], relu: bool },
    /// `dst = lhs · rhs` where `act > 0`, else 0 (back-propagation through ReLU outputs);
    /// `act` has `dst`'s shape and row stride.
    Mask(&'a [T]),
}

/// Output columns of one panel (four vectors of 16).
const PANEL: usize = 64;
/// Outputs at most this wide, of a row-major left operand with an inner dimension of at most
/// [`DOT_INNER`], are computed as dot products along the inner dimension.
const DOT_COLS: usize = 8;
/// See [`DOT_COLS`].
const DOT_INNER: usize = 256;
/// Values of the inner dimension per block of a weight gradient ([`gradient`]): 64 rows of a
/// 64-wide operand are 16 KiB, so both operands' blocks stay in L1.
const GRADIENT_BLOCK: usize = 64;
/// Outputs narrower than this are computed transposed when the left operand allows it
/// (most lanes of a vector would be idle otherwise).
const NARROW: usize = 16;

/// Rows held in registers at a time for `v` vectors per row: 24 accumulators (12 for one
/// vector, enough to hide the multiply-add latency).
const fn rows_for(v: usize) -> usize {
    match v {
        1 | 2 => 12,
        3 => 8,
        _ => 6,
    }
}

/// Whether the kernel may run at all: `f32` on a processor with AVX-512, or with AVX2 and
/// FMA ([`avx2`], the same bits).
fn available<T: Real>() -> bool {
    TypeId::of::<T>() == TypeId::of::<f32>() && isa().is_some()
}

/// The instruction sets the kernel is written for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Isa {
    Avx512,
    Avx2,
}

/// The processor's: AVX-512 where it has it, else AVX2 with FMA, else none. (Not
/// [`super::simd::wide_available`]: the tests that compare the element-wise kernels' two
/// builds switch that off, and the products must stay the same meanwhile.)
#[cfg(target_arch = "x86_64")]
fn isa() -> Option<Isa> {
    #[cfg(test)]
    if let Some(forced) = FORCED.get() {
        return Some(forced);
    }
    if std::arch::is_x86_feature_detected!("avx512f") {
        Some(Isa::Avx512)
    } else if std::arch::is_x86_feature_detected!("avx2")
        && std::arch::is_x86_feature_detected!("fma")
    {
        Some(Isa::Avx2)
    } else {
        None
    }
}

#[cfg(not(target_arch = "x86_64"))]
fn isa() -> Option<Isa> {
    None
}

#[cfg(test)]
thread_local! {
    /// Tests run the kernel of each instruction set the processor has, on one thread.
    static FORCED: std::cell::Cell<Option<Isa>> = const { std::cell::Cell::new(None) };
}

/// The kernel re-reads the right operand's rows for every block of output rows: cheap while
/// a panel of them stays in L1 (a short inner dimension) or when there are few output rows
/// (a weight gradient: rows = fan-in, inner = batch). Large square products are the `gemm`
/// crate's.
fn short(rows: usize, inner: usize) -> bool {
    inner <= 256 || rows <= 128
}

/// `dst = then(lhs · rhs)` when the kernel takes this product; returns `false` and leaves
/// `dst` alone otherwise. It takes, for `f32` on AVX-512 ([`available`]):
/// - products whose output and right operand are row-major (column stride 1), computed as
///   they are;
/// - narrow ones (`dst.cols ≤ 8`, inner dimension ≤ 256) of a row-major left operand, as dot
///   products, whatever the right operand's layout;
/// - narrow ones (`dst.cols < 16`, only [`Then::Store`] and [`Then::Add`]) whose left operand
///   is the transpose of a row-major matrix (a weight gradient `Xᵀ·Δ`), computed as
///   `dstᵀ = rhsᵀ · lhsᵀ`: the batch becomes the wide dimension;
///
/// each only when the inner dimension or the output height is short ([`short`]).
pub(crate) fn product<T: Real>(
    dst: &mut MatMut<'_, T>,
    lhs: MatRef<'_, T>,
    rhs: MatRef<'_, T>,
    then: Then<'_, T>,
) -> bool {
    let (m, n, k) = (dst.rows, dst.cols, lhs.cols);
    assert!(
        lhs.rows == m && rhs.rows == k && rhs.cols == n,
        "panel: shapes"
    );
    if m == 0 || n == 0 || !available::<T>() {
        return false;
    }
    let plain_epilogue = matches!(then, Then::Store | Then::Add);
    let transposed = n < NARROW && m >= NARROW && lhs.row_stride == 1 && plain_epilogue;
    let dot = n <= DOT_COLS && k <= DOT_INNER && lhs.col_stride == 1;
    let direct = dst.col_stride == 1 && (rhs.col_stride == 1 || dot);
    if !(transposed && short(n, k) || direct && short(m, k)) {
        return false;
    }
    use crate::linalg::extent;
    assert!(extent(m, n, dst.row_stride, dst.col_stride) <= dst.data.len());
    assert!(extent(m, k, lhs.row_stride, lhs.col_stride) <= lhs.data.len());
    assert!(extent(k, n, rhs.row_stride, rhs.col_stride) <= rhs.data.len());
    match then {
        Then::Bias { bias, .. } => assert_eq!(bias.len(), n, "panel: bias length"),
        Then::Mask(act) => assert!(extent(m, n, dst.row_stride, 1) <= act.len()),
        Then::Store | Then::Add => {}
    }
    #[cfg(target_arch = "x86_64")]
    {
        // SAFETY: `available` checked that T is f32, so the slices are f32 slices.
        let cast = |s: &[T]| unsafe { &*(s as *const [T] as *const [f32]) };
        let then = match then {
            Then::Store => Then::Store,
            Then::Add => Then::Add,
            Then::Bias { bias, relu } => Then::Bias {
                bias: cast(bias),
                relu,
            },
            Then::Mask(act) => Then::Mask(cast(act)),
        };
        let (a, b) = (cast(lhs.data).as_ptr(), cast(rhs.data).as_ptr());
        // SAFETY: as above.
        let c = unsafe { &mut *(dst.data as *mut [T] as *mut [f32]) }.as_mut_ptr();
        let (op, rows, cols) = if transposed {
            let op = Operands {
                a: b,
                a_rs: rhs.col_stride,
                a_cs: rhs.row_stride,
                b: a,
                b_rs: lhs.col_stride,
                b_cs: 1,
                c,
                c_rs: dst.col_stride,
                c_cs: dst.row_stride,
                k,
            };
            (op, n, m)
        } else {
            let op = Operands {
                a,
                a_rs: lhs.row_stride,
                a_cs: lhs.col_stride,
                b,
                b_rs: rhs.row_stride,
                b_cs: rhs.col_stride,
                c,
                c_rs: dst.row_stride,
                c_cs: 1,
                k,
            };
            (op, m, n)
        };
        // SAFETY: `available` checked the processor's features (`isa`); the assertions
        // above keep every access inside the slices, and `dst` is borrowed mutably, so it
        // aliases neither operand.
        unsafe {
            match isa() {
                Some(Isa::Avx512) => x86::run(&op, rows, cols, then),
                _ => avx2::run(&op, rows, cols, then),
            }
        };
        true
    }
    #[cfg(not(target_arch = "x86_64"))]
    unreachable!("available() is false off x86_64")
}

/// A weight gradient and its bias gradient in one pass: `dst = lhs · rhs` and `sums = Σ_k
/// rhs[k]` (the column sums of `rhs`), the same bits as [`product`] with [`Then::Store`]
/// followed by `simd::column_sums(rhs, sums)`; see `x86::gradient`. Returns `false` and
/// leaves both alone where [`product`] would not take the shape as it is (outputs narrower
/// than 16 columns included) or `rhs` is not row-major.
pub(crate) fn gradient<T: Real>(
    dst: &mut MatMut<'_, T>,
    lhs: MatRef<'_, T>,
    rhs: MatRef<'_, T>,
    sums: &mut [T],
) -> bool {
    let (m, n, k) = (dst.rows, dst.cols, lhs.cols);
    assert!(
        lhs.rows == m && rhs.rows == k && rhs.cols == n && sums.len() == n,
        "panel: gradient shapes"
    );
    let direct = dst.col_stride == 1 && rhs.col_stride == 1 && n >= NARROW;
    if m == 0 || !available::<T>() || !direct || !short(m, k) {
        return false;
    }
    use crate::linalg::extent;
    assert!(extent(m, n, dst.row_stride, dst.col_stride) <= dst.data.len());
    assert!(extent(m, k, lhs.row_stride, lhs.col_stride) <= lhs.data.len());
    assert!(extent(k, n, rhs.row_stride, rhs.col_stride) <= rhs.data.len());
    #[cfg(target_arch = "x86_64")]
    {
        // SAFETY: `available` checked that T is f32.
        let cast = |s: &[T]| unsafe { &*(s as *const [T] as *const [f32]) };
        let op = Operands {
            a: cast(lhs.data).as_ptr(),
            a_rs: lhs.row_stride,
            a_cs: lhs.col_stride,
            b: cast(rhs.data).as_ptr(),
            b_rs: rhs.row_stride,
            b_cs: 1,
            // SAFETY: as above.
            c: unsafe { &mut *(dst.data as *mut [T] as *mut [f32]) }.as_mut_ptr(),
            c_rs: dst.row_stride,
            c_cs: 1,
            k,
        };
        // SAFETY: as above.
        let sums = unsafe { &mut *(sums as *mut [T] as *mut [f32]) };
        // SAFETY: `available` checked the processor's features (`isa`); the assertions
        // above keep every access inside the slices, and `dst` and `sums` are borrowed
        // mutably.
        unsafe {
            match isa() {
                Some(Isa::Avx512) => x86::gradient(&op, m, n, sums.as_mut_ptr()),
                _ => avx2::gradient(&op, m, n, sums.as_mut_ptr()),
            }
        };
        true
    }
    #[cfg(not(target_arch = "x86_64"))]
    unreachable!("available() is false off x86_64")
}

/// Raw operands of one product: element (r, c) of the left operand is `a[r·a_rs + c·a_cs]`,
/// of the right one `b[r·b_rs + c·b_cs]`, of the output `c[r·c_rs + c·c_cs]`; `k` is the inner
/// dimension. An output with `c_cs ≠ 1` takes only [`Then::Store`] and [`Then::Add`]; a right
/// operand with `b_cs ≠ 1` only the dot-product path.
#[cfg(target_arch = "x86_64")]
#[derive(Clone, Copy)]
struct Operands {
    a: *const f32,
    a_rs: usize,
    a_cs: usize,
    b: *const f32,
    b_rs: usize,
    b_cs: usize,
    c: *mut f32,
    c_rs: usize,
    c_cs: usize,
    k: usize,
}

#[cfg(target_arch = "x86_64")]
mod avx2;

/// Whether an `n`-column product goes the dot-product way in either kernel: a row-major left
/// operand and output, at most [`DOT_COLS`] columns, an inner dimension of at most
/// [`DOT_INNER`].
#[cfg(target_arch = "x86_64")]
fn dot_path(op: &Operands, n: usize) -> bool {
    op.a_cs == 1 && n <= DOT_COLS && op.k <= DOT_INNER && op.c_cs == 1
}

#[cfg(target_arch = "x86_64")]
mod x86 {
    use super::{dot_path, rows_for, Operands, Then, DOT_COLS, DOT_INNER, GRADIENT_BLOCK, PANEL};
    use std::arch::x86_64::*;

    // Epilogues, as const parameters so that each block's code is straight-line.
    pub(super) const STORE: u8 = 0;
    pub(super) const ADD: u8 = 1;
    pub(super) const BIAS: u8 = 2;
    pub(super) const BIAS_RELU: u8 = 3;
    pub(super) const MASK: u8 = 4;
    pub(super) const STRIDED_STORE: u8 = 5;
    pub(super) const STRIDED_ADD: u8 = 6;
    /// Like `STORE`, but each element's chain starts from the value in `dst` (its partial
    /// chain over the earlier blocks of `k`) instead of zero: a weight gradient's later
    /// blocks ([`gradient`]).
    pub(super) const RESUME: u8 = 7;

    /// The epilogue's constant and its operand (bias or activations), if any.
    pub(super) fn epilogue(then: Then<'_, f32>, strided: bool) -> (u8, *const f32) {
        let none = std::ptr::null();
        match (then, strided) {
            (Then::Store, false) => (STORE, none),
            (Then::Add, false) => (ADD, none),
            (Then::Store, true) => (STRIDED_STORE, none),
            (Then::Add, true) => (STRIDED_ADD, none),
            (Then::Bias { bias, relu }, _) => (if relu { BIAS_RELU } else { BIAS }, bias.as_ptr()),
            (Then::Mask(act), _) => (MASK, act.as_ptr()),
        }
    }

    /// All column panels and row blocks of one product.
    ///
    /// # Safety
    /// The processor has AVX-512F, and the pointers address every output element this call
    /// writes and every element it reads, the epilogue's included ([`Operands`], as
    /// `matmul_then` builds them).
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn run(op: &Operands, m: usize, n: usize, then: Then<'_, f32>) {
        let (e, aux) = epilogue(then, op.c_cs != 1);
        // SAFETY: for the whole body, forwarded from the caller.
        unsafe {
            if dot_path(op, n) {
                macro_rules! by_width {
                    ($e:ident) => {
                        match n {
                            1 => dots::<$e, 1, 16>(op, m, aux),
                            2 => dots::<$e, 2, 8>(op, m, aux),
                            3 => dots::<$e, 3, 5>(op, m, aux),
                            4 => dots::<$e, 4, 4>(op, m, aux),
                            5 => dots::<$e, 5, 3>(op, m, aux),
                            6 => dots::<$e, 6, 2>(op, m, aux),
                            7 => dots::<$e, 7, 2>(op, m, aux),
                            _ => dots::<$e, 8, 2>(op, m, aux),
                        }
                    };
                }
                return match e {
                    STORE => by_width!(STORE),
                    ADD => by_width!(ADD),
                    BIAS => by_width!(BIAS),
                    BIAS_RELU => by_width!(BIAS_RELU),
                    _ => by_width!(MASK),
                };
            }
            panels(op, m, n, e, aux);
        }
    }

    /// The column panels of one product with epilogue `e`.
    ///
    /// # Safety
    /// The processor has AVX-512F, and the pointers address every output element this call
    /// writes and every element it reads, the epilogue's included ([`Operands`], as
    /// `matmul_then` builds them).
    #[target_feature(enable = "avx512f")]
    #[inline]
    unsafe fn panels(op: &Operands, m: usize, n: usize, e: u8, aux: *const f32) {
        // SAFETY: for the whole body, forwarded from the caller.
        unsafe {
            let mut n0 = 0;
            while n0 < n {
                let width = (n - n0).min(PANEL);
                let tail: __mmask16 = match width % 16 {
                    0 => 0xFFFF,
                    w => (1u16 << w) - 1,
                };
                macro_rules! by_epilogue {
                    ($v:literal) => {
                        match e {
                            STORE => rows::<$v, STORE>(op, m, n0, tail, aux),
                            ADD => rows::<$v, ADD>(op, m, n0, tail, aux),
                            BIAS => rows::<$v, BIAS>(op, m, n0, tail, aux),
                            BIAS_RELU => rows::<$v, BIAS_RELU>(op, m, n0, tail, aux),
                            MASK => rows::<$v, MASK>(op, m, n0, tail, aux),
                            STRIDED_STORE => rows::<$v, STRIDED_STORE>(op, m, n0, tail, aux),
                            RESUME => rows::<$v, RESUME>(op, m, n0, tail, aux),
                            _ => rows::<$v, STRIDED_ADD>(op, m, n0, tail, aux),
                        }
                    };
                }
                match width.div_ceil(16) {
                    1 => by_epilogue!(1),
                    2 => by_epilogue!(2),
                    3 => by_epilogue!(3),
                    _ => by_epilogue!(4),
                }
                n0 += PANEL;
            }
        }
    }

    /// A weight gradient `dst = lhs · rhs` and its bias gradient `sums = Σ_k rhs[k]` (the
    /// column sums of `rhs`), in blocks of [`GRADIENT_BLOCK`] values of `k`: each block of
    /// both operands stays in L1 while every row block of `dst` uses it (a 256-row piece of a
    /// 64-wide layer is 64 KiB per operand, more than L1 holds), and each element's chain of
    /// multiply-adds goes on from the block before (stored and reloaded: the same bits as one
    /// pass over `k`). The sums are added row by row in order, as `simd::column_sums` adds
    /// them. `sums` has `n` elements; row-major `dst` and `rhs`.
    ///
    /// # Safety
    /// The processor has AVX-512F, and the pointers address every output element this call
    /// writes and every element it reads, the epilogue's included ([`Operands`], as
    /// `matmul_then` builds them).
    #[target_feature(enable = "avx512f")]
    pub(super) unsafe fn gradient(op: &Operands, m: usize, n: usize, sums: *mut f32) {
        let blocks = op.k.div_ceil(GRADIENT_BLOCK).max(1);
        // SAFETY: for the whole body, forwarded from the caller; each block's operands are the
        // caller's shifted by whole rows of `k` that it covers.
        unsafe {
            for kb in 0..blocks {
                let k0 = kb * GRADIENT_BLOCK;
                let sub = Operands {
                    a: op.a.add(k0 * op.a_cs),
                    b: op.b.add(k0 * op.b_rs),
                    k: (op.k - k0).min(GRADIENT_BLOCK),
                    ..*op
                };
                let mut c0 = 0;
                while c0 < n {
                    let mk: __mmask16 = match n - c0 {
                        w if w >= 16 => 0xFFFF,
                        w => (1u16 << w) - 1,
                    };
                    let at = sums.add(c0);
                    let mut s = if kb == 0 {
                        _mm512_setzero_ps()
                    } else {
                        _mm512_maskz_loadu_ps(mk, at)
                    };
                    for kk in 0..sub.k {
                        s = _mm512_add_ps(
                            s,
                            _mm512_maskz_loadu_ps(mk, sub.b.add(kk * sub.b_rs + c0)),
                        );
                    }
                    _mm512_mask_storeu_ps(at, mk, s);
                    c0 += 16;
                }
                let e = if kb == 0 { STORE } else { RESUME };
                panels(&sub, m, n, e, std::ptr::null());
            }
        }
    }

    /// The row blocks of one panel of `V` vectors.
    ///
    /// # Safety
    /// The processor has AVX-512F, and the pointers address every output element this call
    /// writes and every element it reads, the epilogue's included ([`Operands`], as
    /// `matmul_then` builds them).
    #[target_feature(enable = "avx512f")]
    #[inline]
    unsafe fn rows<const V: usize, const E: u8>(
        op: &Operands,
        m: usize,
        n0: usize,
        tail: __mmask16,
        aux: *const f32,
    ) {
        let mut r0 = 0;
        // SAFETY: forwarded from the caller.
        unsafe {
            macro_rules! blocks {
                ($full:literal; $($n:literal)*) => {{
                    while r0 + $full <= m {
                        block::<$full, V, E>(op, r0, n0, tail, aux);
                        r0 += $full;
                    }
                    match m - r0 {
                        0 => {}
                        $($n => block::<$n, V, E>(op, r0, n0, tail, aux),)*
                        _ => unreachable!("fewer than {} rows left", $full),
                    }
                }};
            }
            match rows_for(V) {
                12 => blocks!(12; 1 2 3 4 5 6 7 8 9 10 11),
                8 => blocks!(8; 1 2 3 4 5 6 7),
                _ => blocks!(6; 1 2 3 4 5),
            }
        }
    }

    /// Output rows `r0 .. r0 + R`, columns `n0 .. n0 + 16·V` (the last vector masked by
    /// `tail`): `R·V` accumulators, one fused multiply-add chain per element over `k`, then
    /// epilogue `E` straight from the registers.
    ///
    /// # Safety
    /// The processor has AVX-512F, and the pointers address every output element this call
    /// writes and every element it reads, the epilogue's included ([`Operands`], as
    /// `matmul_then` builds them).
    #[target_feature(enable = "avx512f")]
    #[inline]
    unsafe fn block<const R: usize, const V: usize, const E: u8>(
        op: &Operands,
        r0: usize,
        n0: usize,
        tail: __mmask16,
        aux: *const f32,
    ) {
        let mask = |v: usize| if v + 1 == V { tail } else { 0xFFFF };
        let mut acc = [[_mm512_setzero_ps(); V]; R];
        // SAFETY: for the whole body, the caller's bounds checks cover rows r0..r0+R, columns
        // n0..n0+16·V under the masks, and k = 0..op.k.
        unsafe {
            if E == RESUME {
                for (r, acc) in acc.iter_mut().enumerate() {
                    let at = op.c.add((r0 + r) * op.c_rs + n0);
                    for (v, acc) in acc.iter_mut().enumerate() {
                        *acc = _mm512_maskz_loadu_ps(mask(v), at.add(16 * v));
                    }
                }
            }
            let a0 = op.a.add(r0 * op.a_rs);
            let b0 = op.b.add(n0);
            for kk in 0..op.k {
                let bp = b0.add(kk * op.b_rs);
                let mut bv = [_mm512_setzero_ps(); V];
                for (v, b) in bv.iter_mut().enumerate() {
                    *b = _mm512_maskz_loadu_ps(mask(v), bp.add(16 * v));
                }
                let ap = a0.add(kk * op.a_cs);
                for (r, acc) in acc.iter_mut().enumerate() {
                    let s = _mm512_set1_ps(*ap.add(r * op.a_rs));
                    for (acc, &b) in acc.iter_mut().zip(&bv) {
                        *acc = _mm512_fmadd_ps(s, b, *acc);
                    }
                }
            }
            let zero = _mm512_setzero_ps();
            if E == STRIDED_STORE || E == STRIDED_ADD {
                // A transposed output: element by element.
                let width = 16 * (V - 1) + tail.count_ones() as usize;
                for (r, acc) in acc.iter().enumerate() {
                    let mut row = [0.0f32; PANEL];
                    for (v, &y) in acc.iter().enumerate() {
                        _mm512_storeu_ps(row.as_mut_ptr().add(16 * v), y);
                    }
                    for (c, &y) in row[..width].iter().enumerate() {
                        let p = op.c.add((r0 + r) * op.c_rs + (n0 + c) * op.c_cs);
                        *p = if E == STRIDED_ADD { *p + y } else { y };
                    }
                }
                return;
            }
            for (r, acc) in acc.iter().enumerate() {
                let at = (r0 + r) * op.c_rs + n0;
                for (v, &y) in acc.iter().enumerate() {
                    let (mk, off) = (mask(v), at + 16 * v);
                    let y = match E {
                        ADD => _mm512_add_ps(_mm512_maskz_loadu_ps(mk, op.c.add(off)), y),
                        BIAS | BIAS_RELU => {
                            let y =
                                _mm512_add_ps(y, _mm512_maskz_loadu_ps(mk, aux.add(off - at + n0)));
                            if E == BIAS_RELU {
                                _mm512_max_ps(y, zero)
                            } else {
                                y
                            }
                        }
                        MASK => {
                            let a = _mm512_maskz_loadu_ps(mk, aux.add(off));
                            _mm512_maskz_mov_ps(_mm512_cmp_ps_mask::<_CMP_GT_OQ>(a, zero), y)
                        }
                        _ => y,
                    };
                    _mm512_mask_storeu_ps(op.c.add(off), mk, y);
                }
            }
        }
    }

    /// Narrow outputs (`n ≤ DOT_COLS`) of a row-major left operand: each element a dot
    /// product along `k` in 16 lanes (one multiply-add chain per lane, over the 16-wide
    /// chunks of `k` in order), then summed across the lanes as `_mm512_reduce_add_ps` sums
    /// them ([`sum_lanes`]). `R` rows go through together (`R·N ≤ 16` dot products, their
    /// lanes summed eight vectors at a time), the rows left over one by one. The right
    /// operand's columns are read in place when it is column-major (a transposed view:
    /// `b_rs == 1`), else first gathered into rows.
    ///
    /// # Safety
    /// The processor has AVX-512F, and the pointers address every output element this call
    /// writes and every element it reads, the epilogue's included ([`Operands`], as
    /// `matmul_then` builds them).
    #[target_feature(enable = "avx512f")]
    #[inline]
    unsafe fn dots<const E: u8, const N: usize, const R: usize>(
        op: &Operands,
        m: usize,
        aux: *const f32,
    ) {
        let k = op.k;
        let chunks = k.div_ceil(16);
        let tail: __mmask16 = match k % 16 {
            0 => 0xFFFF,
            w => (1u16 << w) - 1,
        };
        let mut copy = std::mem::MaybeUninit::<[f32; DOT_COLS * DOT_INNER]>::uninit();
        // SAFETY: for the whole body, the caller's bounds checks cover rows 0..m, columns 0..n
        // and k = 0..op.k; the last chunk of every column is read under `tail`, so neither
        // an in-place column nor the copy is read past its k elements.
        unsafe {
            let (cols, col_stride) = if op.b_rs == 1 {
                (op.b, op.b_cs)
            } else {
                // Sixteen elements of a column at a time, by gathers (32-bit offsets).
                let dst = copy.as_mut_ptr() as *mut f32;
                assert!(
                    op.b_rs < 1 << 26,
                    "panel: row stride too large for a gather"
                );
                let step = _mm512_set1_epi32(op.b_rs as i32);
                let lanes = _mm512_mullo_epi32(
                    _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15),
                    step,
                );
                for c in 0..N {
                    for ch in 0..chunks {
                        let mk = if ch + 1 == chunks { tail } else { 0xFFFF };
                        let from = op.b.add(16 * ch * op.b_rs + c * op.b_cs);
                        let v = _mm512_mask_i32gather_ps::<4>(_mm512_setzero_ps(), mk, lanes, from);
                        _mm512_mask_storeu_ps(dst.add(c * DOT_INNER + 16 * ch), mk, v);
                    }
                }
                (dst as *const f32, DOT_INNER)
            };
            // The bias of each output in a group of rows (column j mod N), and zero.
            let zero = _mm512_setzero_ps();
            let biases = if E == BIAS || E == BIAS_RELU {
                let pattern: [f32; 16] = std::array::from_fn(|j| *aux.add(j % N));
                _mm512_loadu_ps(pattern.as_ptr())
            } else {
                zero
            };
            let mut r0 = 0;
            while r0 < m {
                // R rows at a time (R·N ≤ 16 sums), then one at a time.
                let rows = if m - r0 >= R { R } else { 1 };
                let a = op.a.add(r0 * op.a_rs);
                let sums = if rows == R {
                    dot_sums::<N, R>(a, op.a_rs, cols, col_stride, chunks, tail)
                } else {
                    dot_sums::<N, 1>(a, op.a_rs, cols, col_stride, chunks, tail)
                };
                let at = r0 * op.c_rs;
                if op.c_rs == N {
                    // Dense rows: the sums are the outputs in order, one vector.
                    let mk: __mmask16 = ((1u32 << (rows * N)) - 1) as __mmask16;
                    let y = match E {
                        ADD => _mm512_add_ps(_mm512_maskz_loadu_ps(mk, op.c.add(at)), sums),
                        BIAS => _mm512_add_ps(sums, biases),
                        BIAS_RELU => _mm512_max_ps(_mm512_add_ps(sums, biases), zero),
                        MASK => {
                            let act = _mm512_maskz_loadu_ps(mk, aux.add(at));
                            _mm512_maskz_mov_ps(_mm512_cmp_ps_mask::<_CMP_GT_OQ>(act, zero), sums)
                        }
                        _ => sums,
                    };
                    _mm512_mask_storeu_ps(op.c.add(at), mk, y);
                } else {
                    let mut y = [0.0f32; 16];
                    _mm512_storeu_ps(y.as_mut_ptr(), sums);
                    for i in 0..rows {
                        let r = r0 + i;
                        for c in 0..N {
                            let p = op.c.add(r * op.c_rs + c);
                            let y = y[i * N + c];
                            *p = match E {
                                ADD => *p + y,
                                BIAS => y + *aux.add(c),
                                BIAS_RELU => {
                                    let v = y + *aux.add(c);
                                    if v > 0.0 {
                                        v
                                    } else {
                                        0.0
                                    }
                                }
                                MASK => {
                                    if *aux.add(r * op.c_rs + c) > 0.0 {
                                        y
                                    } else {
                                        0.0
                                    }
                                }
                                _ => y,
                            };
                        }
                    }
                }
                r0 += rows;
            }
        }
    }

    /// The lane sums of the dot products of `R` rows of a left operand (from `a`, `a_rs`
    /// apart) with `N` columns (from `cols`, `col_stride` apart) over `chunks` chunks of 16,
    /// the last under `tail`: lane `i·N + c` for row `i` and column `c` (`R·N ≤ 16`).
    ///
    /// # Safety
    /// The caller's bounds cover the rows, the columns and the chunks.
    #[target_feature(enable = "avx512f")]
    #[inline]
    unsafe fn dot_sums<const N: usize, const R: usize>(
        a: *const f32,
        a_rs: usize,
        cols: *const f32,
        col_stride: usize,
        chunks: usize,
        tail: __mmask16,
    ) -> __m512 {
        let mut acc = [_mm512_setzero_ps(); 16];
        // SAFETY: forwarded from the caller.
        unsafe {
            // Whole chunks with plain loads (which the multiply-adds take as operands), then
            // the last one under its mask.
            let whole = if tail == 0xFFFF { chunks } else { chunks - 1 };
            for ch in 0..whole {
                let w: [__m512; N] =
                    std::array::from_fn(|c| _mm512_loadu_ps(cols.add(c * col_stride + 16 * ch)));
                for i in 0..R {
                    let x = _mm512_loadu_ps(a.add(i * a_rs + 16 * ch));
                    for c in 0..N {
                        acc[i * N + c] = _mm512_fmadd_ps(x, w[c], acc[i * N + c]);
                    }
                }
            }
            if whole < chunks {
                let ch = whole;
                let w: [__m512; N] = std::array::from_fn(|c| {
                    _mm512_maskz_loadu_ps(tail, cols.add(c * col_stride + 16 * ch))
                });
                for i in 0..R {
                    let x = _mm512_maskz_loadu_ps(tail, a.add(i * a_rs + 16 * ch));
                    for c in 0..N {
                        acc[i * N + c] = _mm512_fmadd_ps(x, w[c], acc[i * N + c]);
                    }
                }
            }
        }
        let (lo, hi) = acc.split_at(8);
        let lo = sum_lanes(lo.try_into().unwrap());
        let hi = if R * N > 8 {
            sum_lanes(hi.try_into().unwrap())
        } else {
            _mm512_setzero_ps()
        };
        // Sum j of a group of eight sits in lane 4j (j < 4) or 4(j − 4) + 2.
        let order = _mm512_setr_epi32(0, 4, 8, 12, 2, 6, 10, 14, 16, 20, 24, 28, 18, 22, 26, 30);
        _mm512_permutex2var_ps(lo, order, hi)
    }

    /// The sums of the 16 lanes of each of eight vectors, each added in the order of
    /// `_mm512_reduce_add_ps` (lane `i` with `i + 8`, then `i + 4`, `i + 2`, `i + 1`), so the
    /// same bits; the vectors are interleaved so that each step of shuffles and additions
    /// serves several of them. The sum of vector `j` is in lane `4j` for `j < 4` and in lane
    /// `4(j − 4) + 2` for the others.
    #[target_feature(enable = "avx512f")]
    #[inline]
    pub(super) fn sum_lanes(v: &[__m512; 8]) -> __m512 {
        // Lanes i and i + 8 of two vectors: (a lo, b lo) + (a hi, b hi).
        let halves = |a, b| {
            _mm512_add_ps(
                _mm512_shuffle_f32x4::<0x44>(a, b),
                _mm512_shuffle_f32x4::<0xEE>(a, b),
            )
        };
        let s01 = halves(v[0], v[1]);
        let s23 = halves(v[2], v[3]);
        let s45 = halves(v[4], v[5]);
        let s67 = halves(v[6], v[7]);
        // Lanes i and i + 4: four vectors in 128-bit quarters.
        let quarters = |x, y| {
            _mm512_add_ps(
                _mm512_shuffle_f32x4::<0x88>(x, y),
                _mm512_shuffle_f32x4::<0xDD>(x, y),
            )
        };
        let q0 = quarters(s01, s23);
        let q1 = quarters(s45, s67);
        // Lanes i and i + 2, then i and i + 1, inside each quarter: vectors j and j + 4 in
        // quarter j.
        let pairs = _mm512_add_ps(
            _mm512_shuffle_ps::<0x44>(q0, q1),
            _mm512_shuffle_ps::<0xEE>(q0, q1),
        );
        _mm512_add_ps(pairs, _mm512_shuffle_ps::<0xB1>(pairs, pairs))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kernels::simd;
    use crate::rng::Rng;

    /// Runs `check` with the kernel of each instruction set this processor has (AVX-512 and
    /// AVX2 on a processor with AVX-512): both must pass the same checks of exact bits.
    fn each_isa(check: fn()) {
        #[cfg(target_arch = "x86_64")]
        {
            let has = |f: &str| match f {
                "avx512f" => std::arch::is_x86_feature_detected!("avx512f"),
                _ => {
                    std::arch::is_x86_feature_detected!("avx2")
                        && std::arch::is_x86_feature_detected!("fma")
                }
            };
            for (isa, feature) in [(Isa::Avx512, "avx512f"), (Isa::Avx2, "avx2")] {
                if has(feature) {
                    FORCED.set(Some(isa));
                    check();
                    FORCED.set(None);
                }
            }
        }
        check();
    }

    fn fill(n: usize, rng: &mut Rng) -> Vec<f32> {
        (0..n).map(|_| rng.uniform(-1.0, 1.0) as f32).collect()
    }

    /// Every shape class (row tails 1–5, masked column tails, several panels, strided and
    /// transposed left operands) against f64 loops; the epilogues exactly as the element-wise
    /// kernels would apply them; and a row's bits independent of the rows around it.
    #[test]
    fn products_match_f64_loops_and_rows_do_not_depend_on_their_neighbours() {
        each_isa(products_match_f64_loops_and_rows_do_not_depend_on_their_neighbours_here);
    }

    fn products_match_f64_loops_and_rows_do_not_depend_on_their_neighbours_here() {
        if !available::<f32>() {
            eprintln!("no AVX-512 here: the panel kernel is not used");
            return;
        }
        let mut rng = Rng::new(9);
        let shapes = [
            (13, 64, 69),
            (6, 16, 1),
            (5, 40, 7),
            (29, 150, 18),
            (1, 64, 64),
            (1, 64, 18),
            (1, 150, 33),
            (27, 5, 33),
            (29, 5, 64),
            (37, 1, 64),
            (11, 3, 20),
            (9, 8, 256),
            (40, 1, 300),
            (35, 64, 1030),
        ];
        for (m, n, k) in shapes {
            for transposed in [false, true] {
                // lhs: m × k, stored row-major with stride k + 3, or as the transpose of a
                // k × m matrix (row stride 1).
                let ld = if transposed { m + 2 } else { k + 3 };
                let store = fill(ld * if transposed { k } else { m }, &mut rng);
                let lhs = if transposed {
                    MatRef::new(&store, k, m, ld).t()
                } else {
                    MatRef::new(&store, m, k, ld)
                };
                let b = fill(k * n, &mut rng);
                let rhs = MatRef::dense(&b, k, n);
                let bias = fill(n, &mut rng);
                let act = fill(m * (n + 1), &mut rng);
                // The exact product, and k·ε·Σ|terms|, a bound on an f32 sum's error.
                let want = |r: usize, c: usize| -> (f64, f64) {
                    let (sum, size) = (0..k)
                        .map(|i| {
                            let a = lhs.data[r * lhs.row_stride + i * lhs.col_stride];
                            a as f64 * b[i * n + c] as f64
                        })
                        .fold((0.0, 0.0), |(s, e), t| (s + t, e + t.abs()));
                    (sum, size * k as f64 * f32::EPSILON as f64)
                };
                let thens = [
                    Then::Store,
                    Then::Add,
                    Then::Bias {
                        bias: &bias,
                        relu: true,
                    },
                    Then::Bias {
                        bias: &bias,
                        relu: false,
                    },
                    Then::Mask(&act),
                ];
                for then in thens {
                    let narrow_t = n < NARROW && m >= NARROW && transposed;
                    if narrow_t && !matches!(then, Then::Store | Then::Add) {
                        continue;
                    }
                    let mut out = vec![0.5f32; m * (n + 1)];
                    let mut dst = MatMut::new(&mut out, m, n, n + 1);
                    assert!(product(&mut dst, lhs, rhs, then));
                    let mut plain = vec![0.5f32; m * (n + 1)];
                    assert!(product(
                        &mut MatMut::new(&mut plain, m, n, n + 1),
                        lhs,
                        rhs,
                        Then::Store
                    ));
                    for r in 0..m {
                        for c in 0..n {
                            let (got, p) = (out[r * (n + 1) + c], plain[r * (n + 1) + c]);
                            let (w, bound) = want(r, c);
                            assert!((p as f64 - w).abs() <= bound, "{p} vs {w}");
                            // Outside the dot-product path every element is one multiply-add
                            // chain over k in order (also across the chunks of a long k).
                            let dot = n <= DOT_COLS && k <= DOT_INNER && !transposed;
                            let a = |i: usize| lhs.data[r * lhs.row_stride + i * lhs.col_stride];
                            let exact = if dot {
                                // Inside the dot-product path: one chain per lane over the
                                // chunks of 16, then lane i + 8 added to lane i, then i + 4,
                                // i + 2 and i + 1 (the order of `_mm512_reduce_add_ps`).
                                let mut lanes: Vec<f32> = (0..16)
                                    .map(|l| {
                                        (l..k)
                                            .step_by(16)
                                            .fold(0.0f32, |acc, i| a(i).mul_add(b[i * n + c], acc))
                                    })
                                    .collect();
                                for half in [8, 4, 2, 1] {
                                    for l in 0..half {
                                        lanes[l] += lanes[l + half];
                                    }
                                }
                                lanes[0]
                            } else {
                                (0..k).fold(0.0f32, |acc, i| a(i).mul_add(b[i * n + c], acc))
                            };
                            assert_eq!(p.to_bits(), exact.to_bits(), "({r}, {c}) of {m}×{n}×{k}");
                            let expect = match then {
                                Then::Store => p,
                                Then::Add => 0.5 + p,
                                Then::Bias { relu, .. } => {
                                    let mut v = [p];
                                    simd::bias_act(&mut v, &bias[c..c + 1], relu);
                                    v[0]
                                }
                                Then::Mask(act) => {
                                    let mut v = [p];
                                    simd::relu_mask(&mut v, &act[r * (n + 1) + c..][..1]);
                                    v[0]
                                }
                            };
                            assert_eq!(got.to_bits(), expect.to_bits(), "({r}, {c}) {then:?}");
                        }
                        // The padding column is never written.
                        assert_eq!(out[r * (n + 1) + n], 0.5);
                    }
                    // A dense output (rows n apart) gets the same bits.
                    let act_dense: Vec<f32> =
                        (0..m * n).map(|i| act[(i / n) * (n + 1) + i % n]).collect();
                    let dense_then = match then {
                        Then::Mask(_) => Then::Mask(&act_dense),
                        t => t,
                    };
                    let mut dense = vec![0.5f32; m * n];
                    assert!(product(
                        &mut MatMut::dense(&mut dense, m, n),
                        lhs,
                        rhs,
                        dense_then
                    ));
                    for (i, d) in dense.iter().enumerate() {
                        let o = out[(i / n) * (n + 1) + i % n];
                        assert_eq!(d.to_bits(), o.to_bits(), "dense {m}×{n}×{k} {then:?}");
                    }
                    // Rows 2.. alone give the same bits as inside the whole product.
                    if m > 2 && matches!(then, Then::Store) {
                        let mut part = vec![0.0f32; (m - 2) * n];
                        let sub = if transposed {
                            MatRef::new(&store[2..], k, m - 2, ld).t()
                        } else {
                            lhs.row_band(2, m - 2)
                        };
                        assert!(product(
                            &mut MatMut::dense(&mut part, m - 2, n),
                            sub,
                            rhs,
                            then
                        ));
                        for r in 2..m {
                            assert_eq!(part[(r - 2) * n..(r - 1) * n], out[r * (n + 1)..][..n]);
                        }
                    }
                }
            }
        }
    }

    /// Eight lane sums at a time give the bits of `_mm512_reduce_add_ps`, one vector at a time,
    /// also where the order of the additions matters (magnitudes 2⁻²⁰ to 2²⁰ that cancel).
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn lane_sums_add_in_the_order_of_reduce_add() {
        use std::arch::x86_64::*;
        if isa() != Some(Isa::Avx512) {
            return;
        }
        let mut rng = Rng::new(12);
        for _ in 0..2000 {
            let lanes: Vec<f32> = (0..128)
                .map(|_| {
                    let e = rng.uniform(-20.0, 20.0).round() as i32;
                    rng.uniform(-1.0, 1.0) as f32 * 2f32.powi(e)
                })
                .collect();
            // SAFETY: the kernel's target feature is present (`available`), and every load
            // reads 16 of the 128 floats.
            unsafe {
                let v: [__m512; 8] =
                    std::array::from_fn(|j| _mm512_loadu_ps(lanes[16 * j..].as_ptr()));
                let mut sums = [0.0f32; 16];
                _mm512_storeu_ps(sums.as_mut_ptr(), x86::sum_lanes(&v));
                for (j, v) in v.iter().enumerate() {
                    let lane = if j < 4 { 4 * j } else { 4 * (j - 4) + 2 };
                    assert_eq!(
                        sums[lane].to_bits(),
                        _mm512_reduce_add_ps(*v).to_bits(),
                        "vector {j}"
                    );
                }
            }
        }
    }

    /// The AVX2 kernel's sums of four dot products' 16 lane chains (each given as the sum of
    /// its two halves) give the bits of `_mm512_reduce_add_ps`'s order: lane i + 8 added to
    /// lane i, then i + 4, i + 2 and i + 1.
    #[cfg(target_arch = "x86_64")]
    #[test]
    fn avx2_lane_sums_add_in_the_order_of_reduce_add() {
        use std::arch::x86_64::*;
        if !(std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("fma"))
        {
            return;
        }
        let mut rng = Rng::new(14);
        for _ in 0..2000 {
            let lanes: Vec<f32> = (0..64)
                .map(|_| {
                    let e = rng.uniform(-20.0, 20.0).round() as i32;
                    rng.uniform(-1.0, 1.0) as f32 * 2f32.powi(e)
                })
                .collect();
            // SAFETY: AVX2 and FMA are present (checked above); every load reads 8 of the
            // 64 floats.
            let sums = unsafe {
                let s: [__m256; 4] = std::array::from_fn(|j| {
                    let chain = lanes[16 * j..].as_ptr();
                    _mm256_add_ps(_mm256_loadu_ps(chain), _mm256_loadu_ps(chain.add(8)))
                });
                avx2::sum_lanes(&s)
            };
            for (j, lane) in [0, 4, 2, 6].into_iter().enumerate() {
                let mut chain = lanes[16 * j..16 * (j + 1)].to_vec();
                for half in [8, 4, 2, 1] {
                    for l in 0..half {
                        chain[l] += chain[l + half];
                    }
                }
                assert_eq!(sums[lane].to_bits(), chain[0].to_bits(), "vector {j}");
            }
        }
    }

    /// A weight gradient in blocks of k, with its bias gradient, gives the bits of one product
    /// and of `column_sums`, for every block count and tail (k = 0 included: zeros).
    #[test]
    fn gradients_in_blocks_of_k_are_one_product_and_its_column_sums() {
        each_isa(gradients_in_blocks_of_k_are_one_product_and_its_column_sums_here);
    }

    fn gradients_in_blocks_of_k_are_one_product_and_its_column_sums_here() {
        if !available::<f32>() {
            return;
        }
        let mut rng = Rng::new(13);
        for (m, n, k) in [
            (64, 64, 256),
            (69, 64, 200),
            (18, 64, 65),
            (13, 70, 64),
            (6, 150, 130),
            (1, 16, 1),
            (5, 32, 0),
        ] {
            for transposed in [false, true] {
                let x = fill(k * m + 3, &mut rng);
                let lhs = if transposed {
                    MatRef::dense(&x[..k * m], k, m).t()
                } else {
                    MatRef::dense(&x[..k * m], m, k)
                };
                let d = fill(k * n, &mut rng);
                let rhs = MatRef::dense(&d, k, n);
                let mut want = vec![0.5f32; m * n];
                let mut want_sums = vec![0.5f32; n];
                assert!(product(
                    &mut MatMut::dense(&mut want, m, n),
                    lhs,
                    rhs,
                    Then::Store
                ));
                simd::column_sums(&d, &mut want_sums);
                let mut got = vec![0.25f32; m * n];
                let mut sums = vec![0.25f32; n];
                assert!(gradient(
                    &mut MatMut::dense(&mut got, m, n),
                    lhs,
                    rhs,
                    &mut sums
                ));
                let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                assert_eq!(
                    bits(&got),
                    bits(&want),
                    "{m}×{n}×{k} transposed {transposed}"
                );
                assert_eq!(bits(&sums), bits(&want_sums), "{m}×{n}×{k}");
            }
        }
        // Narrow outputs are left to the plain path.
        let (x, d) = (vec![1.0f32; 64 * 8], vec![1.0f32; 64 * 8]);
        let mut out = vec![0.0f32; 64];
        assert!(!gradient(
            &mut MatMut::dense(&mut out, 8, 8),
            MatRef::dense(&x, 64, 8).t(),
            MatRef::dense(&d, 64, 8),
            &mut [0.0; 8]
        ));
    }

    /// Narrow weight gradients computed transposed, into a row-major or a column-major output.
    #[test]
    fn narrow_transposed_products_write_either_layout() {
        each_isa(narrow_transposed_products_write_either_layout_here);
    }

    fn narrow_transposed_products_write_either_layout_here() {
        if !available::<f32>() {
            return;
        }
        let mut rng = Rng::new(10);
        let (m, n, k) = (70, 5, 1030);
        let x = fill(k * m, &mut rng); // k × m, so lhs = xᵀ (row stride 1)
        let d = fill(k * n, &mut rng);
        let lhs = MatRef::dense(&x, k, m).t();
        let rhs = MatRef::dense(&d, k, n);
        let mut row_major = vec![0.25f32; m * n];
        let mut col_major = vec![0.25f32; m * n];
        for then in [Then::Store, Then::Add] {
            assert!(product(
                &mut MatMut::dense(&mut row_major, m, n),
                lhs,
                rhs,
                then
            ));
            assert!(product(
                &mut MatMut::column_major(&mut col_major, m, n),
                lhs,
                rhs,
                then
            ));
        }
        for r in 0..m {
            for c in 0..n {
                let p: f64 = (0..k)
                    .map(|i| x[i * m + r] as f64 * d[i * n + c] as f64)
                    .sum();
                let got = row_major[r * n + c] as f64;
                assert!(
                    (got - 2.0 * p).abs() < 1e-4 * (1.0 + p.abs()),
                    "{got} vs 2·{p}"
                );
                assert_eq!(row_major[r * n + c], col_major[c * m + r]);
            }
        }
    }

    /// An input gradient `Δ · W_subᵀ` (the right operand a transposed view) added into a band
    /// of columns of a wider matrix: the dot-product path.
    #[test]
    fn dot_products_take_a_transposed_right_operand() {
        each_isa(dot_products_take_a_transposed_right_operand_here);
    }

    fn dot_products_take_a_transposed_right_operand_here() {
        if !available::<f32>() {
            return;
        }
        let mut rng = Rng::new(11);
        let (m, n, k, ld) = (50, 5, 64, 9);
        let delta = fill(m * k, &mut rng);
        let w = fill(n * k, &mut rng); // n × k, used as its transpose
        let mut out = fill(m * ld, &mut rng);
        let before = out.clone();
        let mut view = MatMut::new(&mut out[2..], m, n, ld);
        let rhs = MatRef::dense(&w, n, k).t();
        assert!(product(
            &mut view,
            MatRef::dense(&delta, m, k),
            rhs,
            Then::Add
        ));
        for r in 0..m {
            for c in 0..ld {
                let (got, was) = (out[r * ld + c], before[r * ld + c]);
                if !(2..2 + n).contains(&c) {
                    assert_eq!(got, was);
                    continue;
                }
                let p: f64 = (0..k)
                    .map(|i| delta[r * k + i] as f64 * w[(c - 2) * k + i] as f64)
                    .sum();
                let want = was as f64 + p;
                assert!((got as f64 - want).abs() < 1e-5 * (1.0 + want.abs()));
            }
        }
    }

    #[test]
    fn shapes_it_does_not_take_are_left_to_gemm() {
        let (a, b) = (vec![1.0f32; 1024 * 1024], vec![1.0f32; 1024 * 1024]);
        let mut c = vec![0.0f32; 1024 * 1024];
        let mut c64 = vec![0.0f64; 64];
        let (a64, b64) = (vec![1.0f64; 64], vec![1.0f64; 64]);
        // f64, a large square product, a column-major output of a row-major left operand.
        assert!(!product(
            &mut MatMut::dense(&mut c64, 1, 64),
            MatRef::dense(&a64, 1, 1),
            MatRef::dense(&b64, 1, 64),
            Then::Store
        ));
        assert!(!product(
            &mut MatMut::dense(&mut c, 1024, 1024),
            MatRef::dense(&a, 1024, 1024),
            MatRef::dense(&b, 1024, 1024),
            Then::Store
        ));
        assert!(!product(
            &mut MatMut::column_major(&mut c[..8 * 20], 8, 20),
            MatRef::dense(&a[..64], 8, 8),
            MatRef::dense(&b[..160], 8, 20),
            Then::Store
        ));
    }
}

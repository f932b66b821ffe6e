//! Linear/ReLU stacks on one flat parameter buffer: forward and backward passes over
//! preallocated workspaces.

use std::ops::Range;

use crate::kernels::gemm::{matmul, matmul_rows, matmul_then, NARROW};
use crate::kernels::panel::Then;
use crate::kernels::{par, simd};
use crate::linalg::{MatMut, MatRef};
use crate::real::Real;
use crate::rng::Rng;

/// Networks of at most this many layers run their forward pass piece by piece through all
/// layers (deeper ones layer by layer, with the same results).
const FUSED_LAYERS: usize = 8;

/// A multilayer perceptron `Linear → ReLU → … → Linear` (no activation after the last layer).
///
/// All parameters live in one flat buffer, layer by layer: the weight matrix `W` of shape
/// `[in × out]` (row-major, so `y = x · W + b`), then the bias `b` of length `out`.
#[derive(Clone, Debug, PartialEq)]
pub struct Mlp<T> {
    sizes: Vec<usize>,
    params: Vec<T>,
}

/// Per-layer activations and back-propagated errors for batches of up to `capacity` rows.
#[derive(Clone, Debug)]
pub struct MlpWork<T> {
    capacity: usize,
    out_dim: usize,
    outs: Vec<Vec<T>>,
    deltas: Vec<Vec<T>>,
    tmp: Vec<T>,
    /// A layer's weights transposed (`out × in`, row-major) for the backward pass.
    transposed: Vec<T>,
}

/// Where [`Mlp::backward`] writes the gradient with respect to (some columns of) the input.
pub struct InputGrad<'a, T> {
    /// Destination, `rows × cols.len()`.
    pub out: MatMut<'a, T>,
    /// Input columns whose gradient is wanted; column `cols.start + c` goes to column `c` of
    /// `out`.
    pub cols: Range<usize>,
    /// Add to `out` instead of overwriting it.
    pub accumulate: bool,
}

impl<T> MlpWork<T> {
    /// The output of the last forward pass, `rows × out_dim`.
    pub fn output(&self, rows: usize) -> MatRef<'_, T> {
        let n = rows * self.out_dim;
        MatRef::dense(&self.outs.last().unwrap()[..n], rows, self.out_dim)
    }

    /// The last output and the output-gradient buffer (see [`Mlp::out_grad`]) together.
    pub fn output_and_out_grad(&mut self, rows: usize) -> (MatRef<'_, T>, MatMut<'_, T>) {
        let n = rows * self.out_dim;
        (
            MatRef::dense(&self.outs.last().unwrap()[..n], rows, self.out_dim),
            MatMut::dense(
                &mut self.deltas.last_mut().unwrap()[..n],
                rows,
                self.out_dim,
            ),
        )
    }
}

impl<T: Real> Mlp<T> {
    /// Number of parameters of a network with these layer sizes.
    pub fn param_count(sizes: &[usize]) -> usize {
        sizes.windows(2).map(|w| w[0] * w[1] + w[1]).sum()
    }

    /// Glorot-uniform weights (`U(±√(6/(in+out)))`, drawn row by row) and zero biases.
    /// `sizes` = `[input, hidden…, output]`, at least two entries, all positive.
    pub fn glorot(sizes: &[usize], rng: &mut Rng) -> Self {
        assert!(
            sizes.len() >= 2 && sizes.iter().all(|&s| s > 0),
            "bad MLP sizes {sizes:?}"
        );
        let mut params = Vec::with_capacity(Self::param_count(sizes));
        for w in sizes.windows(2) {
            let limit = (6.0 / (w[0] + w[1]) as f64).sqrt();
            params.extend((0..w[0] * w[1]).map(|_| T::from_f64(rng.uniform(-limit, limit))));
            params.extend((0..w[1]).map(|_| T::ZERO));
        }
        Mlp {
            sizes: sizes.to_vec(),
            params,
        }
    }

    /// Layer sizes `[input, hidden…, output]`.
    pub fn sizes(&self) -> &[usize] {
        &self.sizes
    }

    /// Input width.
    pub fn in_dim(&self) -> usize {
        self.sizes[0]
    }

    /// Output width.
    pub fn out_dim(&self) -> usize {
        *self.sizes.last().unwrap()
    }

    /// Number of Linear layers.
    pub fn layers(&self) -> usize {
        self.sizes.len() - 1
    }

    /// The flat parameter buffer.
    pub fn params(&self) -> &[T] {
        &self.params
    }

    /// The flat parameter buffer, writable.
    pub fn params_mut(&mut self) -> &mut [T] {
        &mut self.params
    }

    /// Ranges of layer `l`'s weight and bias inside the flat buffer.
    pub fn layer_ranges(&self, l: usize) -> (Range<usize>, Range<usize>) {
        let off: usize = self.sizes[..=l]
            .windows(2)
            .map(|w| w[0] * w[1] + w[1])
            .sum();
        let (i, o) = (self.sizes[l], self.sizes[l + 1]);
        (off..off + i * o, off + i * o..off + i * o + o)
    }

    /// Calls `f(name, range)` for every tensor in buffer order: `l0.w`, `l0.b`, `l1.w`, …
    pub fn for_each_tensor(&self, mut f: impl FnMut(&str, Range<usize>)) {
        for l in 0..self.layers() {
            let (w, b) = self.layer_ranges(l);
            f(&format!("l{l}.w"), w);
            f(&format!("l{l}.b"), b);
        }
    }

    /// Calls `f(range)` for every tensor in buffer order (no allocation).
    pub fn for_each_range(&self, mut f: impl FnMut(Range<usize>)) {
        for l in 0..self.layers() {
            let (w, b) = self.layer_ranges(l);
            f(w);
            f(b);
        }
    }

    /// A workspace for batches of up to `capacity` rows.
    pub fn work(&self, capacity: usize) -> MlpWork<T> {
        let bufs = || {
            self.sizes[1..]
                .iter()
                .map(|&s| vec![T::ZERO; capacity * s])
                .collect::<Vec<_>>()
        };
        MlpWork {
            capacity,
            out_dim: self.out_dim(),
            outs: bufs(),
            deltas: bufs(),
            tmp: vec![T::ZERO; capacity * NARROW],
            transposed: vec![T::ZERO; self.sizes.windows(2).map(|w| w[0] * w[1]).max().unwrap()],
        }
    }

    /// Forward pass of the rows of `x` (`rows × in_dim`); returns the `rows × out_dim`
    /// output, which stays in `work` for [`Mlp::backward`].
    pub fn forward<'w>(&self, x: MatRef<'_, T>, work: &'w mut MlpWork<T>) -> MatRef<'w, T> {
        let rows = x.rows();
        assert_eq!(x.cols(), self.in_dim(), "input width");
        assert!(rows <= work.capacity && work.outs.len() == self.layers());
        let last = self.layers() - 1;
        if self.layers() <= FUSED_LAYERS {
            // Every layer of a piece of rows in one go: the piece's activations stay in cache
            // from one layer to the next, and the pass is one parallel call. The products are
            // those of the layer-by-layer loop below, piece for piece: the same bits.
            let mut outs: [Option<par::RowPieces<T>>; FUSED_LAYERS] = std::array::from_fn(|_| None);
            for (l, o) in work.outs.iter_mut().enumerate() {
                outs[l] = Some(par::RowPieces::new(o, rows, self.sizes[l + 1]));
            }
            let tmp = par::RowPieces::new(&mut work.tmp, rows, NARROW);
            par::for_each_piece(tmp.count(), &|p| {
                // SAFETY: for_each_piece runs each index once, and piece p of every buffer
                // belongs to index p alone.
                let (first, tmp) = unsafe { tmp.piece(p) };
                let mut below: Option<&[T]> = None;
                for (l, out) in outs.iter().take(last + 1).enumerate() {
                    let (fan_in, fan_out) = (self.sizes[l], self.sizes[l + 1]);
                    let (w_range, b_range) = self.layer_ranges(l);
                    // SAFETY: as above.
                    let (_, out) = unsafe { out.as_ref().expect("one per layer").piece(p) };
                    let count = out.len() / fan_out;
                    let input = match below {
                        None => x.row_band(first, count),
                        Some(b) => MatRef::dense(b, count, fan_in),
                    };
                    matmul_then(
                        MatMut::dense(&mut *out, count, fan_out),
                        input,
                        MatRef::dense(&self.params[w_range], fan_in, fan_out),
                        Then::Bias {
                            bias: &self.params[b_range],
                            relu: l < last,
                        },
                        &mut *tmp,
                    );
                    below = Some(out);
                }
            });
        } else {
            self.forward_by_layer(x, work);
        }
        let out_dim = self.out_dim();
        MatRef::dense(&work.outs[last][..rows * out_dim], rows, out_dim)
    }

    /// The forward pass layer after layer over all rows (each layer cut into the same pieces
    /// of rows): [`Mlp::forward`]'s path for deep networks, and its reference in the tests.
    fn forward_by_layer(&self, x: MatRef<'_, T>, work: &mut MlpWork<T>) {
        let rows = x.rows();
        let last = self.layers() - 1;
        for l in 0..=last {
            let (fan_in, fan_out) = (self.sizes[l], self.sizes[l + 1]);
            let (w_range, b_range) = self.layer_ranges(l);
            let (earlier_outs, later_outs) = work.outs.split_at_mut(l);
            let input = if l == 0 {
                x
            } else {
                MatRef::dense(&earlier_outs[l - 1][..rows * fan_in], rows, fan_in)
            };
            let weights = MatRef::dense(&self.params[w_range], fan_in, fan_out);
            let bias = &self.params[b_range];
            // Rows are independent: each piece of rows through the layer on its own.
            par::rows2(
                &mut later_outs[0],
                fan_out,
                &mut work.tmp,
                NARROW,
                rows,
                |first, out, tmp| {
                    let count = out.len() / fan_out;
                    matmul_then(
                        MatMut::dense(&mut *out, count, fan_out),
                        input.row_band(first, count),
                        weights,
                        Then::Bias {
                            bias,
                            relu: l < last,
                        },
                        tmp,
                    );
                },
            );
        }
    }

    /// Where the caller writes d(loss)/d(output), `rows × out_dim`, before [`Mlp::backward`].
    pub fn out_grad<'w>(&self, rows: usize, work: &'w mut MlpWork<T>) -> MatMut<'w, T> {
        let out_dim = self.out_dim();
        MatMut::dense(
            &mut work.deltas[self.layers() - 1][..rows * out_dim],
            rows,
            out_dim,
        )
    }

    /// Backward pass after [`Mlp::forward`] on the same `x`, from the output gradient in
    /// [`Mlp::out_grad`]. Writes parameter gradients (overwriting) into `grad` when given and
    /// the input gradient of the requested columns into `dx` when given.
    pub fn backward(
        &self,
        x: MatRef<'_, T>,
        work: &mut MlpWork<T>,
        mut grad: Option<&mut [T]>,
        mut dx: Option<InputGrad<'_, T>>,
    ) {
        let rows = x.rows();
        assert_eq!(x.cols(), self.in_dim(), "input width");
        assert!(rows <= work.capacity);
        if let Some(g) = grad.as_deref() {
            assert_eq!(g.len(), self.params.len());
        }
        for l in (0..self.layers()).rev() {
            let (fan_in, fan_out) = (self.sizes[l], self.sizes[l + 1]);
            let (w_range, b_range) = self.layer_ranges(l);
            let (earlier_deltas, later_deltas) = work.deltas.split_at_mut(l);
            let delta = &later_deltas[0][..rows * fan_out];
            let delta_view = MatRef::dense(delta, rows, fan_out);
            let input = if l == 0 {
                x
            } else {
                MatRef::dense(&work.outs[l - 1][..rows * fan_in], rows, fan_in)
            };
            // The error sent below multiplies by Wᵀ: a row-major copy of it (the products
            // read their right operand row by row).
            let transposed = if l > 0 {
                let wt = &mut work.transposed[..fan_in * fan_out];
                let w = &self.params[w_range.clone()];
                for (o, row) in wt.chunks_exact_mut(fan_in).enumerate() {
                    for (i, v) in row.iter_mut().enumerate() {
                        *v = w[i * fan_out + o];
                    }
                }
                MatRef::dense(&*wt, fan_out, fan_in)
            } else {
                MatRef::dense(&[][..], 0, fan_in)
            };
            // One parallel call per layer, of independent pieces: the weight gradient in two
            // bands of its rows (each a reduction over all batch rows, whole in its piece),
            // the bias gradient with the second band, and the error sent to the layer below
            // in pieces of rows (or the requested input gradient).
            let (bands, band_rows) = match grad.as_deref() {
                Some(_) => (2.min(fan_in), fan_in.div_ceil(2)),
                None => (0, 0),
            };
            let (mut band0, mut band1, mut bias) = (None, None, None);
            if let Some(g) = grad.as_deref_mut() {
                let (grad_w, grad_b) = g[w_range.start..b_range.end].split_at_mut(fan_in * fan_out);
                let (first, second) = grad_w.split_at_mut(band_rows.min(fan_in) * fan_out);
                (band0, band1, bias) = (Some(first), Some(second), Some(grad_b));
            }
            let (band0, band1, bias) = (
                par::Once::new(band0),
                par::Once::new(band1),
                par::Once::new(bias),
            );
            let below = if l > 0 {
                Some((
                    par::RowPieces::new(&mut earlier_deltas[l - 1], rows, fan_in),
                    &work.outs[l - 1],
                ))
            } else {
                None
            };
            let delta_pieces = below.as_ref().map_or(0, |(p, _)| p.count());
            let dx = par::Once::new(if l == 0 { dx.take() } else { None });
            let dx_pieces = usize::from(l == 0 && delta_pieces == 0);
            let tmp = par::Once::new(Some(&mut work.tmp));
            par::for_each_piece(bands + delta_pieces + dx_pieces, &|i| {
                if i < bands {
                    let slot = if i == 0 { &band0 } else { &band1 };
                    let Some(g) = slot.take() else { return };
                    let first = i * band_rows;
                    let count = g.len() / fan_out;
                    matmul(
                        MatMut::dense(g, count, fan_out),
                        input.columns(first..first + count).t(),
                        delta_view,
                        false,
                    );
                    if i + 1 == bands {
                        if let Some(b) = bias.take() {
                            simd::column_sums(delta, b);
                        }
                    }
                } else if i < bands + delta_pieces {
                    let (pieces, outs_below) = below.as_ref().expect("a layer below");
                    // SAFETY: for_each_piece runs each index once.
                    let (first, prev) = unsafe { pieces.piece(i - bands) };
                    let count = prev.len() / fan_in;
                    matmul_then(
                        MatMut::dense(&mut *prev, count, fan_in),
                        delta_view.row_band(first, count),
                        transposed,
                        Then::Mask(&outs_below[first * fan_in..(first + count) * fan_in]),
                        &mut [],
                    );
                } else if let Some(dx) = dx.take() {
                    assert!(dx.out.rows() == rows && dx.out.cols() == dx.cols.len());
                    // The rows of W that the requested input columns multiply.
                    let (first, count) = (w_range.start + dx.cols.start * fan_out, dx.cols.len());
                    let sub =
                        MatRef::dense(&self.params[first..first + count * fan_out], count, fan_out);
                    let tmp = tmp.take().expect("one input-gradient piece");
                    matmul_rows(dx.out, delta_view, sub.t(), dx.accumulate, tmp);
                }
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The forward pass cuts its rows into pieces (kernels::par): the output is the same bit
    /// for bit on 1 or 2 threads and piece by piece or layer by layer, and equals one product
    /// over all rows up to rounding (exactly with the AVX-512 panel kernel, whose rows do not
    /// depend on each other; the `gemm` crate blocks a 1024-row product differently from a
    /// 256-row one).
    #[test]
    fn row_pieces_match_one_product_to_rounding_and_any_thread_count_exactly() {
        let mut rng = Rng::new(4);
        for sizes in [[69, 64, 64, 1], [18, 64, 64, 5]] {
            let net: Mlp<f32> = Mlp::glorot(&sizes, &mut rng);
            let rows = 1024;
            let x: Vec<f32> = (0..rows * sizes[0])
                .map(|_| rng.uniform(-1.0, 1.0) as f32)
                .collect();
            let mut work = net.work(rows);
            let got = net
                .forward(MatRef::dense(&x, rows, sizes[0]), &mut work)
                .as_slice()
                .to_vec();
            let mut input = x.clone();
            let mut tmp = vec![0.0f32; rows * NARROW];
            for l in 0..net.layers() {
                let (fan_in, fan_out) = (sizes[l], sizes[l + 1]);
                let (w, b) = net.layer_ranges(l);
                let mut out = vec![0.0f32; rows * fan_out];
                matmul_rows(
                    MatMut::dense(&mut out, rows, fan_out),
                    MatRef::dense(&input, rows, fan_in),
                    MatRef::dense(&net.params()[w], fan_in, fan_out),
                    false,
                    &mut tmp,
                );
                simd::bias_act(&mut out, &net.params()[b], l + 1 < net.layers());
                input = out;
            }
            for (a, b) in got.iter().zip(&input) {
                assert!(
                    (a - b).abs() <= 1e-5 * (1.0 + b.abs()),
                    "{a} vs {b}, sizes {sizes:?}"
                );
            }
            let team = par::Team::new(2).unwrap();
            let mut work2 = net.work(rows);
            let on_two = team.run(|| {
                net.forward(MatRef::dense(&x, rows, sizes[0]), &mut work2)
                    .as_slice()
                    .to_vec()
            });
            let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&got), bits(&on_two), "sizes {sizes:?}");
            let mut work3 = net.work(rows);
            net.forward_by_layer(MatRef::dense(&x, rows, sizes[0]), &mut work3);
            let by_layer = work3.output(rows).as_slice().to_vec();
            assert_eq!(bits(&got), bits(&by_layer), "sizes {sizes:?}");
        }
    }

    /// Loss = Σ c ⊙ output, so d(loss)/d(output) = c; compared with central differences in
    /// f64 (step 1e-6: truncation error ~1e-12, rounding ~1e-10).
    #[test]
    fn backward_matches_finite_differences_for_every_tensor_and_the_input() {
        let mut rng = Rng::new(3);
        let sizes = [4, 5, 6, 3];
        let mut net: Mlp<f64> = Mlp::glorot(&sizes, &mut rng);
        for p in net.params_mut() {
            *p += rng.uniform(-0.3, 0.3);
        }
        let (rows, ld) = (7, 6);
        let x: Vec<f64> = (0..rows * ld).map(|_| rng.uniform(-1.0, 1.0)).collect();
        let c: Vec<f64> = (0..rows * 3).map(|_| rng.uniform(-1.0, 1.0)).collect();
        let mut work = net.work(10);
        let loss = |net: &Mlp<f64>, x: &[f64], work: &mut MlpWork<f64>| -> f64 {
            net.forward(MatRef::new(x, rows, 4, ld), work)
                .as_slice()
                .iter()
                .zip(&c)
                .map(|(a, b)| a * b)
                .sum()
        };
        loss(&net, &x, &mut work);
        net.out_grad(rows, &mut work)
            .into_slice()
            .copy_from_slice(&c);
        let mut grad = vec![0.0; net.params().len()];
        let mut dx = vec![7.0; rows * 3];
        net.backward(
            MatRef::new(&x, rows, 4, ld),
            &mut work,
            Some(&mut grad),
            Some(InputGrad {
                out: MatMut::dense(&mut dx, rows, 3),
                cols: 1..4,
                accumulate: false,
            }),
        );
        let eps = 1e-6;
        let mut checked = 0;
        net.clone().for_each_tensor(|name, range| {
            for k in range {
                let p0 = net.params()[k];
                net.params_mut()[k] = p0 + eps;
                let lp = loss(&net, &x, &mut work);
                net.params_mut()[k] = p0 - eps;
                let lm = loss(&net, &x, &mut work);
                net.params_mut()[k] = p0;
                let fd = (lp - lm) / (2.0 * eps);
                assert!(
                    (fd - grad[k]).abs() < 1e-7 * (1.0 + fd.abs()),
                    "{name}[{k}]: {fd} vs {}",
                    grad[k]
                );
                checked += 1;
            }
        });
        assert_eq!(checked, Mlp::<f64>::param_count(&sizes));
        let mut xp = x.clone();
        for r in 0..rows {
            for (j, col) in (1..4).enumerate() {
                let k = r * ld + col;
                xp[k] = x[k] + eps;
                let lp = loss(&net, &xp, &mut work);
                xp[k] = x[k] - eps;
                let lm = loss(&net, &xp, &mut work);
                xp[k] = x[k];
                let fd = (lp - lm) / (2.0 * eps);
                assert!((fd - dx[r * 3 + j]).abs() < 1e-7 * (1.0 + fd.abs()));
            }
        }
    }

    #[test]
    fn glorot_weights_are_bounded_and_biases_zero() {
        let net: Mlp<f32> = Mlp::glorot(&[69, 64, 64, 1], &mut Rng::new(1));
        for l in 0..net.layers() {
            let (w, b) = net.layer_ranges(l);
            let (i, o) = (net.sizes()[l], net.sizes()[l + 1]);
            let limit = (6.0 / (i + o) as f32).sqrt();
            let ws = &net.params()[w];
            assert!(ws.iter().all(|v| v.abs() <= limit));
            let max = ws.iter().fold(0.0f32, |m, v| m.max(v.abs()));
            assert!(max > 0.9 * limit);
            assert!(net.params()[b].iter().all(|&v| v == 0.0));
        }
    }
}

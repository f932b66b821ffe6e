//! Linear/ReLU stacks on one flat parameter buffer: forward and backward passes over
//! preallocated workspaces.

use std::ops::Range;

use crate::kernels::gemm::{matmul_rows, matmul_then, weight_gradient, NARROW};
use crate::kernels::panel::Then;
use crate::kernels::par::{self, ROW_CHUNK};
use crate::kernels::simd;
use crate::linalg::{MatMut, MatRef};
use crate::real::Real;
use crate::rng::Rng;

/// The most Linear layers a network may have (the backward pass keeps one slot per layer).
pub const MAX_LAYERS: usize = 16;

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
    /// The weights of layers 1… transposed (`out × in`, row-major) for the backward pass.
    transposed: Vec<T>,
    /// Each piece's share of the parameter gradient ([`Mlp::backward`]).
    shares: Vec<T>,
    /// `transposed` already holds the network's weights for the next [`Mlp::pieces`]
    /// ([`transpose_all`]).
    pretransposed: bool,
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
            sizes.len() >= 2 && sizes.len() <= MAX_LAYERS + 1 && sizes.iter().all(|&s| s > 0),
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
            transposed: vec![T::ZERO; self.sizes[1..].windows(2).map(|w| w[0] * w[1]).sum()],
            shares: vec![T::ZERO; capacity.div_ceil(ROW_CHUNK) * self.params.len()],
            pretransposed: false,
        }
    }

    /// Forward pass of the rows of `x` (`rows × in_dim`); returns the `rows × out_dim`
    /// output, which stays in `work` for [`Mlp::backward`].
    ///
    /// Each piece of rows goes through every layer in one go (its activations stay in cache
    /// from one layer to the next), and the pass is one parallel call: the products are those
    /// of the layer-by-layer loop, piece for piece, the same bits.
    pub fn forward<'w>(&self, x: MatRef<'_, T>, work: &'w mut MlpWork<T>) -> MatRef<'w, T> {
        let rows = x.rows();
        assert_eq!(x.cols(), self.in_dim(), "input width");
        par::for_each(self.pieces(work, rows, false, false), |_, mut piece| {
            piece.forward(x);
        });
        work.output(rows)
    }

    /// [`Mlp::forward`] of a single row (`x` holds `in_dim` values), the same bits, without
    /// the machinery of pieces and parallel calls: acting calls it once per agent and step,
    /// where that machinery cost as much as the products. Returns the `out_dim` outputs.
    pub fn forward_row<'w>(&self, x: &[T], work: &'w mut MlpWork<T>) -> &'w [T] {
        assert_eq!(x.len(), self.in_dim(), "input width");
        assert!(
            work.capacity >= 1 && work.outs.len() == self.layers(),
            "workspace"
        );
        let MlpWork { outs, tmp, .. } = work;
        let mut bufs = outs.iter_mut();
        let mut layer_outs: [&mut [T]; MAX_LAYERS] =
            std::array::from_fn(|_| bufs.next().map_or(&mut [][..], |v| v.as_mut_slice()));
        let layers = self.layers();
        self.forward_layers(MatRef::dense(x, 1, x.len()), &mut layer_outs[..layers], tmp);
        &work.outs[layers - 1][..self.out_dim()]
    }

    /// Layer after layer through the rows of `x`: layer `l`'s output (bias and ReLU applied
    /// in its product) into the first `rows × sizes[l + 1]` values of `outs[l]`.
    fn forward_layers(&self, x: MatRef<'_, T>, outs: &mut [&mut [T]], tmp: &mut [T]) {
        let rows = x.rows();
        let last = self.layers() - 1;
        for l in 0..=last {
            let (fan_in, fan_out) = (self.sizes[l], self.sizes[l + 1]);
            let (w_range, b_range) = self.layer_ranges(l);
            let (below, here) = outs.split_at_mut(l);
            let input = match l {
                0 => x,
                _ => MatRef::dense(&below[l - 1][..rows * fan_in], rows, fan_in),
            };
            matmul_then(
                MatMut::dense(&mut here[0][..rows * fan_out], rows, fan_out),
                input,
                MatRef::dense(&self.params[w_range], fan_in, fan_out),
                Then::Bias {
                    bias: &self.params[b_range],
                    relu: l < last,
                },
                tmp,
            );
        }
    }

    /// The forward pass layer after layer over all rows (each layer cut into the same pieces
    /// of rows): [`Mlp::forward`]'s reference in the tests.
    #[cfg(test)]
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
    ///
    /// Each piece of 256 rows goes back through every layer on its own (the errors of a row
    /// depend on that row alone) and takes its share of the parameter gradient over its rows;
    /// the shares are then summed in piece order. A piece's rows stay on one
    /// core from the output to the input, and the pieces, like their sum, do not depend on the
    /// number of threads.
    pub fn backward(
        &self,
        x: MatRef<'_, T>,
        work: &mut MlpWork<T>,
        grad: Option<&mut [T]>,
        dx: Option<InputGrad<'_, T>>,
    ) {
        let rows = x.rows();
        assert_eq!(x.cols(), self.in_dim(), "input width");
        let pieces = self.pieces(work, rows, true, grad.is_some());
        let (dx_bands, dx_cols, accumulate) = match dx {
            Some(d) => {
                assert!(
                    d.out.rows() == rows && d.out.cols() == d.cols.len() && d.cols.end <= x.cols()
                );
                (Some(par::RowBands::new(d.out)), d.cols, d.accumulate)
            }
            None => (None, 0..0, false),
        };
        par::for_each((pieces, dx_bands), |_, (mut piece, dx)| {
            let dx = dx.map(|out| InputGrad {
                out,
                cols: dx_cols.clone(),
                accumulate,
            });
            piece.backward(x, dx);
        });
        if let Some(grad) = grad {
            finish_all(rows, std::iter::once((&*work, grad)));
        }
    }

    /// `work` cut into the pieces of rows of a parallel pass over the first `rows` rows, for
    /// the forward pass and, with `backward`, the backward pass too (the transposed weights
    /// are then prepared); with `shares`, each piece takes its share of the parameter gradient,
    /// which [`finish_all`] then sums.
    pub(crate) fn pieces<'w>(
        &'w self,
        work: &'w mut MlpWork<T>,
        rows: usize,
        backward: bool,
        shares: bool,
    ) -> NetPieces<'w, T> {
        let layers = self.layers();
        assert!(
            rows <= work.capacity && work.outs.len() == layers,
            "workspace"
        );
        assert!(layers <= MAX_LAYERS, "at most {MAX_LAYERS} layers");
        assert!(
            backward || !shares,
            "gradient shares come from the backward pass"
        );
        let ready = std::mem::take(&mut work.pretransposed);
        if backward && !ready {
            self.transpose_weights(&mut work.transposed);
        }
        let MlpWork {
            outs,
            deltas,
            tmp,
            transposed,
            shares: share_buffer,
            ..
        } = work;
        let widths = || self.sizes[1..].iter();
        let outs = outs
            .iter_mut()
            .zip(widths())
            .map(|(o, &width)| par::RowPieces::new(o, rows, width))
            .collect();
        let deltas = deltas
            .iter_mut()
            .zip(widths())
            .map(|(d, &width)| par::RowPieces::new(d, rows, width))
            .collect();
        let (count, np) = (rows.div_ceil(ROW_CHUNK), self.params.len());
        let shares = shares.then(|| par::Slots::new(&mut share_buffer[..count * np], np, count));
        NetPieces {
            net: self,
            rows,
            backward,
            transposed,
            fields: (outs, deltas, par::RowPieces::new(tmp, rows, NARROW), shares),
        }
    }

    /// Every layer's weights but the first transposed (`out × in`, row-major: the backward
    /// pass reads its right operand row by row), layer 1 first, one after another.
    fn transpose_weights(&self, dst: &mut [T]) {
        let mut off = 0;
        for l in 1..self.layers() {
            let (fan_in, fan_out) = (self.sizes[l], self.sizes[l + 1]);
            let w = &self.params[self.layer_ranges(l).0];
            let wt = &mut dst[off..off + fan_in * fan_out];
            for (o, row) in wt.chunks_exact_mut(fan_in).enumerate() {
                for (i, v) in row.iter_mut().enumerate() {
                    *v = w[i * fan_out + o];
                }
            }
            off += fan_in * fan_out;
        }
    }
}

/// A network's workspace cut into pieces of [`ROW_CHUNK`] rows ([`Mlp::pieces`]): each index
/// of a [`par::for_each`] call takes its piece ([`NetPiece`]) and runs the forward and
/// backward passes on its rows.
pub(crate) struct NetPieces<'w, T> {
    net: &'w Mlp<T>,
    rows: usize,
    backward: bool,
    transposed: &'w [T],
    fields: NetFields<'w, T>,
}

/// The parts of a [`NetPieces`]: its rows of every layer's output and error, of the scratch
/// buffer, and its slot of the gradient shares.
type NetFields<'w, T> = (
    par::Each<par::RowPieces<'w, T>>,
    par::Each<par::RowPieces<'w, T>>,
    par::RowPieces<'w, T>,
    Option<par::Slots<'w, T>>,
);

impl<'p, T: Real> par::Part<'p> for NetPieces<'_, T> {
    type Out = NetPiece<'p, T>;
}

impl<'w, T: Real> par::Compose for NetPieces<'w, T> {
    type Fields = NetFields<'w, T>;

    fn fields(&self) -> &Self::Fields {
        &self.fields
    }

    fn compose<'p>(
        &'p self,
        (outs, deltas, (first, tmp), share): par::PartOf<'p, Self::Fields>,
    ) -> NetPiece<'p, T> {
        NetPiece {
            net: self.net,
            first,
            count: ROW_CHUNK.min(self.rows - first),
            backward: self.backward,
            outs: outs.into_iter().map(|(_, o)| o).collect(),
            deltas: deltas.into_iter().map(|(_, d)| d).collect(),
            tmp,
            transposed: self.transposed,
            share,
        }
    }
}

/// The transposed weights of several networks, each into its workspace, as one parallel call
/// (copies: the same whichever thread makes them), for each one's next [`Mlp::pieces`] with
/// the backward pass, which then skips its own transposing. Nothing may change the weights in
/// between.
pub(crate) fn transpose_all<'a, T: Real + 'a>(
    nets: impl Iterator<Item = (&'a Mlp<T>, &'a mut MlpWork<T>)>,
) {
    type Job<'a, T> = std::sync::Mutex<Option<(&'a Mlp<T>, &'a mut MlpWork<T>)>>;
    let jobs: smallvec::SmallVec<[Job<'a, T>; 8]> =
        nets.map(|j| std::sync::Mutex::new(Some(j))).collect();
    par::for_each_piece(jobs.len(), &|i| {
        if let Some((net, work)) = par::take_once(&jobs[i]) {
            net.transpose_weights(&mut work.transposed);
            work.pretransposed = true;
        }
    });
}

/// At most this many values of a gradient per piece of [`finish_all`].
const FINISH_CHUNK: usize = 4096;

/// The length of [`finish_all`]'s chunks of a gradient of `n` values: as few chunks of at most
/// [`FINISH_CHUNK`] as there can be, of equal lengths (to a multiple of 16).
fn finish_chunk(n: usize) -> usize {
    let chunks = n.div_ceil(FINISH_CHUNK).max(1);
    n.div_ceil(chunks).next_multiple_of(16).max(16)
}

/// After a backward pass in pieces of `rows` rows with gradient shares ([`Mlp::pieces`]), for
/// each network its workspace's shares summed in piece order into its gradient, as one
/// parallel call: the gradients cut into chunks of at most [`FINISH_CHUNK`] values (every
/// value sees the same additions in the same order however the chunks are spread).
pub(crate) fn finish_all<'a, T: Real + 'a>(
    rows: usize,
    nets: impl Iterator<Item = (&'a MlpWork<T>, &'a mut [T])>,
) {
    let pieces = rows.div_ceil(ROW_CHUNK);
    // Each network's shares (piece after piece) and its number of parameters.
    let mut shares: smallvec::SmallVec<[(&[T], usize); 16]> = smallvec::SmallVec::new();
    let grads: par::Chain<par::Chunks<'_, T>> = nets
        .map(|(work, grad)| {
            let np = grad.len();
            shares.push((&work.shares[..pieces * np], np));
            par::Chunks::new(grad, finish_chunk(np))
        })
        .collect();
    par::for_each(grads, |_, (net, (start, grad))| {
        let (shares, np) = shares[net];
        let range = start..start + grad.len();
        let mut slots = shares.chunks_exact(np).map(|s| &s[range.clone()]);
        match slots.next() {
            Some(first) => grad.copy_from_slice(first),
            None => grad.fill(T::ZERO),
        }
        for share in slots {
            simd::add_assign(grad, share);
        }
    });
}

/// A piece's rows of each layer's buffer.
type Layers<'a, T> = smallvec::SmallVec<[&'a mut [T]; 8]>;

/// One piece of rows of a network's workspace ([`NetPieces`]).
pub(crate) struct NetPiece<'a, T> {
    net: &'a Mlp<T>,
    first: usize,
    count: usize,
    backward: bool,
    outs: Layers<'a, T>,
    deltas: Layers<'a, T>,
    tmp: &'a mut [T],
    transposed: &'a [T],
    share: Option<&'a mut [T]>,
}

impl<T: Real> NetPiece<'_, T> {
    /// The piece's number of rows.
    pub(crate) fn rows(&self) -> usize {
        self.count
    }

    /// The piece's rows of the output of its last forward pass, `rows × out_dim`.
    pub(crate) fn output(&self) -> &[T] {
        self.outs[self.net.layers() - 1]
    }

    /// The output and where the caller writes d(loss)/d(output) for these rows.
    pub(crate) fn output_and_out_grad(&mut self) -> (&[T], &mut [T]) {
        let last = self.net.layers() - 1;
        (self.outs[last], &mut self.deltas[last])
    }

    /// The forward pass of the piece's rows of `x` (all rows; the piece reads its own).
    pub(crate) fn forward(&mut self, x: MatRef<'_, T>) {
        self.forward_band(x.row_band(self.first, self.count));
    }

    /// The forward pass of `x`, the piece's rows alone.
    pub(crate) fn forward_band(&mut self, x: MatRef<'_, T>) {
        let net = self.net;
        assert!(x.rows() == self.count && x.cols() == net.in_dim());
        net.forward_layers(x, &mut self.outs, self.tmp);
    }

    /// The backward pass of the piece's rows after its forward pass on the same `x`, from the
    /// output gradient written through [`NetPiece::output_and_out_grad`]: the piece's share of
    /// the parameter gradient (when [`Mlp::pieces`] was given one) and, when asked, the
    /// gradient of some input columns, `dx.out` holding the piece's rows alone.
    pub(crate) fn backward(&mut self, x: MatRef<'_, T>, dx: Option<InputGrad<'_, T>>) {
        self.backward_band(x.row_band(self.first, self.count), dx)
    }

    /// [`NetPiece::backward`] with `x` the piece's rows alone.
    pub(crate) fn backward_band(&mut self, x: MatRef<'_, T>, dx: Option<InputGrad<'_, T>>) {
        assert!(self.backward, "Mlp::pieces without the backward pass");
        let net = self.net;
        let count = self.count;
        assert!(x.rows() == count && x.cols() == net.in_dim());
        let mut t_off = self.transposed.len();
        let mut dx = dx;
        for l in (0..net.layers()).rev() {
            let (fan_in, fan_out) = (net.sizes[l], net.sizes[l + 1]);
            let (w_range, b_range) = net.layer_ranges(l);
            let (below, here) = self.deltas.split_at_mut(l);
            let delta = &*here[0];
            let delta_view = MatRef::dense(delta, count, fan_out);
            let input = match l {
                0 => x,
                _ => MatRef::dense(self.outs[l - 1], count, fan_in),
            };
            if let Some(g) = self.share.as_deref_mut() {
                let (gw, gb) = g[w_range.start..b_range.end].split_at_mut(fan_in * fan_out);
                weight_gradient(
                    MatMut::dense(gw, fan_in, fan_out),
                    input.t(),
                    delta_view,
                    gb,
                );
            }
            if l > 0 {
                t_off -= fan_in * fan_out;
                let wt = &self.transposed[t_off..t_off + fan_in * fan_out];
                let prev = &mut *below[l - 1];
                matmul_then(
                    MatMut::dense(prev, count, fan_in),
                    delta_view,
                    MatRef::dense(wt, fan_out, fan_in),
                    Then::Mask(self.outs[l - 1]),
                    &mut [],
                );
            } else if let Some(dx) = dx.take() {
                assert!(dx.out.rows() == count && dx.out.cols() == dx.cols.len());
                // The rows of W that the requested input columns multiply.
                let (start, n) = (w_range.start + dx.cols.start * fan_out, dx.cols.len());
                let sub = MatRef::dense(&net.params[start..start + n * fan_out], n, fan_out);
                matmul_rows(dx.out, delta_view, sub.t(), dx.accumulate, &mut *self.tmp);
            }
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
            // Acting's one-row pass: each row alone has the bits it has in the batch.
            let mut one = net.work(1);
            let out = sizes[3];
            for r in 0..rows {
                let row = net.forward_row(&x[r * sizes[0]..(r + 1) * sizes[0]], &mut one);
                assert_eq!(bits(row), bits(&got[r * out..(r + 1) * out]), "row {r}");
            }
        }
    }

    /// The backward pass over several pieces of rows (the last one short) sums the pieces'
    /// gradient shares: the same bits on 1 or 2 threads, the f64 gradient up to rounding, and
    /// a zero gradient for no rows.
    #[test]
    fn backward_in_pieces_is_the_same_on_any_thread_count_and_matches_f64() {
        let mut rng = Rng::new(8);
        let sizes = [13, 64, 64, 5];
        let net: Mlp<f32> = Mlp::glorot(&sizes, &mut rng);
        let net64 = Mlp::<f64> {
            sizes: sizes.to_vec(),
            params: net.params().iter().map(|&v| v as f64).collect(),
        };
        let rows = 3 * ROW_CHUNK + 57;
        let x: Vec<f32> = (0..rows * 13)
            .map(|_| rng.uniform(-1.0, 1.0) as f32)
            .collect();
        let c: Vec<f32> = (0..rows * 5)
            .map(|_| rng.uniform(-1.0, 1.0) as f32)
            .collect();
        let run = |work: &mut MlpWork<f32>| {
            let xm = MatRef::dense(&x, rows, 13);
            net.forward(xm, work);
            net.out_grad(rows, work).into_slice().copy_from_slice(&c);
            let mut grad = vec![f32::NAN; net.params().len()];
            let mut dx = vec![f32::NAN; rows * 4];
            net.backward(
                xm,
                work,
                Some(&mut grad),
                Some(InputGrad {
                    out: MatMut::dense(&mut dx, rows, 4),
                    cols: 9..13,
                    accumulate: false,
                }),
            );
            (grad, dx)
        };
        let mut work = net.work(rows);
        let (grad, dx) = run(&mut work);
        let team = par::Team::new(2).unwrap();
        let mut work2 = net.work(rows);
        let (grad2, dx2) = team.run(|| run(&mut work2));
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&grad), bits(&grad2));
        assert_eq!(bits(&dx), bits(&dx2));
        let x64: Vec<f64> = x.iter().map(|&v| v as f64).collect();
        let mut work64 = net64.work(rows);
        net64.forward(MatRef::dense(&x64, rows, 13), &mut work64);
        for (g, &v) in net64
            .out_grad(rows, &mut work64)
            .into_slice()
            .iter_mut()
            .zip(&c)
        {
            *g = v as f64;
        }
        let mut grad64 = vec![0.0; net64.params().len()];
        net64.backward(
            MatRef::dense(&x64, rows, 13),
            &mut work64,
            Some(&mut grad64),
            None,
        );
        let scale = grad64.iter().fold(0.0f64, |m, g| m.max(g.abs()));
        for (k, (&g, &want)) in grad.iter().zip(&grad64).enumerate() {
            assert!(
                (g as f64 - want).abs() <= 1e-4 * scale,
                "parameter {k}: {g} vs {want}"
            );
        }
        let mut none = vec![f32::NAN; net.params().len()];
        net.backward(
            MatRef::dense(&x[..0], 0, 13),
            &mut work,
            Some(&mut none),
            None,
        );
        assert!(none.iter().all(|&g| g == 0.0));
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

//! Strided matrix views: every batch buffer travels with its shape.
//!
//! A minibatch is a `B × D` row-major buffer, and most of the update works on a band of its
//! columns (agent k's observation, agent k's action): [`MatRef::columns`] and
//! [`MatMut::columns`] give that band as a `B × width` view whose rows stay `D` apart, without
//! copying.

use std::ops::Range;

/// A read-only `rows × cols` matrix inside a slice: element (r, c) is
/// `data[r * row_stride + c * col_stride]`. Views made with [`MatRef::new`] or
/// [`MatRef::dense`] are row-major (`col_stride = 1`).
#[derive(Clone, Copy, Debug)]
pub struct MatRef<'a, T> {
    pub(crate) data: &'a [T],
    pub(crate) rows: usize,
    pub(crate) cols: usize,
    pub(crate) row_stride: usize,
    pub(crate) col_stride: usize,
}

/// A writable `rows × cols` matrix inside a slice, laid out like [`MatRef`].
#[derive(Debug)]
pub struct MatMut<'a, T> {
    pub(crate) data: &'a mut [T],
    pub(crate) rows: usize,
    pub(crate) cols: usize,
    pub(crate) row_stride: usize,
    pub(crate) col_stride: usize,
}

/// Number of elements from the first to the last one a view touches.
pub(crate) fn extent(rows: usize, cols: usize, row_stride: usize, col_stride: usize) -> usize {
    if rows == 0 || cols == 0 {
        0
    } else {
        (rows - 1) * row_stride + (cols - 1) * col_stride + 1
    }
}

fn check_shape(len: usize, rows: usize, cols: usize, row_stride: usize) {
    assert!(
        rows <= 1 || cols <= row_stride,
        "matrix view: {cols} columns do not fit in a row stride of {row_stride}"
    );
    assert!(
        extent(rows, cols, row_stride, 1) <= len,
        "matrix view: {rows} × {cols} with row stride {row_stride} needs more than {len} elements"
    );
}

impl<'a, T> MatRef<'a, T> {
    /// Row-major `rows × cols`, row `r` starting at `data[r * row_stride]`.
    ///
    /// # Panics
    /// If `cols > row_stride` (with more than one row) or `data` is too short.
    pub fn new(data: &'a [T], rows: usize, cols: usize, row_stride: usize) -> Self {
        check_shape(data.len(), rows, cols, row_stride);
        MatRef {
            data,
            rows,
            cols,
            row_stride,
            col_stride: 1,
        }
    }

    /// Dense row-major `rows × cols` (row stride `cols`).
    pub fn dense(data: &'a [T], rows: usize, cols: usize) -> Self {
        Self::new(data, rows, cols, cols)
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Distance between the starts of consecutive rows.
    pub fn row_stride(&self) -> usize {
        self.row_stride
    }

    /// Row `r`.
    pub fn row(&self, r: usize) -> &'a [T] {
        debug_assert_eq!(self.col_stride, 1);
        assert!(r < self.rows, "row {r} of {}", self.rows);
        let start = r * self.row_stride;
        &self.data[start..start + self.cols]
    }

    /// The band of columns `range` (same rows, same row stride).
    pub fn columns(self, range: Range<usize>) -> Self {
        assert!(range.start <= range.end && range.end <= self.cols);
        let start = (range.start * self.col_stride).min(self.data.len());
        MatRef {
            data: &self.data[start..],
            cols: range.len(),
            ..self
        }
    }

    /// The `count` rows from row `first` on (same columns, same strides).
    pub fn row_band(self, first: usize, count: usize) -> Self {
        assert!(
            first + count <= self.rows,
            "rows {first}..{} of {}",
            first + count,
            self.rows
        );
        let start = (first * self.row_stride).min(self.data.len());
        MatRef {
            data: &self.data[start..],
            rows: count,
            ..self
        }
    }

    /// The elements of a dense view, row after row.
    ///
    /// # Panics
    /// If rows are not contiguous (`row_stride ≠ cols`, with more than one row).
    pub fn as_slice(&self) -> &'a [T] {
        assert!(self.col_stride == 1 && (self.rows <= 1 || self.row_stride == self.cols));
        &self.data[..self.rows * self.cols]
    }

    /// The transpose (no copy).
    pub(crate) fn t(self) -> Self {
        MatRef {
            data: self.data,
            rows: self.cols,
            cols: self.rows,
            row_stride: self.col_stride,
            col_stride: self.row_stride,
        }
    }
}

impl<'a, T> MatMut<'a, T> {
    /// Row-major `rows × cols`, row `r` starting at `data[r * row_stride]`.
    ///
    /// # Panics
    /// If `cols > row_stride` (with more than one row) or `data` is too short.
    pub fn new(data: &'a mut [T], rows: usize, cols: usize, row_stride: usize) -> Self {
        check_shape(data.len(), rows, cols, row_stride);
        MatMut {
            data,
            rows,
            cols,
            row_stride,
            col_stride: 1,
        }
    }

    /// Dense row-major `rows × cols` (row stride `cols`).
    pub fn dense(data: &'a mut [T], rows: usize, cols: usize) -> Self {
        Self::new(data, rows, cols, cols)
    }

    /// Column-major `rows × cols` (column `c` starting at `data[c * rows]`).
    pub(crate) fn column_major(data: &'a mut [T], rows: usize, cols: usize) -> Self {
        assert!(rows * cols <= data.len());
        MatMut {
            data,
            rows,
            cols,
            row_stride: 1,
            col_stride: rows,
        }
    }

    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Number of columns.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Distance between the starts of consecutive rows.
    pub fn row_stride(&self) -> usize {
        self.row_stride
    }

    /// Row `r`, writable.
    pub fn row_mut(&mut self, r: usize) -> &mut [T] {
        debug_assert_eq!(self.col_stride, 1);
        assert!(r < self.rows, "row {r} of {}", self.rows);
        let start = r * self.row_stride;
        &mut self.data[start..start + self.cols]
    }

    /// The band of columns `range` (same rows, same row stride).
    pub fn columns(self, range: Range<usize>) -> MatMut<'a, T> {
        assert!(range.start <= range.end && range.end <= self.cols);
        let start = (range.start * self.col_stride).min(self.data.len());
        MatMut {
            data: &mut self.data[start..],
            rows: self.rows,
            cols: range.len(),
            row_stride: self.row_stride,
            col_stride: self.col_stride,
        }
    }

    /// A read-only view of the same matrix.
    pub fn as_ref(&self) -> MatRef<'_, T> {
        MatRef {
            data: self.data,
            rows: self.rows,
            cols: self.cols,
            row_stride: self.row_stride,
            col_stride: self.col_stride,
        }
    }

    /// The same view for a shorter borrow, so that `self` stays usable afterwards.
    pub fn rb_mut(&mut self) -> MatMut<'_, T> {
        MatMut {
            data: self.data,
            rows: self.rows,
            cols: self.cols,
            row_stride: self.row_stride,
            col_stride: self.col_stride,
        }
    }

    /// The elements of a dense view, row after row, writable.
    ///
    /// # Panics
    /// If rows are not contiguous (`row_stride ≠ cols`, with more than one row).
    pub fn into_slice(self) -> &'a mut [T] {
        assert!(self.col_stride == 1 && (self.rows <= 1 || self.row_stride == self.cols));
        &mut self.data[..self.rows * self.cols]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_column_band_keeps_the_row_stride() {
        let data: Vec<u32> = (0..12).collect(); // 3 × 4
        let m = MatRef::dense(&data, 3, 4);
        let band = m.columns(1..3);
        assert_eq!((band.rows(), band.cols(), band.row_stride()), (3, 2, 4));
        assert_eq!(band.row(0), &[1, 2]);
        assert_eq!(band.row(2), &[9, 10]);
        let t = m.t();
        assert_eq!((t.rows, t.cols, t.row_stride, t.col_stride), (4, 3, 1, 4));
        let mut out = vec![0u32; 12];
        let mut w = MatMut::dense(&mut out, 3, 4).columns(2..4);
        w.row_mut(1).copy_from_slice(&[7, 8]);
        assert_eq!(w.as_ref().row(1), &[7, 8]);
        assert_eq!(&out[4..8], &[0, 0, 7, 8]);
    }

    #[test]
    #[should_panic(expected = "needs more than")]
    fn a_view_longer_than_its_slice_is_refused() {
        let data = [0.0f32; 10];
        MatRef::new(&data, 3, 4, 4);
    }
}

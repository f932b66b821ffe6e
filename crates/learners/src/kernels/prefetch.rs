//! Cache hints for gathering a minibatch: sampled rows are scattered over hundreds of
//! megabytes of replay buffer, so the gather is bound by memory latency, and hinting a few
//! rows ahead lets the loads overlap.

/// Hints the processor to start loading every 64-byte line of `row` into cache (no effect on
/// results; nothing on other architectures than x86-64).
#[inline]
pub(crate) fn prefetch(row: &[f32]) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        let len = row.len();
        if len == 0 {
            return;
        }
        let mut k = 0;
        while k < len {
            // SAFETY: prefetching is a hint with no effect on memory; the address is inside
            // `row`.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(row[k..].as_ptr() as *const i8) };
            k += 16;
        }
        // SAFETY: as above; `len ≥ 1`.
        unsafe { _mm_prefetch::<_MM_HINT_T0>(row[len - 1..].as_ptr() as *const i8) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = row;
}

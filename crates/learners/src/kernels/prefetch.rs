//! Cache and page hints for gathering a minibatch: sampled rows are scattered over hundreds of
//! megabytes of replay buffer, so the gather is bound by memory latency; hinting a few rows
//! ahead lets the loads overlap, and huge pages keep the address translations cached.

/// Hints the processor to start loading every 64-byte line of `row` into cache (no effect on
/// results; nothing on other architectures than x86-64).
#[inline]
pub(crate) fn prefetch<T>(row: &[T]) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_mm_prefetch, _MM_HINT_T0};
        let len = std::mem::size_of_val(row);
        if len == 0 {
            return;
        }
        let start = row.as_ptr() as *const i8;
        let mut k = 0;
        while k < len {
            // SAFETY: prefetching is a hint with no effect on memory; the address is inside
            // `row`.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(start.add(k)) };
            k += 64;
        }
        // SAFETY: as above; `len ≥ 1`.
        unsafe { _mm_prefetch::<_MM_HINT_T0>(start.add(len - 1)) };
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = row;
}

/// Asks the kernel to back `buffer` with 2 MiB pages where it can (Linux transparent huge
/// pages in `madvise` mode): rows sampled at random from a buffer of hundreds of megabytes
/// then miss the TLB far less often. A hint only: no effect on contents or results, and
/// nothing happens on other systems or where the kernel declines.
pub(crate) fn advise_huge_pages<T>(buffer: &mut [T]) {
    #[cfg(target_os = "linux")]
    {
        const HUGE: usize = 2 << 20;
        let (start, len) = (buffer.as_mut_ptr() as usize, std::mem::size_of_val(buffer));
        // madvise needs a page-aligned start; only whole 2 MiB pages can be huge anyway.
        let aligned = start.next_multiple_of(HUGE);
        let end = (start + len) / HUGE * HUGE;
        if end > aligned {
            // SAFETY: the range lies inside `buffer`, which this call borrows mutably;
            // MADV_HUGEPAGE changes no contents, and an error (an old kernel, THP disabled)
            // leaves the mapping as it was.
            unsafe {
                libc::madvise(
                    aligned as *mut libc::c_void,
                    end - aligned,
                    libc::MADV_HUGEPAGE,
                );
            }
        }
    }
    #[cfg(not(target_os = "linux"))]
    let _ = buffer;
}

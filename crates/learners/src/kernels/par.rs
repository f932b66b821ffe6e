//! Work split over the threads of a learner's team, in pieces that never depend on the
//! number of threads.
//!
//! A row-parallel pass cuts its rows into pieces of [`ROW_CHUNK`] rows whatever the thread
//! count; a reduction over rows (a weight gradient, a loss) is a share per piece, and the
//! shares are added in piece order afterwards. So the floating-point operations and their order
//! are the same with 1 thread or 16: results are bit-identical for any thread count. Outside a
//! team (or in a team of one thread) the same pieces run one after another on the calling
//! thread.
//!
//! Thread `t` of `T` takes pieces `t, t + T, …` of a call first and then helps with what is
//! left, so the same rows tend to stay on the same core from one pass to the next (which thread
//! runs a piece never changes its result).
//!
//! The team is a handful of threads that spin while an update round runs, stay awake (yielding
//! their core) for a few milliseconds after it, and sleep between rounds. Its pieces are tens of
//! microseconds long; a pool whose idle workers sleep (rayon) spends about as long waking them
//! as the pieces take, and ran an update round on two threads no faster than on one
//! (`pcmarl bench update --threads 2`, see the README).

use std::cell::Cell;
use std::sync::atomic::{AtomicBool, AtomicPtr, AtomicU64, AtomicUsize, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;

use crate::linalg::MatMut;

/// Rows per piece of a row-parallel pass.
pub(crate) const ROW_CHUNK: usize = 256;

/// The pieces of one parallel call: `run(i)` for `i < pieces`.
struct Job<'a> {
    run: &'a (dyn Fn(usize) + Sync),
}

/// What the team's threads share. `ticket` packs the call's number (high 32 bits), its piece
/// count (16 bits) and the next unclaimed piece (low 16 bits); a thread runs piece `i` only
/// after moving the ticket from `i` to `i + 1` within the same call, so it reads `job` only
/// while the call that owns it is still waiting for that piece.
struct Shared {
    ticket: AtomicU64,
    /// For calls of at most [`CLAIM_BITS`] pieces: the call's number (low 32 bits, in the
    /// high half) and one bit per claimed piece.
    claims: AtomicU64,
    /// Threads in the team.
    threads: usize,
    job: AtomicPtr<Job<'static>>,
    done: AtomicUsize,
    /// Threads spin while set (an update round is running) and sleep otherwise.
    active: AtomicBool,
    shutdown: AtomicBool,
}

const PIECES_BITS: u32 = 16;
/// Calls of at most this many pieces are claimed piece by piece, each thread taking its own
/// pieces first ([`Shared::work_on`]).
const CLAIM_BITS: usize = 32;
const MAX_PIECES: usize = (1 << PIECES_BITS) - 1;

fn unpack(t: u64) -> (u64, usize, usize) {
    (
        t >> 32,
        ((t >> PIECES_BITS) & MAX_PIECES as u64) as usize,
        (t & MAX_PIECES as u64) as usize,
    )
}

impl Shared {
    /// Claims and runs pieces of the call numbered `call` until none is left; `me` is this
    /// thread's place in the team (0 for the caller).
    fn work_on(&self, call: u64, me: usize) {
        let (c, pieces, _) = unpack(self.ticket.load(Ordering::Acquire));
        if c != call {
            return;
        }
        if pieces > CLAIM_BITS {
            return self.work_in_order(call);
        }
        // Its own pieces first (me, me + threads, …: the same rows as in the calls before, still
        // in this core's caches), then whatever is left.
        let own = (me..pieces).step_by(self.threads);
        for p in own.chain(0..pieces) {
            if self.claim(call, p) {
                self.run_claimed(p);
            }
        }
    }

    /// Claims piece `p` of call `call`; false if it is taken or the call is over.
    fn claim(&self, call: u64, p: usize) -> bool {
        let tag = (call & 0xFFFF_FFFF) << 32;
        let bit = 1u64 << p;
        let mut w = self.claims.load(Ordering::Acquire);
        loop {
            if w & !0xFFFF_FFFF != tag || w & bit != 0 {
                return false;
            }
            match self
                .claims
                .compare_exchange_weak(w, w | bit, Ordering::AcqRel, Ordering::Acquire)
            {
                Ok(_) => return true,
                Err(now) => w = now,
            }
        }
    }

    /// Runs a claimed piece of the current call and counts it.
    fn run_claimed(&self, p: usize) {
        // SAFETY: piece `p` of the current call is claimed, and that call does not return (so
        // its job stays alive) before `done` counts the piece.
        let job = unsafe { &*self.job.load(Ordering::Acquire) };
        (job.run)(p);
        self.done.fetch_add(1, Ordering::AcqRel);
    }

    /// [`Shared::work_on`] for calls of more than [`CLAIM_BITS`] pieces: the next unclaimed
    /// piece, in order, from the ticket.
    fn work_in_order(&self, call: u64) {
        let mut t = self.ticket.load(Ordering::Acquire);
        loop {
            let (c, pieces, next) = unpack(t);
            if c != call || next >= pieces {
                return;
            }
            match self
                .ticket
                .compare_exchange_weak(t, t + 1, Ordering::AcqRel, Ordering::Acquire)
            {
                Ok(_) => {
                    self.run_claimed(next);
                    t = self.ticket.load(Ordering::Acquire);
                }
                Err(now) => t = now,
            }
        }
    }
}

/// A learner's threads: the caller plus `threads − 1` helpers.
#[derive(Debug)]
pub(crate) struct Team {
    shared: Arc<SharedHandle>,
    helpers: Vec<JoinHandle<()>>,
    threads: usize,
}

/// `Shared` behind a type that can be `Debug`.
struct SharedHandle(Shared);

impl std::fmt::Debug for SharedHandle {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Team")
    }
}

thread_local! {
    /// The team the current thread posts to, while it runs an update round; null otherwise,
    /// and while it runs a piece (nested calls run inline).
    static CURRENT: Cell<*const Shared> = const { Cell::new(std::ptr::null()) };
}

impl Team {
    /// A team of `threads` threads in all (at least 2).
    pub(crate) fn new(threads: usize) -> std::io::Result<Team> {
        assert!(threads >= 2);
        let shared = Arc::new(SharedHandle(Shared {
            ticket: AtomicU64::new(0),
            claims: AtomicU64::new(0),
            threads,
            job: AtomicPtr::new(std::ptr::null_mut()),
            done: AtomicUsize::new(0),
            active: AtomicBool::new(false),
            shutdown: AtomicBool::new(false),
        }));
        let mut helpers = Vec::with_capacity(threads - 1);
        for i in 1..threads {
            let s = Arc::clone(&shared);
            let spawned = std::thread::Builder::new()
                .name(format!("learner-{i}"))
                .spawn(move || helper(&s.0, i));
            match spawned {
                Ok(h) => helpers.push(h),
                Err(e) => {
                    let team = Team {
                        shared,
                        helpers,
                        threads,
                    };
                    drop(team);
                    return Err(e);
                }
            }
        }
        Ok(Team {
            shared,
            helpers,
            threads,
        })
    }

    /// Threads in all.
    pub(crate) fn threads(&self) -> usize {
        self.threads
    }

    /// Runs `f` on the calling thread with the team's helpers spinning, ready for the
    /// [`for_each_piece`] calls inside it.
    pub(crate) fn run<R>(&self, f: impl FnOnce() -> R) -> R {
        let s = &self.shared.0;
        s.active.store(true, Ordering::Release);
        for h in &self.helpers {
            h.thread().unpark();
        }
        struct Leave<'a>(&'a Shared);
        impl Drop for Leave<'_> {
            fn drop(&mut self) {
                self.0.active.store(false, Ordering::Release);
                CURRENT.with(|c| c.set(std::ptr::null()));
            }
        }
        CURRENT.with(|c| c.set(s as *const Shared));
        let _leave = Leave(s);
        f()
    }
}

impl Drop for Team {
    fn drop(&mut self) {
        let s = &self.shared.0;
        s.shutdown.store(true, Ordering::Release);
        for h in self.helpers.drain(..) {
            h.thread().unpark();
            let _ = h.join();
        }
    }
}

/// Spins of a waiting thread before it starts yielding its core at each turn (so that a
/// machine with more busy threads than cores still makes progress).
const SPINS_BEFORE_YIELD: u32 = 1 << 14;

/// One turn of a wait that has lasted `spins` turns.
fn wait_turn(spins: &mut u32) {
    if *spins < SPINS_BEFORE_YIELD {
        *spins += 1;
        std::hint::spin_loop();
    } else {
        std::thread::yield_now();
    }
}

/// How long a helper keeps waiting awake after an update round before it sleeps: training
/// steps the environment for a millisecond or so between rounds, and a helper woken from sleep
/// comes back tens of microseconds late (on a virtual machine, later still).
const GRACE: std::time::Duration = std::time::Duration::from_millis(3);

fn helper(s: &Shared, me: usize) {
    // Helpers run nothing but update rounds.
    super::denormal::FlushGuard::forever();
    let mut seen = 0u64;
    let mut spins = 0;
    let mut idle_since: Option<std::time::Instant> = None;
    loop {
        if s.shutdown.load(Ordering::Acquire) {
            return;
        }
        let (call, pieces, next) = unpack(s.ticket.load(Ordering::Acquire));
        if call != seen && next < pieces {
            s.work_on(call, me);
            seen = call;
            spins = 0;
        } else if s.active.load(Ordering::Acquire) {
            idle_since = None;
            wait_turn(&mut spins);
        } else if idle_since
            .get_or_insert_with(std::time::Instant::now)
            .elapsed()
            < GRACE
        {
            // Yield at every turn: a thread that has work (a checkpoint being written at low
            // priority) gets the core, and this one is back within microseconds otherwise.
            std::thread::yield_now();
        } else {
            spins = 0;
            idle_since = None;
            std::thread::park();
        }
    }
}

/// Threads of the current team (1 outside one, and inside a piece). What is cut into pieces
/// by this count may run faster for it, never differently.
pub(crate) fn threads() -> usize {
    let team = CURRENT.with(|c| c.get());
    if team.is_null() {
        1
    } else {
        // SAFETY: CURRENT is set only inside `Team::run`, which keeps the team alive.
        unsafe { &*team }.threads
    }
}

/// Runs `run(i)` for every `i < pieces`: spread over the current team, or one after another.
/// Each index runs exactly once, on some thread.
pub(crate) fn for_each_piece(pieces: usize, run: &(dyn Fn(usize) + Sync)) {
    let team = CURRENT.with(|c| c.get());
    if team.is_null() || pieces <= 1 || pieces > MAX_PIECES {
        (0..pieces).for_each(run);
        return;
    }
    // SAFETY: CURRENT is set only inside `Team::run`, which keeps the team alive.
    let s = unsafe { &*team };
    let job = Job { run };
    // SAFETY: the lifetime is erased only for the duration of this call, which waits below
    // until every piece has finished, and no thread reads `job` for a piece it has not
    // claimed.
    let job_ptr = &job as *const Job<'_> as *mut Job<'static>;
    let (last_call, _, _) = unpack(s.ticket.load(Ordering::Acquire));
    let call = last_call + 1;
    s.done.store(0, Ordering::Release);
    s.job.store(job_ptr, Ordering::Release);
    s.claims
        .store((call & 0xFFFF_FFFF) << 32, Ordering::Release);
    s.ticket.store(
        (call << 32) | ((pieces as u64) << PIECES_BITS),
        Ordering::Release,
    );
    // Pieces run here do not post again: nested calls run inline.
    CURRENT.with(|c| c.set(std::ptr::null()));
    s.work_on(call, 0);
    let mut spins = 0;
    while s.done.load(Ordering::Acquire) < pieces {
        wait_turn(&mut spins);
    }
    CURRENT.with(|c| c.set(team));
}

/// What a piece of a parallel call owns, handed to it by value: the pieces of a call share
/// `&[Mutex<Option<X>>]`, and piece `i` takes item `i` (`None` if taken already).
pub(crate) fn take_once<X>(item: &std::sync::Mutex<Option<X>>) -> Option<X> {
    item.lock().unwrap_or_else(|e| e.into_inner()).take()
}

/// A raw pointer that may cross threads (each piece touches its own rows only).
struct SendPtr<T>(*mut T);
impl<T> Clone for SendPtr<T> {
    fn clone(&self) -> Self {
        *self
    }
}
impl<T> Copy for SendPtr<T> {}
// SAFETY: used only to hand each piece a disjoint sub-slice of a `&mut [T]` with `T: Send`.
unsafe impl<T: Send> Send for SendPtr<T> {}
// SAFETY: as above.
unsafe impl<T: Send> Sync for SendPtr<T> {}

/// A `rows × width` buffer cut into the pieces of [`ROW_CHUNK`] rows that a
/// [`for_each_piece`] call hands out one per index.
pub(crate) struct RowPieces<T> {
    ptr: SendPtr<T>,
    rows: usize,
    width: usize,
}

/// Two handles to the same pieces, for two steps that take piece `i` one after the other
/// (each step's contract: once each).
impl<T> Clone for RowPieces<T> {
    fn clone(&self) -> Self {
        RowPieces { ..*self }
    }
}

impl<T: Send> RowPieces<T> {
    pub(crate) fn new(buffer: &mut [T], rows: usize, width: usize) -> Self {
        assert!(buffer.len() >= rows * width);
        RowPieces {
            ptr: SendPtr(buffer.as_mut_ptr()),
            rows,
            width,
        }
    }

    /// Number of pieces.
    pub(crate) fn count(&self) -> usize {
        self.rows.div_ceil(ROW_CHUNK)
    }

    /// Piece `i`: its first row and its rows.
    ///
    /// # Safety
    /// Each `i` at most once while the buffer given to [`RowPieces::new`] is borrowed (as
    /// [`for_each_piece`] runs each index once).
    // Handing out disjoint `&mut` pieces from a shared handle is the point of this type; the
    // contract is on the caller (each piece once).
    #[allow(clippy::mut_from_ref)]
    pub(crate) unsafe fn piece(&self, i: usize) -> (usize, &mut [T]) {
        let first = i * ROW_CHUNK;
        assert!(first < self.rows);
        let count = ROW_CHUNK.min(self.rows - first);
        let ptr = self.ptr;
        // SAFETY: rows first..first + count lie inside the buffer (asserted in `new`), and the
        // caller takes each piece once.
        let rows = unsafe {
            std::slice::from_raw_parts_mut(ptr.0.add(first * self.width), count * self.width)
        };
        (first, rows)
    }
}

/// A buffer whose disjoint ranges the pieces of a [`for_each_piece`] call write, each range
/// one piece's.
pub(crate) struct Disjoint<T> {
    ptr: SendPtr<T>,
    len: usize,
}

impl<T: Send> Disjoint<T> {
    pub(crate) fn new(buffer: &mut [T]) -> Self {
        Disjoint {
            ptr: SendPtr(buffer.as_mut_ptr()),
            len: buffer.len(),
        }
    }

    /// The values `range`.
    ///
    /// # Safety
    /// No two ranges in use at once overlap, while the buffer given to [`Disjoint::new`] is
    /// borrowed.
    #[allow(clippy::mut_from_ref)]
    pub(crate) unsafe fn range(&self, range: std::ops::Range<usize>) -> &mut [T] {
        assert!(range.start <= range.end && range.end <= self.len);
        let ptr = self.ptr;
        // SAFETY: the range lies inside the buffer (asserted); the caller keeps ranges apart.
        unsafe { std::slice::from_raw_parts_mut(ptr.0.add(range.start), range.len()) }
    }
}

/// A buffer cut into `count` slots of `len` values, one per index of a [`for_each_piece`]
/// call.
pub(crate) struct Slots<T> {
    ptr: SendPtr<T>,
    len: usize,
    count: usize,
}

impl<T: Send> Slots<T> {
    pub(crate) fn new(buffer: &mut [T], len: usize, count: usize) -> Self {
        assert!(buffer.len() >= len * count);
        Slots {
            ptr: SendPtr(buffer.as_mut_ptr()),
            len,
            count,
        }
    }

    /// Every slot, once the pieces that wrote them are done (`&mut self`: no slot handed
    /// out is alive).
    ///
    /// # Safety
    /// While the buffer given to [`Slots::new`] is borrowed.
    pub(crate) unsafe fn values(&mut self) -> &[T] {
        // SAFETY: the buffer holds `len · count` values (asserted in `new`) and is still
        // borrowed (the caller's contract).
        unsafe { std::slice::from_raw_parts(self.ptr.0, self.len * self.count) }
    }

    /// Slot `i`.
    ///
    /// # Safety
    /// Each `i` at most once while the buffer given to [`Slots::new`] is borrowed.
    #[allow(clippy::mut_from_ref)]
    pub(crate) unsafe fn slot(&self, i: usize) -> &mut [T] {
        assert!(i < self.count);
        let ptr = self.ptr;
        // SAFETY: slot i lies inside the buffer (asserted in `new`); the caller takes it once.
        unsafe { std::slice::from_raw_parts_mut(ptr.0.add(i * self.len), self.len) }
    }
}

/// A buffer cut into consecutive chunks of `len` values (the last one shorter), one per index
/// of a [`for_each_piece`] call.
pub(crate) struct Chunks<T> {
    ptr: SendPtr<T>,
    total: usize,
    len: usize,
}

impl<T: Send> Chunks<T> {
    pub(crate) fn new(buffer: &mut [T], len: usize) -> Self {
        assert!(len > 0);
        Chunks {
            ptr: SendPtr(buffer.as_mut_ptr()),
            total: buffer.len(),
            len,
        }
    }

    /// Number of chunks.
    pub(crate) fn count(&self) -> usize {
        self.total.div_ceil(self.len)
    }

    /// Chunk `i`: its first index in the buffer and its values.
    ///
    /// # Safety
    /// Each `i` at most once while the buffer given to [`Chunks::new`] is borrowed.
    #[allow(clippy::mut_from_ref)]
    pub(crate) unsafe fn chunk(&self, i: usize) -> (usize, &mut [T]) {
        let start = i * self.len;
        assert!(start < self.total);
        let n = self.len.min(self.total - start);
        let ptr = self.ptr;
        // SAFETY: the chunk lies inside the buffer; the caller takes it once.
        (start, unsafe {
            std::slice::from_raw_parts_mut(ptr.0.add(start), n)
        })
    }
}

/// A strided matrix whose row bands the pieces of a [`for_each_piece`] call write, one band
/// per piece.
pub(crate) struct MatRows<T> {
    ptr: SendPtr<T>,
    len: usize,
    rows: usize,
    cols: usize,
    row_stride: usize,
}

impl<T: Send> MatRows<T> {
    pub(crate) fn new(m: MatMut<'_, T>) -> Self {
        assert_eq!(m.col_stride, 1, "row bands of a row-major view");
        MatRows {
            ptr: SendPtr(m.data.as_mut_ptr()),
            len: m.data.len(),
            rows: m.rows,
            cols: m.cols,
            row_stride: m.row_stride,
        }
    }

    /// Rows `first..first + count`.
    ///
    /// # Safety
    /// Bands taken while the view given to [`MatRows::new`] is borrowed must not overlap.
    pub(crate) unsafe fn band(&self, first: usize, count: usize) -> MatMut<'_, T> {
        assert!(first + count <= self.rows && count > 0);
        let start = first * self.row_stride;
        let end = (start + (count - 1) * self.row_stride + self.cols).min(self.len);
        let ptr = self.ptr;
        // SAFETY: the band lies inside the view's slice; the caller keeps bands disjoint
        // (rows of a row-major view with cols ≤ row_stride do not interleave).
        let data = unsafe { std::slice::from_raw_parts_mut(ptr.0.add(start), end - start) };
        MatMut::new(data, count, self.cols, self.row_stride)
    }
}

/// Calls `f(first_row, rows_a, rows_b)` for every piece of the first `rows` rows of two
/// buffers cut at the same rows (rows of `a_width` and `b_width` elements; `b_width` may be 0:
/// `rows_b` is then empty), pieces in parallel inside a team. The tests' layer-by-layer
/// reference passes use it.
#[cfg(test)]
pub(crate) fn rows2<T, U, F>(
    a: &mut [T],
    a_width: usize,
    b: &mut [U],
    b_width: usize,
    rows: usize,
    f: F,
) where
    T: Send,
    U: Send,
    F: Fn(usize, &mut [T], &mut [U]) + Sync,
{
    let (a, b) = (
        RowPieces::new(a, rows, a_width),
        RowPieces::new(b, rows, b_width),
    );
    for_each_piece(a.count(), &|i| {
        // SAFETY: for_each_piece runs each index once.
        let ((first, x), (_, y)) = unsafe { (a.piece(i), b.piece(i)) };
        f(first, x, y);
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pieces_cover_every_row_once_in_and_out_of_a_team() {
        let run = || {
            let mut a = vec![0usize; 1000 * 3];
            let mut b = vec![0usize; 1000];
            rows2(&mut a, 3, &mut b, 1, 1000, |r0, x, y| {
                for (r, row) in x.chunks_mut(3).enumerate() {
                    row.iter_mut().for_each(|v| *v += r0 + r);
                    y[r] += 1;
                }
            });
            (a, b)
        };
        let (a, b) = run();
        assert!(b.iter().all(|&v| v == 1));
        assert!(a
            .chunks(3)
            .enumerate()
            .all(|(r, row)| row.iter().all(|&v| v == r)));
        let team = Team::new(3).unwrap();
        for _ in 0..200 {
            assert_eq!(team.run(run), (a.clone(), b.clone()));
        }
    }

    /// Calls of every size up to beyond the claim bitmask (claimed piece by piece below it,
    /// from the ticket above it), back to back: every piece runs exactly once per call.
    #[test]
    fn every_piece_of_every_call_runs_once() {
        let team = Team::new(3).unwrap();
        let counts: Vec<AtomicUsize> = (0..CLAIM_BITS + 8).map(|_| AtomicUsize::new(0)).collect();
        team.run(|| {
            for round in 0..300 {
                let pieces = round % (CLAIM_BITS + 8) + 1;
                for_each_piece(pieces, &|i| {
                    counts[i].fetch_add(1, Ordering::Relaxed);
                });
                for (i, c) in counts.iter().enumerate() {
                    let want = usize::from(i < pieces);
                    assert_eq!(
                        c.swap(0, Ordering::Relaxed),
                        want,
                        "call {round}, piece {i}"
                    );
                }
            }
        });
    }
}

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

use std::marker::PhantomData;
use std::ops::Range;

use smallvec::SmallVec;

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

// ---------------------------------------------------------------------------------------------
// Parts: what the pieces of a parallel call own, handed out safely.
//
// A pass's buffers are cut into parts, one per index of the call ([`for_each`]): the rows of
// a piece of a buffer, a slot per piece, chunks of a gradient, ranges of a draw. The types
// below hand each index its own part once per call; everything else in the crate builds on
// them with safe code: tuples, [`Option`]s and [`Each`] zip parts of the same index, [`Chain`]
// puts calls one after another, and a type of the mathematics assembles its own parts from
// its fields' ([`Compose`]).

/// What a [`Parts`] hands to one index of a parallel call that borrows it for `'p` (the
/// second parameter bounds `'p` by the type's own lifetimes).
pub(crate) trait Part<'p, Bound = &'p Self> {
    type Out;
}

/// The part `P` hands to an index for `'p`.
pub(crate) type PartOf<'p, P> = <P as Part<'p>>::Out;

/// Something cut into disjoint parts, one per index of a parallel call ([`for_each`]).
///
/// # Safety
/// Parts of different indices never alias mutably: `part(i)` and `part(j)` (`i ≠ j`) may be
/// used at the same time on two threads.
pub(crate) unsafe trait Parts: Sync + for<'p> Part<'p> {
    /// Number of parts; `None`: any (a part without rows, such as an absent buffer).
    fn count(&self) -> Option<usize>;

    /// Part `i`.
    ///
    /// # Safety
    /// Each `i` at most once while `self` is borrowed.
    unsafe fn part(&self, i: usize) -> PartOf<'_, Self>;
}

/// Runs `f(i, part i)` for every part of `parts`: spread over the current team, or one after
/// another ([`for_each_piece`]). Each index gets its part once, and the parts live no longer
/// than the call.
pub(crate) fn for_each<P: Parts>(parts: P, f: impl for<'p> Fn(usize, PartOf<'p, P>) + Sync) {
    let count = parts.count().expect("one of the parts has a count");
    let parts = &parts;
    for_each_piece(count, &|i| {
        // SAFETY: for_each_piece runs each index once; `f` takes the part for a lifetime of
        // its own (so it cannot keep it beyond this call).
        f(i, unsafe { parts.part(i) })
    });
}

/// The common count of two parts zipped (`None` takes any).
fn zip_count(a: Option<usize>, b: Option<usize>) -> Option<usize> {
    match (a, b) {
        (Some(a), Some(b)) => {
            assert_eq!(a, b, "parts zipped have as many pieces");
            Some(a)
        }
        (a, None) => a,
        (None, b) => b,
    }
}

macro_rules! tuple_parts {
    ($($name:ident),+) => {
        impl<'p, $($name: Parts),+> Part<'p> for ($($name,)+) {
            type Out = ($(PartOf<'p, $name>,)+);
        }
        // SAFETY: part `i` of a tuple is part `i` of each member: the members' parts are
        // disjoint from each other's (distinct values) and, member by member, across indices.
        unsafe impl<$($name: Parts),+> Parts for ($($name,)+) {
            fn count(&self) -> Option<usize> {
                #[allow(non_snake_case)]
                let ($($name,)+) = self;
                let count = None;
                $(let count = zip_count(count, $name.count());)+
                count
            }
            unsafe fn part(&self, i: usize) -> PartOf<'_, Self> {
                #[allow(non_snake_case)]
                let ($($name,)+) = self;
                // SAFETY: index i once (the caller's contract), for every member.
                unsafe { ($($name.part(i),)+) }
            }
        }
    };
}

tuple_parts!(A, B);
tuple_parts!(A, B, C);
tuple_parts!(A, B, C, D);
tuple_parts!(A, B, C, D, E);
tuple_parts!(A, B, C, D, E, F);
tuple_parts!(A, B, C, D, E, F, G);
tuple_parts!(A, B, C, D, E, F, G, H);

impl<'p, P: Parts> Part<'p> for Option<P> {
    type Out = Option<PartOf<'p, P>>;
}

// SAFETY: the inner value's parts, when there is one.
unsafe impl<P: Parts> Parts for Option<P> {
    fn count(&self) -> Option<usize> {
        self.as_ref().and_then(P::count)
    }

    unsafe fn part(&self, i: usize) -> PartOf<'_, Self> {
        // SAFETY: index i once (the caller's contract).
        self.as_ref().map(|p| unsafe { p.part(i) })
    }
}

/// Inline room of [`Each`] and [`Chain`] (a network's layers, a set's critics, the agents a
/// critic sees). A piece's parts are moved by value a few times on their way to it: at 16,
/// the parts of the critic pass alone were tens of kilobytes, and an update round 2 % slower
/// (`pcmarl bench update`, alternated); more values than this spill to the heap.
const INLINE: usize = 8;

/// The part of an [`Each`]: its values' parts, inline for up to 8 values.
pub(crate) type EachPart<X> = SmallVec<[X; INLINE]>;

/// Several values cut at the same pieces: part `i` is each one's part `i`, in order.
pub(crate) struct Each<P>(pub SmallVec<[P; INLINE]>);

impl<P> FromIterator<P> for Each<P> {
    fn from_iter<I: IntoIterator<Item = P>>(iter: I) -> Self {
        Each(iter.into_iter().collect())
    }
}

impl<'p, P: Parts> Part<'p> for Each<P> {
    type Out = EachPart<PartOf<'p, P>>;
}

// SAFETY: as for tuples, member by member.
unsafe impl<P: Parts> Parts for Each<P> {
    fn count(&self) -> Option<usize> {
        self.0.iter().fold(None, |c, p| zip_count(c, p.count()))
    }

    unsafe fn part(&self, i: usize) -> PartOf<'_, Self> {
        // SAFETY: index i once (the caller's contract), for every member.
        self.0.iter().map(|p| unsafe { p.part(i) }).collect()
    }
}

/// Several values' parts one after another: the indices of the first value's parts, then
/// the second's, and so on; a part comes with the number of its value.
pub(crate) struct Chain<P>(pub SmallVec<[P; INLINE]>);

impl<P> FromIterator<P> for Chain<P> {
    fn from_iter<I: IntoIterator<Item = P>>(iter: I) -> Self {
        Chain(iter.into_iter().collect())
    }
}

impl<'p, P: Parts> Part<'p> for Chain<P> {
    type Out = (usize, PartOf<'p, P>);
}

// SAFETY: distinct indices of the chain are distinct parts of one value, or parts of distinct
// values.
unsafe impl<P: Parts> Parts for Chain<P> {
    fn count(&self) -> Option<usize> {
        Some(self.0.iter().map(|p| p.count().unwrap_or(0)).sum())
    }

    unsafe fn part(&self, i: usize) -> PartOf<'_, Self> {
        let mut i = i;
        for (v, p) in self.0.iter().enumerate() {
            let c = p.count().unwrap_or(0);
            if i < c {
                // SAFETY: index i of the chain is index i of this value alone, once.
                return (v, unsafe { p.part(i) });
            }
            i -= c;
        }
        panic!("part beyond the chain")
    }
}

/// A type of the mathematics whose part is assembled from the parts of its fields (safe
/// code: the fields hand out the parts).
pub(crate) trait Compose: Sync + for<'p> Part<'p> {
    /// The fields cut into parts (a tuple of them, say).
    type Fields: Parts;

    fn fields(&self) -> &Self::Fields;

    /// Part `i` from its fields' parts `i`.
    fn compose<'p>(&'p self, fields: PartOf<'p, Self::Fields>) -> PartOf<'p, Self>;
}

// SAFETY: a composed part is made of its fields' parts of the same index alone.
unsafe impl<C: Compose> Parts for C {
    fn count(&self) -> Option<usize> {
        self.fields().count()
    }

    unsafe fn part(&self, i: usize) -> PartOf<'_, Self> {
        // SAFETY: index i once (the caller's contract).
        self.compose(unsafe { self.fields().part(i) })
    }
}

/// A borrowed buffer's start, which may cross threads (each part touches its own values).
struct SendPtr<T>(*mut T);

// SAFETY: used only to hand each part a disjoint sub-slice of a `&mut [T]` with `T: Send`.
unsafe impl<T: Send> Send for SendPtr<T> {}
// SAFETY: as above.
unsafe impl<T: Send> Sync for SendPtr<T> {}

/// A borrowed buffer whose disjoint sub-slices parts take.
struct Buffer<'w, T> {
    ptr: SendPtr<T>,
    len: usize,
    borrow: PhantomData<&'w mut ()>,
}

impl<'w, T: Send> Buffer<'w, T> {
    fn new(buffer: &'w mut [T]) -> Self {
        Buffer {
            ptr: SendPtr(buffer.as_mut_ptr()),
            len: buffer.len(),
            borrow: PhantomData,
        }
    }

    /// Values `range`.
    ///
    /// # Safety
    /// No two ranges in use at once overlap.
    #[allow(clippy::mut_from_ref)]
    unsafe fn range(&self, range: Range<usize>) -> &mut [T] {
        assert!(range.start <= range.end && range.end <= self.len);
        // SAFETY: the range lies inside the borrowed buffer; the caller keeps ranges apart.
        unsafe { std::slice::from_raw_parts_mut(self.ptr.0.add(range.start), range.len()) }
    }
}

/// Piece `i` of `rows` rows: its first row and its number of rows.
fn piece_rows(i: usize, rows: usize) -> (usize, usize) {
    let first = i * ROW_CHUNK;
    assert!(first < rows, "piece {i} of {rows} rows");
    (first, ROW_CHUNK.min(rows - first))
}

/// The first `rows` rows (of `width` values) of a buffer, in pieces of [`ROW_CHUNK`] rows:
/// part `i` is piece `i`'s first row and its rows.
pub(crate) struct RowPieces<'w, T> {
    buffer: Buffer<'w, T>,
    rows: usize,
    width: usize,
}

impl<'w, T: Send> RowPieces<'w, T> {
    pub(crate) fn new(buffer: &'w mut [T], rows: usize, width: usize) -> Self {
        assert!(buffer.len() >= rows * width);
        RowPieces {
            buffer: Buffer::new(buffer),
            rows,
            width,
        }
    }
}

impl<'p, T: Send> Part<'p> for RowPieces<'_, T> {
    type Out = (usize, &'p mut [T]);
}

// SAFETY: pieces of rows do not overlap.
unsafe impl<T: Send> Parts for RowPieces<'_, T> {
    fn count(&self) -> Option<usize> {
        Some(self.rows.div_ceil(ROW_CHUNK))
    }

    unsafe fn part(&self, i: usize) -> PartOf<'_, Self> {
        let (first, count) = piece_rows(i, self.rows);
        let start = first * self.width;
        // SAFETY: each piece once (the caller's contract); pieces do not overlap.
        (first, unsafe {
            self.buffer.range(start..start + count * self.width)
        })
    }
}

/// A row-major matrix in bands of [`ROW_CHUNK`] rows: part `i` is rows
/// `i·ROW_CHUNK..` as a matrix.
pub(crate) struct RowBands<'w, T> {
    buffer: Buffer<'w, T>,
    rows: usize,
    cols: usize,
    row_stride: usize,
}

impl<'w, T: Send> RowBands<'w, T> {
    pub(crate) fn new(m: MatMut<'w, T>) -> Self {
        assert_eq!(m.col_stride, 1, "row bands of a row-major view");
        assert!(
            m.cols <= m.row_stride || m.rows <= 1,
            "rows do not interleave"
        );
        RowBands {
            rows: m.rows,
            cols: m.cols,
            row_stride: m.row_stride,
            buffer: Buffer::new(m.data),
        }
    }
}

impl<'p, T: Send> Part<'p> for RowBands<'_, T> {
    type Out = MatMut<'p, T>;
}

// SAFETY: bands of distinct rows of a row-major view with cols ≤ row_stride do not overlap.
unsafe impl<T: Send> Parts for RowBands<'_, T> {
    fn count(&self) -> Option<usize> {
        Some(self.rows.div_ceil(ROW_CHUNK))
    }

    unsafe fn part(&self, i: usize) -> PartOf<'_, Self> {
        let (first, count) = piece_rows(i, self.rows);
        let start = first * self.row_stride;
        let end = (start + (count - 1) * self.row_stride + self.cols).min(self.buffer.len);
        // SAFETY: each band once (the caller's contract); bands do not overlap.
        let data = unsafe { self.buffer.range(start..end) };
        MatMut::new(data, count, self.cols, self.row_stride)
    }
}

/// A buffer cut into `count` slots of `len` values: part `i` is slot `i`.
pub(crate) struct Slots<'w, T> {
    buffer: Buffer<'w, T>,
    len: usize,
    count: usize,
}

impl<'w, T: Send> Slots<'w, T> {
    pub(crate) fn new(buffer: &'w mut [T], len: usize, count: usize) -> Self {
        assert!(buffer.len() >= len * count);
        Slots {
            buffer: Buffer::new(buffer),
            len,
            count,
        }
    }
}

impl<'p, T: Send> Part<'p> for Slots<'_, T> {
    type Out = &'p mut [T];
}

// SAFETY: slots do not overlap.
unsafe impl<T: Send> Parts for Slots<'_, T> {
    fn count(&self) -> Option<usize> {
        Some(self.count)
    }

    unsafe fn part(&self, i: usize) -> PartOf<'_, Self> {
        assert!(i < self.count);
        // SAFETY: each slot once (the caller's contract); slots do not overlap.
        unsafe { self.buffer.range(i * self.len..(i + 1) * self.len) }
    }
}

/// A buffer cut into consecutive chunks of `len` values (the last one shorter): part `i` is
/// chunk `i`'s first index and its values.
pub(crate) struct Chunks<'w, T> {
    buffer: Buffer<'w, T>,
    len: usize,
}

impl<'w, T: Send> Chunks<'w, T> {
    pub(crate) fn new(buffer: &'w mut [T], len: usize) -> Self {
        assert!(len > 0);
        Chunks {
            buffer: Buffer::new(buffer),
            len,
        }
    }
}

impl<'p, T: Send> Part<'p> for Chunks<'_, T> {
    type Out = (usize, &'p mut [T]);
}

// SAFETY: chunks do not overlap.
unsafe impl<T: Send> Parts for Chunks<'_, T> {
    fn count(&self) -> Option<usize> {
        Some(self.buffer.len.div_ceil(self.len))
    }

    unsafe fn part(&self, i: usize) -> PartOf<'_, Self> {
        let start = i * self.len;
        assert!(start < self.buffer.len);
        let end = self.buffer.len.min(start + self.len);
        // SAFETY: each chunk once (the caller's contract); chunks do not overlap.
        (start, unsafe { self.buffer.range(start..end) })
    }
}

/// Inline room of [`Ranges`].
const RANGES_INLINE: usize = 64;

/// A buffer and disjoint ranges of it, each given to an owner: part `i` yields owner `i`'s
/// ranges, in the order they were given.
pub(crate) struct Ranges<'w, T> {
    buffer: Buffer<'w, T>,
    owners: usize,
    ranges: SmallVec<[(usize, Range<usize>); RANGES_INLINE]>,
}

impl<'w, T: Send> Ranges<'w, T> {
    /// `ranges` as `(owner, range)`, owners below `owners`; panics if two ranges overlap or
    /// one leaves the buffer.
    pub(crate) fn new(
        buffer: &'w mut [T],
        owners: usize,
        ranges: impl IntoIterator<Item = (usize, Range<usize>)>,
    ) -> Self {
        let ranges: SmallVec<[(usize, Range<usize>); RANGES_INLINE]> = ranges.into_iter().collect();
        // Empty ranges overlap nothing (an owner may be given one, in its order).
        let mut sorted: SmallVec<[Range<usize>; RANGES_INLINE]> = ranges
            .iter()
            .map(|(_, r)| r.clone())
            .filter(|r| !r.is_empty())
            .collect();
        sorted.sort_unstable_by_key(|r| r.start);
        assert!(
            sorted.windows(2).all(|w| w[0].end <= w[1].start)
                && ranges
                    .iter()
                    .all(|(o, r)| *o < owners && r.start <= r.end && r.end <= buffer.len()),
            "disjoint ranges inside the buffer"
        );
        Ranges {
            buffer: Buffer::new(buffer),
            owners,
            ranges,
        }
    }
}

/// One owner's ranges of a [`Ranges`], one after another.
pub(crate) struct OwnRanges<'p, T> {
    buffer: &'p Buffer<'p, T>,
    owner: usize,
    rest: std::slice::Iter<'p, (usize, Range<usize>)>,
}

impl<'p, T: Send> Iterator for OwnRanges<'p, T> {
    type Item = &'p mut [T];

    fn next(&mut self) -> Option<&'p mut [T]> {
        let owner = self.owner;
        let (_, r) = self.rest.find(|(o, _)| *o == owner)?;
        // SAFETY: the ranges are disjoint (checked in `new`), this owner's part is handed out
        // once, and the iterator yields each of its ranges once.
        Some(unsafe { self.buffer.range(r.clone()) })
    }
}

impl<'p, T: Send> Part<'p> for Ranges<'_, T> {
    type Out = OwnRanges<'p, T>;
}

// SAFETY: owners' ranges are disjoint (checked in `new`).
unsafe impl<T: Send> Parts for Ranges<'_, T> {
    fn count(&self) -> Option<usize> {
        Some(self.owners)
    }

    unsafe fn part(&self, i: usize) -> PartOf<'_, Self> {
        assert!(i < self.owners);
        OwnRanges {
            buffer: &self.buffer,
            owner: i,
            rest: self.ranges.iter(),
        }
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
    let pieces = (
        RowPieces::new(a, rows, a_width),
        RowPieces::new(b, rows, b_width),
    );
    for_each(pieces, |_, ((first, x), (_, y))| f(first, x, y));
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

    /// Ranges: each owner gets its ranges, in the order given, inside and outside a team.
    #[test]
    fn ranges_give_each_owner_its_own_ranges_in_order() {
        let team = Team::new(2).unwrap();
        let run = || {
            let mut buf = vec![0usize; 20];
            let ranges = [(1, 10..14), (0, 0..3), (1, 3..5), (2, 5..5), (2, 16..20)];
            for_each(Ranges::new(&mut buf, 3, ranges), |owner, places| {
                for (k, place) in places.enumerate() {
                    place.fill(10 * owner + k + 1);
                }
            });
            buf
        };
        let want = [
            1, 1, 1, 12, 12, 0, 0, 0, 0, 0, 11, 11, 11, 11, 0, 0, 22, 22, 22, 22,
        ];
        assert_eq!(run(), want);
        assert_eq!(team.run(run), want);
    }

    #[test]
    #[should_panic(expected = "disjoint ranges inside the buffer")]
    fn overlapping_ranges_are_refused() {
        let mut buf = vec![0u8; 10];
        Ranges::new(&mut buf, 2, [(0, 0..4), (1, 3..6)]);
    }

    #[test]
    #[should_panic(expected = "disjoint ranges inside the buffer")]
    fn ranges_beyond_the_buffer_are_refused() {
        let mut buf = vec![0u8; 10];
        Ranges::new(&mut buf, 1, [(0, 8..11)]);
    }

    #[test]
    #[should_panic(expected = "parts zipped have as many pieces")]
    fn zipped_parts_of_different_counts_are_refused() {
        let (mut a, mut b) = (vec![0u8; 600], vec![0u8; 300]);
        for_each(
            (
                RowPieces::new(&mut a, 600, 1),
                RowPieces::new(&mut b, 300, 1),
            ),
            |_, _| {},
        );
    }

    /// A chain numbers its values' parts one after another; an absent part takes any count.
    #[test]
    fn chains_put_parts_one_after_another() {
        let (mut a, mut b) = (vec![0usize; 5], vec![0usize; 3]);
        let chain: Chain<Chunks<'_, usize>> = [Chunks::new(&mut a, 2), Chunks::new(&mut b, 2)]
            .into_iter()
            .collect();
        let absent: Option<Slots<'_, u8>> = None;
        for_each((chain, absent), |i, ((value, (start, chunk)), none)| {
            assert!(none.is_none());
            chunk.fill(100 * value + 10 * i + start);
        });
        assert_eq!(a, [0, 0, 12, 12, 24]);
        assert_eq!(b, [130, 130, 142]);
    }
}

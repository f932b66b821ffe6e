//! `Env::memory_bytes` against what building an environment really leaves allocated, counted
//! with a global allocator in this test binary (one test, so nothing else allocates meanwhile).

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static LIVE: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator, only counting calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        LIVE.fetch_add(layout.size(), Ordering::SeqCst);
        // SAFETY: the caller's layout (and pointer) as `GlobalAlloc` receives them.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        LIVE.fetch_sub(layout.size(), Ordering::SeqCst);
        // SAFETY: the caller's layout (and pointer) as `GlobalAlloc` receives them.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// The estimate is never below the bytes an environment keeps allocated and at most half as much
/// again (the allocator's bookkeeping), for every scenario and for large entity counts.
#[test]
fn memory_bytes_covers_what_an_environment_allocates() {
    let mut cases: Vec<(&str, Vec<(&str, &str)>)> = mpe::ScenarioKind::NAMES
        .iter()
        .map(|&name| (name, Vec::new()))
        .collect();
    cases.push(("simple_spread", vec![("N", "300")]));
    cases.push((
        "simple_world_comm",
        vec![("num_good", "20"), ("num_forests", "8")],
    ));
    for (name, args) in &cases {
        let kind: mpe::ScenarioKind = name.parse().unwrap();
        // The three mpe2-only scenarios have no openai flavour.
        let flavours: &[mpe::Flavour] = if kind.has_openai() {
            &[mpe::Flavour::Mpe2, mpe::Flavour::OpenAi]
        } else {
            &[mpe::Flavour::Mpe2]
        };
        for &flavour in flavours {
            let before = LIVE.load(Ordering::SeqCst);
            let env = Box::new(mpe::Env::from_args(name, flavour, args).unwrap());
            let live = LIVE.load(Ordering::SeqCst) - before;
            let estimate = env.memory_bytes();
            assert!(
                live <= estimate && estimate <= live + live / 2,
                "{name} {args:?} ({flavour:?}): {live} bytes allocated, estimate {estimate}"
            );
        }
    }
    let spread = |n: &str| {
        mpe::Env::from_args("simple_spread", mpe::Flavour::Mpe2, &[("N", n)])
            .unwrap()
            .memory_bytes()
    };
    // The pairs of colliding entities grow with the square of the count.
    assert!(spread("300") > 50 * spread("30"));
}

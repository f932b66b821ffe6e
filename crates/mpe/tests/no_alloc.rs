//! The flat step path allocates nothing: counted with a global allocator in this test binary,
//! on the test's own thread only (the test harness's other threads may allocate meanwhile, as
//! they did once on a loaded machine).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCS: AtomicUsize = AtomicUsize::new(0);

thread_local! {
    /// Whether this thread's allocations are counted (const-initialised: reading it allocates
    /// nothing).
    static COUNTED: Cell<bool> = const { Cell::new(false) };
}

// SAFETY: forwards to the system allocator, only counting calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if COUNTED.with(Cell::get) {
            ALLOCS.fetch_add(1, Ordering::SeqCst);
        }
        // SAFETY: the caller's layout (and pointer) as `GlobalAlloc` receives them.
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: the caller's layout (and pointer) as `GlobalAlloc` receives them.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn step_flat_step_discrete_and_reset_flat_allocate_nothing() {
    COUNTED.with(|c| c.set(true));
    // Full observability, and partial observability in both layouts where a scenario has it.
    let sensing: [&[(&str, &str)]; 3] = [
        &[],
        &[("num_agent_neighbors", "2"), ("radius", "1.0")],
        &[
            ("num_landmark_neighbors", "1"),
            ("radius", "0.8"),
            ("knn_mode", "masked"),
        ],
    ];
    let cases = mpe::ScenarioKind::ALL.into_iter().flat_map(|kind| {
        let options = if kind.has_sensing() {
            &sensing[..]
        } else {
            &sensing[..1]
        };
        options
            .iter()
            .flat_map(move |o| [(kind, *o, true), (kind, *o, false)])
    });
    for (kind, options, continuous) in cases {
        let name = kind.name();
        let flag = if continuous { "true" } else { "false" };
        let mut args = vec![("continuous_actions", flag)];
        args.extend_from_slice(options);
        let mut env = mpe::Env::from_args(name, mpe::Flavour::Mpe2, &args).unwrap();
        let mut obs = vec![0.0f32; env.total_obs_dim()];
        let mut rew = vec![0.0f64; env.num_agents()];
        let actions = vec![0.3f32; env.total_action_dim()];
        let indices = vec![1usize; env.num_agents()];
        let before = ALLOCS.load(Ordering::SeqCst);
        for _ in 0..4 {
            env.reset_flat(Some(1), &mut obs).unwrap();
            for _ in 0..25 {
                if continuous {
                    env.step_flat(&actions, &mut obs, &mut rew).unwrap();
                } else {
                    env.step_discrete(&indices, &mut obs, &mut rew).unwrap();
                }
            }
        }
        assert_eq!(
            ALLOCS.load(Ordering::SeqCst),
            before,
            "{name} {options:?} allocated in the step path"
        );
    }
}

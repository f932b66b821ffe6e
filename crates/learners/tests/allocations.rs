//! Allocation behaviour once a learner exists: acting allocates nothing; an update round
//! allocates nothing on a processor with AVX-512 (every product at these shapes goes to the
//! hand-written kernel) and otherwise only inside the `gemm` crate, which takes short-lived
//! packing buffers (it has no caller-provided workspace), so the count per round is the same
//! every round and small.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

use learners::{AgentSettings, Learner, Replay, Settings};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards to the system allocator, only counting calls.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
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

fn count(f: &mut dyn FnMut()) -> usize {
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    f();
    ALLOCATIONS.load(Ordering::Relaxed) - before
}

#[test]
fn acting_allocates_nothing_and_rounds_allocate_a_constant_amount_inside_gemm() {
    let (obs, act) = ([18, 18, 18], [5, 5, 5]);
    let agents = [
        AgentSettings::maddpg(),
        AgentSettings::maddpg_pc(3),
        AgentSettings::matd3(),
        AgentSettings::ddpg(),
    ];
    for agent in agents {
        let settings = Settings {
            batch: 256,
            buffer: 1000,
            episode_len: 1,
            agents: vec![agent],
            ..Settings::default()
        };
        let mut replay = Replay::new(1000, &obs, &act).unwrap();
        for t in 0..500 {
            let o = [t as f32 * 1e-3; 54];
            replay.push(&o, &[0.2; 15], &[-1.0; 3], &o, &[false; 3]);
        }
        let mut learner: Learner = Learner::new(&settings, &obs, &act).unwrap();
        let mut a = [0.0f32; 15];
        learner.update_round(&replay).unwrap();
        learner.act(replay.obs(0), &mut a);
        let acting = count(&mut || {
            learner.act(replay.obs(1), &mut a);
            learner.act_deterministic(replay.obs(2), &mut a);
        });
        assert_eq!(acting, 0, "{agent:?}: acting allocated");
        let rounds: Vec<usize> = (0..4)
            .map(|_| count(&mut || learner.update_round(&replay).unwrap()))
            .collect();
        // MATD3 alternates rounds with and without the actor step.
        assert_eq!(
            rounds[0], rounds[2],
            "{agent:?}: allocations vary by round: {rounds:?}"
        );
        assert_eq!(
            rounds[1], rounds[3],
            "{agent:?}: allocations vary by round: {rounds:?}"
        );
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx512f") {
            assert_eq!(rounds, [0; 4], "{agent:?}: rounds allocated");
        }
        // At most 4 per gemm product; an agent update has at most ~60 products at U = 3.
        assert!(
            rounds[0] <= 3 * 4 * 60,
            "{agent:?}: {} allocations in one round",
            rounds[0]
        );
    }
}

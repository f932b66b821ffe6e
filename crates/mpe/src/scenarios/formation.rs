//! `simple_formation` (mpe2 only): N agents should stand on a circle of radius 0.5 around a
//! landmark, evenly spaced.
//!
//! Agents: `agent_0 … agent_{N−1}`, size 0.05, colliding with each other, silent. One landmark
//! `landmark_0`, size 0.03, no collisions. Communication size 0.
//!
//! Actions: `Box(0, 1, (5,))` or `Discrete(5)` for every agent.
//!
//! Targets, recomputed after every step: with `p_l` the landmark and `θ_a ∈ [0, 2π)` the angle
//! of `p_a − p_l` (`atan2`, plus 2π when negative), `θ = min_a θ_a` anchors the circle and target
//! k is `p_l + 0.5 · (cos(θ + k·2π/N), sin(θ + k·2π/N))`. Agents are matched to targets by
//! scipy's `linear_sum_assignment` on the distances `‖p_a − target_k‖` (`matching.rs`).
//!
//! Reward: every agent gets minus the mean matched distance, each distance clipped to [0, 2].
//!
//! Termination: with `terminate_on_success=true`, the episode ends (every agent terminated, none
//! truncated) after the first step at which every matched distance is below 0.05, also on the
//! step that reaches `max_cycles` (mpe2 1.2's `simple_formation_v2`; v1 truncated then).
//!
//! Observation (6): `[self_vel (2), self_pos (2), landmark_rel_position (2)]`, the relative
//! position `p_landmark − p_self`.
//!
//! Reset draws: each agent `U(−1, 1)²`, then the landmark `U(−0.5, 0.5)²`.
//!
//! Constructor arguments:
//! - `N=4`: number of agents.
//! - `terminate_on_success=false`: end the episode when every agent is on its target.
//! - `benchmark_data=false`: only false (mpe2's per-agent benchmark data is not reproduced).
//! - `max_cycles=25`: episode length (truncation).
//! - `continuous_actions=false`: action vectors if true, discrete indices if false.

use std::f64::consts::PI;

use super::matching::Matching;
use super::{clear_dynamics, landmarks_named, place, set_color, Indicators, ObsWriter, Scenario};
use crate::rng::Rng;
use crate::world::{Entity, World};

/// Radius of the circle (`Scenario.TARGET_RADIUS`).
const TARGET_RADIUS: f64 = 0.5;

#[derive(Clone, Debug)]
pub(crate) struct Formation {
    n: usize,
    terminate_on_success: bool,
    /// The matching of the last step (mpe2 caches `_delta_dists` for `is_terminal`).
    matching: Matching,
}

/// `_find_angle`: the angle of a vector in [0, 2π).
fn find_angle(p: [f64; 2]) -> f64 {
    let angle = p[1].atan2(p[0]);
    if angle < 0.0 {
        angle + 2.0 * PI
    } else {
        angle
    }
}

/// The `n` targets on the circle around the landmark (world index `n`), anchored at the smallest
/// agent angle.
fn circle_targets(world: &World, n: usize) -> impl Iterator<Item = [f64; 2]> + '_ {
    let ideal_sep = (2.0 * PI) / n as f64;
    let lm = world.pos[n];
    let theta_min = (0..n)
        .map(|a| find_angle(world.rel(n, a)))
        .fold(f64::INFINITY, f64::min);
    (0..n).map(move |k| {
        let theta = theta_min + k as f64 * ideal_sep;
        [
            lm[0] + TARGET_RADIUS * theta.cos(),
            lm[1] + TARGET_RADIUS * theta.sin(),
        ]
    })
}

impl Formation {
    pub(crate) fn new(n: usize, terminate_on_success: bool) -> Self {
        Formation {
            n,
            terminate_on_success,
            matching: Matching::new(n),
        }
    }
}

impl Scenario for Formation {
    fn heap_bytes(&self) -> usize {
        self.matching.heap_bytes()
    }

    fn make_world(&self) -> World {
        let mut es: Vec<Entity> = (0..self.n)
            .map(|i| {
                let mut a = Entity::agent(format!("agent_{i}"));
                a.silent = true;
                a
            })
            .collect();
        es.extend(landmarks_named(1, 0.03, false, |i| format!("landmark_{i}")));
        World::new(es, self.n, 0)
    }

    fn reset(&mut self, world: &mut World, rng: &mut Rng) {
        for (i, e) in world.entities.iter_mut().enumerate() {
            let c = if i < self.n {
                [0.35, 0.35, 0.85]
            } else {
                [0.25, 0.25, 0.25]
            };
            set_color(&mut e.color, &c);
        }
        place(world, rng, 0..self.n, -1.0, 1.0);
        place(world, rng, self.n..self.n + 1, -0.5, 0.5);
        clear_dynamics(world);
    }

    fn obs_dim(&self, _world: &World, _i: usize) -> usize {
        6
    }

    fn observe(&self, world: &World, i: usize, out: &mut [f64]) {
        let mut w = ObsWriter::new(out);
        w.push2(world.vel[i]);
        w.push2(world.pos[i]);
        w.push2(world.rel(i, self.n));
    }

    fn post_step(&mut self, world: &mut World) {
        self.matching
            .solve_for(world, circle_targets(world, self.n));
    }

    fn rewards(&self, _world: &World, out: &mut [f64]) {
        out[..self.n].fill(self.matching.reward());
    }

    fn is_terminal(&self, _world: &World) -> bool {
        self.terminate_on_success && self.matching.all_within()
    }

    fn indicators(&self, world: &World) -> Indicators {
        let mut matching = Matching::new(self.n);
        matching.solve_for(world, circle_targets(world, self.n));
        matching.indicators(world)
    }
}

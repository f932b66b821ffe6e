//! `simple_line` (mpe2 only): N agents should stand evenly spaced on the segment between two
//! landmarks.
//!
//! Agents: `agent_0 … agent_{N−1}`, size 0.03, colliding with each other, silent. Landmarks
//! `landmark_0`, `landmark_1`, size 0.02, no collisions. Communication size 0.
//!
//! Actions: `Box(0, 1, (5,))` or `Discrete(5)` for every agent.
//!
//! Reset draws: each agent `U(−1, 1)²`; landmark 0 `U(−0.25, 0.25)²`; an angle
//! `θ = U(0, 2π)`. Landmark 1 is `p_0 + 1.25 · (cos θ, sin θ)`, with θ turned by 5° (`θ += 5·π/180`)
//! until both of its coordinates lie strictly inside (−1, 1). The targets are fixed for the
//! episode: target k is `p_0 + (k · 1.25/(N − 1)) · (cos θ, sin θ)` (all at `p_0` when N = 1).
//!
//! Reward: after every step the agents are matched to the targets by scipy's
//! `linear_sum_assignment` on the distances `‖p_a − target_k‖` (`matching.rs`); every agent gets
//! minus the mean matched distance, each distance clipped to [0, 2].
//!
//! Termination: with `terminate_on_success=true`, the episode ends (every agent terminated, none
//! truncated) after the first step at which every matched distance is below 0.05, also on the
//! step that reaches `max_cycles` (mpe2 1.2's `simple_line_v2`; v1 truncated then).
//!
//! Observation (8): `[self_vel (2), self_pos (2), landmark_rel_positions (4)]`, relative
//! positions `p_landmark − p_self`.
//!
//! Hidden state: the direction `(cos θ, sin θ)` ([`super::Goals::line_direction`]).
//!
//! Constructor arguments:
//! - `N=4`: number of agents.
//! - `terminate_on_success=false`: end the episode when every agent is on its target.
//! - `benchmark_data=false`: only false (mpe2's per-agent benchmark data is not reproduced).
//! - `max_cycles=25`: episode length (truncation).
//! - `continuous_actions=false`: action vectors if true, discrete indices if false.

use std::f64::consts::PI;

use super::matching::Matching;
use super::{
    clear_dynamics, landmarks_named, place, set_color, Goals, Indicators, ObsWriter, Scenario,
};
use crate::rng::Rng;
use crate::world::{Entity, World};

/// Distance between the landmarks, the length of the line (`Scenario.TOTAL_SEP`).
const TOTAL_SEP: f64 = 1.25;

#[derive(Clone, Debug)]
pub(crate) struct Line {
    n: usize,
    terminate_on_success: bool,
    /// `(cos θ, sin θ)`, drawn at reset.
    direction: [f64; 2],
    /// The matching of the last step (mpe2 caches `_delta_dists` for `is_terminal`).
    matching: Matching,
}

impl Line {
    pub(crate) fn new(n: usize, terminate_on_success: bool) -> Self {
        Line {
            n,
            terminate_on_success,
            direction: [1.0, 0.0],
            matching: Matching::new(n),
        }
    }
}

/// The `n` targets evenly spaced from landmark 0 (world index `n`) along `direction`
/// (`_expected_positions`).
fn line_targets(world: &World, n: usize, direction: [f64; 2]) -> impl Iterator<Item = [f64; 2]> {
    let ideal_sep = if n > 1 {
        TOTAL_SEP / (n - 1) as f64
    } else {
        0.0
    };
    let p0 = world.pos[n];
    (0..n).map(move |k| {
        let s = k as f64 * ideal_sep;
        [p0[0] + s * direction[0], p0[1] + s * direction[1]]
    })
}

impl Scenario for Line {
    fn heap_bytes(&self) -> usize {
        self.matching.heap_bytes()
    }

    fn make_world(&self) -> World {
        let mut es: Vec<Entity> = (0..self.n)
            .map(|i| {
                let mut a = Entity::agent(format!("agent_{i}"));
                a.size = 0.03;
                a.silent = true;
                a
            })
            .collect();
        es.extend(landmarks_named(2, 0.02, false, |i| format!("landmark_{i}")));
        World::new(es, self.n, 0)
    }

    fn reset(&mut self, world: &mut World, rng: &mut Rng) {
        let n = self.n;
        for (i, e) in world.entities.iter_mut().enumerate() {
            let c = if i < n {
                [0.35, 0.35, 0.85]
            } else {
                [0.25, 0.25, 0.25]
            };
            set_color(&mut e.color, &c);
        }
        place(world, rng, 0..n, -1.0, 1.0);
        place(world, rng, n..n + 1, -0.25, 0.25);
        // Landmark 1: TOTAL_SEP from landmark 0 in a random direction, turned 5° at a time until
        // it lies inside the arena (some direction always does: landmark 0 is near the centre).
        let p0 = world.pos[n];
        let mut theta = rng.uniform(0.0, 2.0 * PI);
        let at = |theta: f64| {
            let direction = [theta.cos(), theta.sin()];
            let loc = [
                p0[0] + TOTAL_SEP * direction[0],
                p0[1] + TOTAL_SEP * direction[1],
            ];
            (direction, loc)
        };
        let (mut direction, mut loc) = at(theta);
        while !(loc[0].abs() < 1.0 && loc[1].abs() < 1.0) {
            theta += 5.0 * (PI / 180.0);
            (direction, loc) = at(theta);
        }
        world.pos[n + 1] = loc;
        self.direction = direction;
        clear_dynamics(world);
    }

    fn obs_dim(&self, _world: &World, _i: usize) -> usize {
        8
    }

    fn observe(&self, world: &World, i: usize, out: &mut [f64]) {
        let mut w = ObsWriter::new(out);
        w.push2(world.vel[i]);
        w.push2(world.pos[i]);
        w.push2(world.rel(i, self.n));
        w.push2(world.rel(i, self.n + 1));
    }

    fn post_step(&mut self, world: &mut World) {
        let targets = line_targets(world, self.n, self.direction);
        self.matching.solve_for(world, targets);
    }

    fn rewards(&self, _world: &World, out: &mut [f64]) {
        out[..self.n].fill(self.matching.reward());
    }

    fn is_terminal(&self, _world: &World) -> bool {
        self.terminate_on_success && self.matching.all_within()
    }

    fn indicators(&self, world: &World) -> Indicators {
        let mut matching = Matching::new(self.n);
        matching.solve_for(world, line_targets(world, self.n, self.direction));
        matching.indicators(world)
    }

    fn goals(&self) -> Goals {
        Goals {
            line_direction: Some(self.direction),
            ..Default::default()
        }
    }

    fn set_goals(&mut self, _world: &mut World, goals: &Goals) -> Result<(), String> {
        match goals.line_direction {
            Some(d) if d.iter().all(|x| x.is_finite()) => {
                self.direction = d;
                Ok(())
            }
            other => Err(format!(
                "simple_line needs line_direction = [cos θ, sin θ] (finite), got {other:?}"
            )),
        }
    }
}

//! `simple_reference`: two agents, each knowing the other's target landmark, must tell each other.
//!
//! Agents: `agent_0`, `agent_1` (openai: `agent 0`, `agent 1`); size 0.05, no collisions,
//! movable, both speak. Landmarks `landmark 0 … landmark 2`: no collisions, colours
//! (0.75, 0.25, 0.25), (0.25, 0.75, 0.25), (0.25, 0.25, 0.75). At reset each agent k draws a goal
//! landmark `goal(k)` that its *partner* must reach. Communication size 10.
//!
//! Actions: `Box(0, 1, (15,))` = 5 movement + 10 communication entries, or `Discrete(50)` with
//! index = move + 5·word, for both agents.
//!
//! Reward, with `d_k = ‖p_partner(k) − p_goal(k)‖`:
//! - mpe2: `local_k = −d_k`, `g = (local_0 + local_1) / 2`; agent k gets
//!   `g·(1 − local_ratio) + local_k·local_ratio`.
//! - openai: both agents get `−d_0² − d_1²` (squared distances, summed over the two agents).
//!
//! Observation (21, both agents): `[self_vel (2), landmark_rel_positions (6), goal_colour (3),
//! partner_comm (10)]`, with `goal_colour` the colour of `goal(k)` (the partner's target) and
//! relative positions `p_landmark − p_self`.
//!
//! Constructor arguments:
//! - `local_ratio=0.5` (mpe2 only): weight of the local reward, in [0, 1].
//! - `max_cycles=25`: episode length (truncation); openai flavour: none unless given.
//! - `continuous_actions=false` (mpe2 only): action vectors if true, discrete indices if false;
//!   the openai flavour always takes action vectors.

use super::{landmarks, scatter, set_color, Goals, Indicators, ObsWriter, Scenario};
use crate::rng::Rng;
use crate::world::{Entity, World};
use crate::Flavour;

const LANDMARKS: usize = 3;
const COLORS: [[f64; 3]; LANDMARKS] = [[0.75, 0.25, 0.25], [0.25, 0.75, 0.25], [0.25, 0.25, 0.75]];

#[derive(Clone, Debug)]
pub(crate) struct Reference {
    flavour: Flavour,
    local_ratio: f64,
    goal_b: [usize; 2],
}

impl Reference {
    pub(crate) fn new(flavour: Flavour, local_ratio: f64) -> Self {
        Reference {
            flavour,
            local_ratio,
            goal_b: [0, 0],
        }
    }

    fn color(&self, world: &mut World) {
        for (l, c) in COLORS.iter().enumerate() {
            set_color(&mut world.entities[2 + l].color, c);
        }
        // Each agent is painted in the colour of the landmark the *other* agent must reach.
        for k in 0..2 {
            set_color(&mut world.entities[1 - k].color, &COLORS[self.goal_b[k]]);
        }
    }

    /// Distance of agent `k`'s partner to agent `k`'s goal landmark.
    fn dist(&self, world: &World, k: usize) -> f64 {
        let d = world.rel(2 + self.goal_b[k], 1 - k);
        match self.flavour {
            Flavour::Mpe2 => (d[0] * d[0] + d[1] * d[1]).sqrt(),
            Flavour::OpenAi => d[0] * d[0] + d[1] * d[1],
        }
    }
}

impl Scenario for Reference {
    fn make_world(&self) -> World {
        let mut es: Vec<Entity> = (0..2)
            .map(|i| {
                let mut a = Entity::agent(super::agent_name(self.flavour, "agent", i, i));
                a.collide = false;
                a
            })
            .collect();
        es.extend(landmarks("landmark", LANDMARKS, 0.05, false));
        World::new(es, 2, 10)
    }

    fn reset(&mut self, world: &mut World, rng: &mut Rng) {
        self.goal_b[0] = rng.integers(LANDMARKS as u32) as usize;
        self.goal_b[1] = rng.integers(LANDMARKS as u32) as usize;
        self.color(world);
        scatter(world, rng);
    }

    fn obs_dim(&self, _world: &World, _i: usize) -> usize {
        21
    }

    fn observe(&self, world: &World, i: usize, out: &mut [f64]) {
        let mut w = ObsWriter::new(out);
        w.push2(world.vel[i]);
        for l in 2..2 + LANDMARKS {
            w.push2(world.rel(i, l));
        }
        w.extend(&COLORS[self.goal_b[i]]);
        w.extend(world.comm_of(1 - i));
    }

    fn rewards(&self, world: &World, out: &mut [f64]) {
        let local = [-self.dist(world, 0), -self.dist(world, 1)];
        match self.flavour {
            Flavour::Mpe2 => {
                let g = (0.0 + local[0] + local[1]) / 2.0;
                for k in 0..2 {
                    out[k] = g * (1.0 - self.local_ratio) + local[k] * self.local_ratio;
                }
            }
            Flavour::OpenAi => out[..2].fill(0.0 + local[0] + local[1]),
        }
    }

    fn indicators(&self, world: &World) -> Indicators {
        let d = |k: usize| world.dist(1 - k, 2 + self.goal_b[k]);
        let (d0, d1) = (d(0), d(1));
        Indicators {
            occupied_landmarks: (d0 < 0.1) as u32 + (d1 < 0.1) as u32,
            min_dist: (d0 + d1) / 2.0,
            ..Default::default()
        }
    }

    fn goals(&self) -> Goals {
        Goals {
            goal_b: self.goal_b.to_vec(),
            ..Default::default()
        }
    }

    fn set_goals(&mut self, world: &mut World, goals: &Goals) -> Result<(), String> {
        match goals.goal_b.as_slice() {
            &[a, b] if a < LANDMARKS && b < LANDMARKS => {
                self.goal_b = [a, b];
                self.color(world);
                Ok(())
            }
            other => Err(format!(
                "simple_reference needs goal_b = [i, j] with i, j in 0..3, got {other:?}"
            )),
        }
    }
}

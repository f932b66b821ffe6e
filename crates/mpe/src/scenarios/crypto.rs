//! `simple_crypto`: covert communication. Alice tells Bob the goal colour using a shared key;
//! Eve listens without the key.
//!
//! Agents, in order: `eve_0` (adversary), `bob_0`, `alice_0` (openai: `agent 0`, `agent 1`,
//! `agent 2`); immovable, no collisions, all speak. Landmarks `landmark 0`, `landmark 1`,
//! coloured with the one-hot vectors `[1, 0, 0, 0]` and `[0, 1, 0, 0]`; at reset a goal landmark
//! and a key landmark are drawn (positions are drawn too, but nothing moves and no reward uses
//! them). Communication size 4.
//!
//! Actions: communication only, `Box(0, 1, (4,))` (the four raw values) or `Discrete(4)` (a
//! one-hot word), for every agent.
//!
//! Reward (both flavours), with `sq(c) = Σ_k (c_k − goal_colour_k)²`, counted only when `c` is
//! not all zeros (the agent spoke):
//! - eve: `−sq(c_eve)` if Eve spoke, else 0.
//! - alice and bob, the same value: `sq(c_eve)` (if Eve spoke) `− sq(c_bob)` (if Bob spoke).
//!
//! Observation (communication states after the step; `key` is the key landmark's colour):
//! - eve (4): `[alice_comm (4)]`.
//! - bob (8): `[key (4), alice_comm (4)]`.
//! - alice (8): `[goal_colour (4), key (4)]`.
//!
//! Constructor arguments:
//! - `max_cycles=25`: episode length (truncation); openai flavour: none unless given.
//! - `continuous_actions=false` (mpe2 only): action vectors if true, discrete indices if false;
//!   the openai flavour always takes action vectors.

use super::{
    landmarks, scatter, set_color, Benchmark, BenchmarkValue, Goals, Indicators, ObsWriter,
    Scenario,
};
use crate::rng::Rng;
use crate::world::{Entity, World};
use crate::Flavour;

const DIM_C: usize = 4;
const EVE: usize = 0;
const BOB: usize = 1;
const ALICE: usize = 2;

#[derive(Clone, Debug)]
pub(crate) struct Crypto {
    flavour: Flavour,
    goal: usize,
    key: usize,
}

impl Crypto {
    pub(crate) fn new(flavour: Flavour) -> Self {
        Crypto {
            flavour,
            goal: 0,
            key: 0,
        }
    }

    fn color(&self, world: &mut World) {
        for l in 0..2 {
            let mut c = [0.0; DIM_C];
            c[l] = 1.0;
            set_color(&mut world.entities[3 + l].color, &c);
        }
        set_color(&mut world.entities[EVE].color, &[0.75, 0.25, 0.25]);
        let mut goal = [0.0; DIM_C];
        goal.copy_from_slice(&world.entities[3 + self.goal].color);
        set_color(&mut world.entities[BOB].color, &goal);
        set_color(&mut world.entities[ALICE].color, &[0.25, 0.25, 0.25]);
    }

    fn goal_color(&self, world: &World) -> [f64; DIM_C] {
        let mut g = [0.0; DIM_C];
        g.copy_from_slice(&world.entities[3 + self.goal].color);
        g
    }
}

/// `Σ_k (c_k − goal_k)²`, or `None` when `c` is all zeros (the agent said nothing).
fn sq_if_active(c: &[f64], goal: &[f64; DIM_C]) -> Option<f64> {
    if c.iter().all(|&x| x == 0.0) {
        return None;
    }
    let mut s = 0.0;
    for k in 0..DIM_C {
        let d = c[k] - goal[k];
        s += d * d;
    }
    Some(s)
}

impl Scenario for Crypto {
    fn make_world(&self) -> World {
        let roles = [("eve", EVE), ("bob", BOB), ("alice", ALICE)];
        let mut es: Vec<Entity> = roles
            .iter()
            .map(|&(role, i)| {
                let mut a = Entity::agent(super::agent_name(self.flavour, role, 0, i));
                a.collide = false;
                a.movable = false;
                a.adversary = i == EVE;
                a
            })
            .collect();
        es.extend(landmarks("landmark", 2, 0.05, false));
        World::new(es, 3, DIM_C)
    }

    fn reset(&mut self, world: &mut World, rng: &mut Rng) {
        self.goal = rng.integers(2) as usize;
        self.key = rng.integers(2) as usize;
        self.color(world);
        scatter(world, rng);
    }

    fn obs_dim(&self, _world: &World, i: usize) -> usize {
        if i == EVE {
            4
        } else {
            8
        }
    }

    fn observe(&self, world: &World, i: usize, out: &mut [f64]) {
        let key = &world.entities[3 + self.key].color;
        let mut w = ObsWriter::new(out);
        match i {
            ALICE => {
                w.extend(&self.goal_color(world));
                w.extend(key);
            }
            BOB => {
                w.extend(key);
                w.extend(world.comm_of(ALICE));
            }
            _ => w.extend(world.comm_of(ALICE)),
        }
    }

    fn rewards(&self, world: &World, out: &mut [f64]) {
        let goal = self.goal_color(world);
        let eve = sq_if_active(world.comm_of(EVE), &goal);
        out[EVE] = match eve {
            Some(s) => 0.0 - s,
            None => 0.0,
        };
        let mut good_rew = 0.0;
        if let Some(s) = sq_if_active(world.comm_of(BOB), &goal) {
            good_rew -= s;
        }
        let mut adv_rew = 0.0;
        if let Some(s) = eve {
            adv_rew += s;
        }
        out[BOB] = adv_rew + good_rew;
        out[ALICE] = adv_rew + good_rew;
    }

    /// The agent's communication state and the goal colour.
    fn benchmark_data(&self, world: &World, i: usize) -> Benchmark {
        Benchmark::Tuple(vec![
            BenchmarkValue::Array(world.comm_of(i).to_vec()),
            BenchmarkValue::Array(self.goal_color(world).to_vec()),
        ])
    }

    fn indicators(&self, _world: &World) -> Indicators {
        Indicators::default()
    }

    fn goals(&self) -> Goals {
        Goals {
            goal_landmark: Some(self.goal),
            key_landmark: Some(self.key),
            ..Default::default()
        }
    }

    fn set_goals(&mut self, world: &mut World, goals: &Goals) -> Result<(), String> {
        match (goals.goal_landmark, goals.key_landmark) {
            (Some(g), Some(k)) if g < 2 && k < 2 => {
                self.goal = g;
                self.key = k;
                self.color(world);
                Ok(())
            }
            other => Err(format!(
                "simple_crypto needs goal_landmark and key_landmark in 0..2, got {other:?}"
            )),
        }
    }
}

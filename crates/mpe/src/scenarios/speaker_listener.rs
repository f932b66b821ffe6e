//! `simple_speaker_listener`: an immovable speaker tells a silent listener which landmark to reach.
//!
//! Agents, in order: `speaker_0` (immovable, speaks) and `listener_0` (movable, silent); openai:
//! `agent 0`, `agent 1`. Both size 0.075, no collisions. Landmarks `landmark 0 … landmark 2`:
//! size 0.04, no collisions, colours (0.65, 0.15, 0.15), (0.15, 0.65, 0.15), (0.15, 0.15, 0.65);
//! the goal landmark is drawn at reset. Communication size 3.
//!
//! Actions: speaker `Box(0, 1, (3,))` (raw communication) or `Discrete(3)` (a one-hot word);
//! listener `Box(0, 1, (5,))` or `Discrete(5)`.
//!
//! Reward, the same value for both agents: mpe2 `−‖p_listener − p_goal‖²`; openai
//! `2·(−‖p_listener − p_goal‖²)` (the sum over the two agents).
//!
//! Observation:
//! - speaker (3): `[goal_colour (3)]`.
//! - listener (11): `[self_vel (2), landmark_rel_positions (6), speaker_comm (3)]`, relative
//!   positions `p_landmark − p_listener`.
//!
//! Constructor arguments:
//! - `max_cycles=25`: episode length (truncation); openai flavour: none unless given.
//! - `continuous_actions=false` (mpe2 only): action vectors if true, discrete indices if false;
//!   the openai flavour always takes action vectors.

use super::{
    landmarks, scatter, set_color, sq_dist, Benchmark, BenchmarkValue, Goals, Indicators,
    ObsWriter, Scenario,
};
use crate::rng::Rng;
use crate::world::{Entity, World};
use crate::Flavour;

const LANDMARKS: usize = 3;
const SPEAKER: usize = 0;
const LISTENER: usize = 1;

#[derive(Clone, Debug)]
pub(crate) struct SpeakerListener {
    flavour: Flavour,
    goal: usize,
}

impl SpeakerListener {
    pub(crate) fn new(flavour: Flavour) -> Self {
        SpeakerListener { flavour, goal: 0 }
    }

    fn color(&self, world: &mut World) {
        set_color(&mut world.entities[SPEAKER].color, &[0.25, 0.25, 0.25]);
        let colors = [[0.65, 0.15, 0.15], [0.15, 0.65, 0.15], [0.15, 0.15, 0.65]];
        for (l, c) in colors.iter().enumerate() {
            set_color(&mut world.entities[2 + l].color, c);
        }
        let g = &colors[self.goal];
        set_color(&mut world.entities[LISTENER].color, &g.map(|x| x + 0.45));
    }
}

impl Scenario for SpeakerListener {
    fn make_world(&self) -> World {
        let mut speaker = Entity::agent(super::agent_name(self.flavour, "speaker", 0, 0));
        speaker.movable = false;
        let mut listener = Entity::agent(super::agent_name(self.flavour, "listener", 0, 1));
        listener.silent = true;
        let mut es = vec![speaker, listener];
        for a in es.iter_mut() {
            a.size = 0.075;
            a.collide = false;
        }
        es.extend(landmarks("landmark", LANDMARKS, 0.04, false));
        World::new(es, 2, 3)
    }

    fn reset(&mut self, world: &mut World, rng: &mut Rng) {
        self.goal = rng.integers(LANDMARKS as u32) as usize;
        self.color(world);
        scatter(world, rng);
    }

    fn obs_dim(&self, _world: &World, i: usize) -> usize {
        if i == SPEAKER {
            3
        } else {
            11
        }
    }

    fn observe(&self, world: &World, i: usize, out: &mut [f64]) {
        let mut w = ObsWriter::new(out);
        if i == SPEAKER {
            w.extend(&world.entities[2 + self.goal].color);
        } else {
            w.push2(world.vel[i]);
            for l in 2..2 + LANDMARKS {
                w.push2(world.rel(i, l));
            }
            w.extend(world.comm_of(SPEAKER));
        }
    }

    fn rewards(&self, world: &World, out: &mut [f64]) {
        let d = world.rel(2 + self.goal, LISTENER);
        let r = -(d[0] * d[0] + d[1] * d[1]);
        let r = match self.flavour {
            Flavour::Mpe2 => r,
            Flavour::OpenAi => 0.0 + r + r,
        };
        out[..2].fill(r);
    }

    /// mpe2's reward: minus the listener's squared distance to the goal, for both agents.
    fn benchmark_data(&self, world: &World, _i: usize) -> Benchmark {
        Benchmark::Value(BenchmarkValue::Float(-sq_dist(
            world,
            LISTENER,
            2 + self.goal,
        )))
    }

    fn indicators(&self, world: &World) -> Indicators {
        let d = world.dist(LISTENER, 2 + self.goal);
        Indicators {
            occupied_landmarks: (d < 0.1) as u32,
            min_dist: d,
            ..Default::default()
        }
    }

    fn goals(&self) -> Goals {
        Goals::landmark(self.goal)
    }

    fn set_goals(&mut self, world: &mut World, goals: &Goals) -> Result<(), String> {
        self.goal = super::goal_landmark(goals, LANDMARKS, "simple_speaker_listener")?;
        self.color(world);
        Ok(())
    }
}

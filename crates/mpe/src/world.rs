//! Entities, world state and one physics step (docs/environment.md, sections 1 and 3), for both
//! flavours.

use crate::Flavour;

/// Time step of one world step.
pub const DT: f64 = 0.1;
/// Velocity damping per step (`v *= 1 − DAMPING`).
pub const DAMPING: f64 = 0.25;
/// Contact force constant.
pub const CONTACT_FORCE: f64 = 100.0;
/// Contact softness margin.
pub const CONTACT_MARGIN: f64 = 0.001;

/// Static properties of one entity (an agent or a landmark).
#[derive(Clone, Debug, PartialEq)]
pub struct Entity {
    /// Display name (`agent_0`, `landmark 1`, …).
    pub name: String,
    /// True for agents, false for landmarks.
    pub is_agent: bool,
    /// Radius.
    pub size: f64,
    /// Mass (1.0 in every scenario).
    pub mass: f64,
    /// Whether the physics step moves it.
    pub movable: bool,
    /// Whether it takes part in contact forces.
    pub collide: bool,
    /// Action sensitivity; `None` means 5.0.
    pub accel: Option<f64>,
    /// Speed cap, if any.
    pub max_speed: Option<f64>,
    /// Agents only: whether it speaks (silent agents have zero comm state).
    pub silent: bool,
    /// Agents only: whether it plays on the adversary team (predators, the deceived adversary,
    /// the pusher, the eavesdropper); the others are the good team.
    pub adversary: bool,
    /// Colour components in [0, 1] (RGB; simple_crypto uses one-hot vectors of length 4).
    pub color: Vec<f64>,
}

impl Entity {
    /// An agent with the default attributes (size 0.05, collide, movable, silent = false).
    pub fn agent(name: String) -> Self {
        Entity {
            name,
            is_agent: true,
            size: 0.05,
            mass: 1.0,
            movable: true,
            collide: true,
            accel: None,
            max_speed: None,
            silent: false,
            adversary: false,
            color: vec![0.25, 0.25, 0.25],
        }
    }

    /// A landmark with the default attributes (size 0.05, collide, immovable).
    pub fn landmark(name: String) -> Self {
        Entity {
            name,
            is_agent: false,
            size: 0.05,
            mass: 1.0,
            movable: false,
            collide: true,
            accel: None,
            max_speed: None,
            silent: true,
            adversary: false,
            color: vec![0.25, 0.25, 0.25],
        }
    }

    /// The factor that scales a movement action into a force.
    #[inline]
    pub fn sensitivity(&self) -> f64 {
        self.accel.unwrap_or(5.0)
    }
}

/// Bytes a heap block of `n` bytes costs: the bytes and the allocator's bookkeeping (none for an
/// empty buffer, which allocates nothing).
pub(crate) fn heap_block(n: usize) -> usize {
    const ALLOCATOR_OVERHEAD: usize = 16;
    if n == 0 {
        0
    } else {
        n + ALLOCATOR_OVERHEAD
    }
}

/// Heap bytes of a vector's buffer (its capacity, not its length).
pub(crate) fn heap_of<T>(v: &Vec<T>) -> usize {
    heap_block(v.capacity() * std::mem::size_of::<T>())
}

impl Entity {
    /// Heap bytes the entity owns (its name and colour).
    fn heap_bytes(&self) -> usize {
        heap_block(self.name.capacity()) + heap_of(&self.color)
    }
}

/// Distance `sqrt(dx·dx + dy·dy)`, evaluated exactly as numpy does (no FMA, no hypot).
#[inline(always)]
pub fn norm(dx: f64, dy: f64) -> f64 {
    (dx * dx + dy * dy).sqrt()
}

/// numpy's `logaddexp(0, z)`.
#[inline(always)]
fn softplus(z: f64) -> f64 {
    if z == 0.0 {
        std::f64::consts::LN_2
    } else if z < 0.0 {
        z.exp().ln_1p()
    } else {
        z + (-z).exp().ln_1p()
    }
}

/// The world: entities (agents first, then landmarks) and their dynamic state.
#[derive(Clone, Debug)]
pub struct World {
    /// All entities in world order: agents, then landmarks.
    pub entities: Vec<Entity>,
    /// Number of agents (the first `n_agents` entities).
    pub n_agents: usize,
    /// Communication dimension.
    pub dim_c: usize,
    /// Positions, one per entity.
    pub pos: Vec<[f64; 2]>,
    /// Velocities, one per entity.
    pub vel: Vec<[f64; 2]>,
    /// Communication state, `n_agents × dim_c`, row-major.
    pub comm: Vec<f64>,
    /// Movement actions decoded for the next step (already scaled by sensitivity), one per agent.
    pub action_u: Vec<[f64; 2]>,
    /// Comm actions for the next step, `n_agents × dim_c`.
    pub action_c: Vec<f64>,
    force: Vec<[f64; 2]>,
    pairs: Vec<(usize, usize)>,
}

impl World {
    /// Builds a world from its entities; the first `n_agents` must be the agents.
    pub fn new(entities: Vec<Entity>, n_agents: usize, dim_c: usize) -> Self {
        let n = entities.len();
        let mut pairs = Vec::new();
        for a in 0..n {
            for b in a + 1..n {
                // A pair where neither side can move never changes anything.
                if entities[a].collide
                    && entities[b].collide
                    && (entities[a].movable || entities[b].movable)
                {
                    pairs.push((a, b));
                }
            }
        }
        World {
            entities,
            n_agents,
            dim_c,
            pos: vec![[0.0; 2]; n],
            vel: vec![[0.0; 2]; n],
            comm: vec![0.0; n_agents * dim_c],
            action_u: vec![[0.0; 2]; n_agents],
            action_c: vec![0.0; n_agents * dim_c],
            force: vec![[0.0; 2]; n],
            pairs,
        }
    }

    /// Heap bytes the world owns: every buffer by capacity, the entities' names and colours.
    pub(crate) fn heap_bytes(&self) -> usize {
        heap_of(&self.entities)
            + self.entities.iter().map(Entity::heap_bytes).sum::<usize>()
            + heap_of(&self.pos)
            + heap_of(&self.vel)
            + heap_of(&self.comm)
            + heap_of(&self.action_u)
            + heap_of(&self.action_c)
            + heap_of(&self.force)
            + heap_of(&self.pairs)
    }

    /// Number of landmarks.
    pub fn n_landmarks(&self) -> usize {
        self.entities.len() - self.n_agents
    }

    /// Agent `i`'s communication state.
    #[inline]
    pub fn comm_of(&self, i: usize) -> &[f64] {
        &self.comm[i * self.dim_c..(i + 1) * self.dim_c]
    }

    /// Whether entities `a` and `b` overlap: `‖p_a − p_b‖ < size_a + size_b`.
    #[inline]
    pub fn overlaps(&self, a: usize, b: usize) -> bool {
        self.dist(a, b) < self.entities[a].size + self.entities[b].size
    }

    /// `‖p_a − p_b‖`.
    #[inline]
    pub fn dist(&self, a: usize, b: usize) -> f64 {
        let (pa, pb) = (self.pos[a], self.pos[b]);
        norm(pa[0] - pb[0], pa[1] - pb[1])
    }

    /// `p_b − p_a` (the relative position of `b` seen from `a`).
    #[inline]
    pub fn rel(&self, a: usize, b: usize) -> [f64; 2] {
        let (pa, pb) = (self.pos[a], self.pos[b]);
        [pb[0] - pa[0], pb[1] - pa[1]]
    }

    /// One physics step with the decoded actions in `action_u` / `action_c`.
    pub fn step(&mut self, flavour: Flavour) {
        // 1. Action forces; immovable entities receive no force at all.
        for i in 0..self.entities.len() {
            self.force[i] = if i < self.n_agents && self.entities[i].movable {
                let u = self.action_u[i];
                [u[0] + 0.0, u[1] + 0.0]
            } else {
                [0.0, 0.0]
            };
        }
        // 2. Contact forces, pair order a < b, for every pair that can collide.
        for &(a, b) in &self.pairs {
            let (pa, pb) = (self.pos[a], self.pos[b]);
            let d = [pa[0] - pb[0], pa[1] - pb[1]];
            let dist = norm(d[0], d[1]);
            let dist_min = self.entities[a].size + self.entities[b].size;
            let z = -(dist - dist_min) / CONTACT_MARGIN;
            let pen = softplus(z) * CONTACT_MARGIN;
            let f = [
                CONTACT_FORCE * d[0] / dist * pen,
                CONTACT_FORCE * d[1] / dist * pen,
            ];
            if self.entities[a].movable {
                let fa = &mut self.force[a];
                *fa = [f[0] + fa[0], f[1] + fa[1]];
            }
            if self.entities[b].movable {
                let fb = &mut self.force[b];
                *fb = [-f[0] + fb[0], -f[1] + fb[1]];
            }
        }
        // 3. Integration.
        for i in 0..self.entities.len() {
            let e = &self.entities[i];
            if !e.movable {
                continue;
            }
            let f = self.force[i];
            let mut p = self.pos[i];
            let mut v = self.vel[i];
            if flavour == Flavour::Mpe2 {
                p = [p[0] + v[0] * DT, p[1] + v[1] * DT];
            }
            v = [v[0] * (1.0 - DAMPING), v[1] * (1.0 - DAMPING)];
            v = [v[0] + f[0] / e.mass * DT, v[1] + f[1] / e.mass * DT];
            if let Some(max_speed) = e.max_speed {
                let s = norm(v[0], v[1]);
                if s > max_speed {
                    v = [v[0] / s * max_speed, v[1] / s * max_speed];
                }
            }
            if flavour == Flavour::OpenAi {
                p = [p[0] + v[0] * DT, p[1] + v[1] * DT];
            }
            self.pos[i] = p;
            self.vel[i] = v;
        }
        // 4. Comm state.
        for i in 0..self.n_agents {
            let row = i * self.dim_c..(i + 1) * self.dim_c;
            if self.entities[i].silent {
                self.comm[row].fill(0.0);
            } else {
                self.comm[row.clone()].copy_from_slice(&self.action_c[row]);
            }
        }
    }
}

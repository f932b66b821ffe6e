//! mpe2 1.2's partial observability (`mpe2/_mpe_utils/partial_observability.py`): which of a
//! group of entities an agent sees, and in which observation slots.
//!
//! An entity is *visible* to agent `i` when it is a candidate (all of the group, or those a
//! scenario allows: collect_treasure's alive treasures, simple_world_comm's agents not hidden by a
//! forest), within `radius` of `i` (`‖p_e − p_i‖ ≤ radius`) if a radius is set, and among the
//! `k` nearest such entities if a cap `k` is set. Two layouts place them:
//!
//! - **compact**: the visible entities nearest-first (in group order when neither a cap nor a
//!   radius is set), then empty slots up to `k` slots (the group's size without a cap);
//! - **masked**: one slot per entity of the group, in group order, empty where not visible.
//!
//! Empty slots read as zeros. With no cap and no radius both layouts see every candidate, which is
//! the full observation of mpe2 1.1 and of the original code.

use crate::world::World;

/// Slot layout of a partial observation (mpe2's `knn_mode`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Layout {
    /// Visible entities nearest-first, then empty slots (mpe2's default, `"compact"`).
    #[default]
    Compact,
    /// Every entity in its own slot, empty where not visible (`"masked"`).
    Masked,
}

impl Layout {
    /// mpe2's name: `compact` or `masked`.
    pub fn name(self) -> &'static str {
        match self {
            Layout::Compact => "compact",
            Layout::Masked => "masked",
        }
    }
}

/// mpe2 1.2's partial-observability arguments: `num_agent_neighbors`, `num_landmark_neighbors`,
/// `radius` and `knn_mode`. The default observes everything.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Sensing {
    /// At most this many other agents are seen (`num_agent_neighbors`; `None`: no cap).
    pub agent_neighbors: Option<usize>,
    /// At most this many landmarks are seen (`num_landmark_neighbors`; `None`: no cap).
    pub landmark_neighbors: Option<usize>,
    /// Only entities within this distance are seen (`radius`; `None`: any distance).
    pub radius: Option<f64>,
    /// How visible entities fill the observation (`knn_mode`).
    pub layout: Layout,
}

/// One observation slot: the entity whose slot it is (masked layout only) and the entity seen in
/// it, if any. In the compact layout `owner` is the entity seen.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct Slot {
    pub(crate) owner: Option<usize>,
    pub(crate) seen: Option<usize>,
}

impl Slot {
    /// The relative position of the entity seen from `i`, zeros for an empty slot.
    pub(crate) fn rel(self, world: &World, i: usize) -> [f64; 2] {
        self.seen.map_or([0.0; 2], |j| world.rel(i, j))
    }
}

/// One group of entities an agent observes: the group (in world order), the cap on how many it
/// sees, and the sensing radius and layout.
#[derive(Clone, Copy)]
pub(crate) struct Group<I> {
    pub(crate) entities: I,
    pub(crate) cap: Option<usize>,
    pub(crate) radius: Option<f64>,
    pub(crate) layout: Layout,
}

impl Sensing {
    /// Other agents as a group: capped by `num_agent_neighbors`.
    pub(crate) fn agents<I>(&self, entities: I) -> Group<I> {
        Group {
            entities,
            cap: self.agent_neighbors,
            radius: self.radius,
            layout: self.layout,
        }
    }

    /// Landmarks as a group: capped by `num_landmark_neighbors`.
    pub(crate) fn landmarks<I>(&self, entities: I) -> Group<I> {
        Group {
            entities,
            cap: self.landmark_neighbors,
            radius: self.radius,
            layout: self.layout,
        }
    }
}

impl<I: Iterator<Item = usize> + Clone> Group<I> {
    /// The group with another layout (simple_world_comm observes agents masked at full
    /// observability).
    pub(crate) fn with_layout(mut self, layout: Layout) -> Self {
        self.layout = layout;
        self
    }

    /// The group with another cap (collect_treasure's compact layout caps at the group's size).
    pub(crate) fn with_cap(mut self, cap: Option<usize>) -> Self {
        self.cap = cap;
        self
    }

    /// Whether entities are chosen by distance at all (a cap or a radius is set).
    fn ranked(&self) -> bool {
        self.cap.is_some() || self.radius.is_some()
    }

    /// Number of slots the group takes in an observation.
    pub(crate) fn slot_count(&self) -> usize {
        match (self.layout, self.cap) {
            (Layout::Compact, Some(k)) => k,
            _ => self.entities.clone().count(),
        }
    }

    /// Calls `f` once per slot, in slot order, with the entities `candidate` admits as the
    /// candidates (mpe2's `observed_entity_slots(agent, entities, cap, radius, knn_mode,
    /// candidates=…)`). Allocates nothing: ranks are found by scanning the group.
    #[inline(always)]
    pub(crate) fn for_each_slot(
        &self,
        world: &World,
        i: usize,
        candidate: impl Fn(usize) -> bool,
        mut f: impl FnMut(Slot),
    ) {
        if self.ranked() {
            return self.for_each_ranked_slot(world, i, candidate, f);
        }
        // Every candidate is seen, in group order (full observability: the hot path).
        let mut empty = 0;
        for j in self.entities.clone() {
            let seen = candidate(j).then_some(j);
            match (self.layout, seen) {
                (Layout::Masked, _) => f(Slot {
                    owner: Some(j),
                    seen,
                }),
                (Layout::Compact, Some(_)) => f(Slot { owner: seen, seen }),
                (Layout::Compact, None) => empty += 1,
            }
        }
        for _ in 0..empty {
            f(Slot {
                owner: None,
                seen: None,
            });
        }
    }

    /// [`Self::for_each_slot`] with a cap or a radius: entities chosen by distance.
    fn for_each_ranked_slot(
        &self,
        world: &World,
        i: usize,
        candidate: impl Fn(usize) -> bool,
        mut f: impl FnMut(Slot),
    ) {
        let in_range = |j: usize| candidate(j) && self.radius.is_none_or(|r| world.dist(j, i) <= r);
        let cap = self.cap.unwrap_or(usize::MAX);
        match self.layout {
            Layout::Masked => {
                for (k, j) in self.entities.clone().enumerate() {
                    let seen = in_range(j) && self.rank(world, i, &in_range, k, j) < cap;
                    f(Slot {
                        owner: Some(j),
                        seen: seen.then_some(j),
                    });
                }
            }
            Layout::Compact => {
                let mut shown = 0;
                nearest_first(world, i, self.entities.clone(), in_range, cap, |j| {
                    f(Slot {
                        owner: Some(j),
                        seen: Some(j),
                    });
                    shown += 1;
                });
                for _ in shown..self.slot_count() {
                    f(Slot {
                        owner: None,
                        seen: None,
                    });
                }
            }
        }
    }

    /// Calls `f` with the entity seen in each slot of the entities `keep` admits (mpe2's
    /// `padded_velocities(…, predicate=keep)`): in the compact layout of a cap or radius, every
    /// slot, empty where its entity is not kept; otherwise only the slots of kept entities.
    #[inline(always)]
    pub(crate) fn for_each_kept_slot(
        &self,
        world: &World,
        i: usize,
        candidate: impl Fn(usize) -> bool,
        keep: impl Fn(usize) -> bool,
        mut f: impl FnMut(Option<usize>),
    ) {
        if !self.ranked() {
            // Full observability: the kept candidates (and, masked, the other kept entities' empty
            // slots), without asking `candidate` about entities not kept.
            for j in self.entities.clone().filter(|&j| keep(j)) {
                match (self.layout, candidate(j)) {
                    (_, true) => f(Some(j)),
                    (Layout::Masked, false) => f(None),
                    (Layout::Compact, false) => {}
                }
            }
            return;
        }
        let per_entity = self.per_entity_keep();
        self.for_each_slot(world, i, candidate, |s| {
            if !per_entity {
                f(s.seen.filter(|&j| keep(j)));
            } else if s.owner.is_some_and(&keep) {
                f(s.seen);
            }
        });
    }

    /// Number of slots [`Self::for_each_kept_slot`] fills.
    pub(crate) fn kept_slot_count(&self, keep: impl Fn(usize) -> bool) -> usize {
        if self.per_entity_keep() {
            self.entities.clone().filter(|&j| keep(j)).count()
        } else {
            self.slot_count()
        }
    }

    /// Whether kept slots follow the entities (masked, or nothing ranked) rather than the slots.
    fn per_entity_keep(&self) -> bool {
        self.layout == Layout::Masked || !self.ranked()
    }

    /// How many admitted entities come before entity `j` (the `k`-th of the group) in nearest-first
    /// order, equal distances in group order.
    fn rank(
        &self,
        world: &World,
        i: usize,
        admitted: &impl Fn(usize) -> bool,
        k: usize,
        j: usize,
    ) -> usize {
        let d = world.dist(j, i);
        self.entities
            .clone()
            .enumerate()
            .filter(|&(kk, jj)| {
                admitted(jj) && {
                    let dd = world.dist(jj, i);
                    dd < d || (dd == d && kk < k)
                }
            })
            .count()
    }
}

/// The agents `0..n` other than `i`, in world order: the group of "other agents".
pub(crate) fn others(n: usize, i: usize) -> impl Iterator<Item = usize> + Clone {
    (0..n).filter(move |&j| j != i)
}

/// Calls `f` with the first `limit` admitted entities of `entities` in order of distance from
/// entity `from`, nearest first, equal distances in the order given (what a stable `argsort` of
/// the distances gives). Allocates nothing: each pass finds the nearest entity after the last one
/// visited.
fn nearest_first(
    world: &World,
    from: usize,
    entities: impl Iterator<Item = usize> + Clone,
    admitted: impl Fn(usize) -> bool,
    limit: usize,
    mut f: impl FnMut(usize),
) {
    let mut last: Option<(f64, usize)> = None;
    for _ in 0..limit {
        let mut best: Option<(f64, usize, usize)> = None;
        for (k, j) in entities.clone().enumerate().filter(|&(_, j)| admitted(j)) {
            let d = world.dist(j, from);
            let after_last = last.is_none_or(|(ld, lk)| d > ld || (d == ld && k > lk));
            if after_last && best.is_none_or(|(bd, _, _)| d < bd) {
                best = Some((d, k, j));
            }
        }
        let Some((d, k, j)) = best else { break };
        f(j);
        last = Some((d, k));
    }
}

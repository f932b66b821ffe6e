//! What `simple_formation` and `simple_line` share: every step the agents are matched one to one
//! to target positions by scipy's `linear_sum_assignment` on the agent–target distances, and
//! every agent receives minus the mean matched distance, each distance clipped to [0, 2].
//!
//! In mpe2 both scenarios pass `local_ratio=0` to `SimpleEnv`, so an agent's reward is
//! `global · (1 − 0) + local · 0` with `local = 0`: the global reward with a `−0.0` turned into
//! `+0.0`.

use super::{agent_collisions, Indicators};
use crate::world::{norm, World};

/// An agent counts as on its target when its matched distance is below this
/// (`Scenario.DIST_THRESHOLD`, also the `terminate_on_success` test).
pub(crate) const DIST_THRESHOLD: f64 = 0.05;

/// `SimpleEnv`'s `local_ratio` in both scenarios.
const LOCAL_RATIO: f64 = 0.0;

/// scipy's `linear_sum_assignment` (`scipy/optimize/rectangular_lsap`: the shortest augmenting
/// path algorithm of Crouse, "On implementing 2D rectangular assignment algorithms", IEEE TAES
/// 52(4), 2016) for a square cost matrix, with the same floating-point operations and the same
/// tie-breaking, so that it picks the same assignment as scipy whenever several are optimal.
/// The buffers are kept between calls: solving an `n × n` problem allocates nothing after
/// [`Assignment::new`]`(n)`.
#[derive(Clone, Debug, Default)]
pub(crate) struct Assignment {
    cost: Vec<f64>,
    u: Vec<f64>,
    v: Vec<f64>,
    shortest_path_costs: Vec<f64>,
    path: Vec<usize>,
    col4row: Vec<Option<usize>>,
    row4col: Vec<Option<usize>>,
    sr: Vec<bool>,
    sc: Vec<bool>,
    remaining: Vec<usize>,
}

impl Assignment {
    /// Heap bytes of the buffers.
    pub(crate) fn heap_bytes(&self) -> usize {
        use crate::world::heap_of;
        heap_of(&self.cost)
            + heap_of(&self.u)
            + heap_of(&self.v)
            + heap_of(&self.shortest_path_costs)
            + heap_of(&self.path)
            + heap_of(&self.col4row)
            + heap_of(&self.row4col)
            + heap_of(&self.sr)
            + heap_of(&self.sc)
            + heap_of(&self.remaining)
    }

    /// A solver with room for `n × n` problems.
    pub(crate) fn new(n: usize) -> Self {
        Assignment {
            cost: Vec::with_capacity(n * n),
            u: Vec::with_capacity(n),
            v: Vec::with_capacity(n),
            shortest_path_costs: Vec::with_capacity(n),
            path: Vec::with_capacity(n),
            col4row: Vec::with_capacity(n),
            row4col: Vec::with_capacity(n),
            sr: Vec::with_capacity(n),
            sc: Vec::with_capacity(n),
            remaining: Vec::with_capacity(n),
        }
    }

    /// Solves the `n × n` problem `input` (row-major, finite entries) and returns the column
    /// assigned to each row.
    pub(crate) fn solve(&mut self, input: &[f64], n: usize) -> &[Option<usize>] {
        debug_assert_eq!(input.len(), n * n);
        // A non-negative cost matrix: subtract the smallest entry.
        let min = input.iter().copied().fold(f64::INFINITY, f64::min);
        self.cost.clear();
        self.cost.extend(input.iter().map(|&c| c - min));
        for buf in [&mut self.u, &mut self.v, &mut self.shortest_path_costs] {
            buf.clear();
            buf.resize(n, 0.0);
        }
        for buf in [&mut self.col4row, &mut self.row4col] {
            buf.clear();
            buf.resize(n, None);
        }
        self.path.clear();
        self.path.resize(n, 0);
        self.sr.resize(n, false);
        self.sc.resize(n, false);
        for cur_row in 0..n {
            let (sink, min_val) = self.augmenting_path(n, cur_row);
            // Update the dual variables.
            self.u[cur_row] += min_val;
            for i in 0..n {
                if self.sr[i] && i != cur_row {
                    let col = self.col4row[i].expect("a row reached before is assigned");
                    self.u[i] += min_val - self.shortest_path_costs[col];
                }
            }
            for j in 0..n {
                if self.sc[j] {
                    self.v[j] -= min_val - self.shortest_path_costs[j];
                }
            }
            // Augment the previous solution along the path.
            let mut j = sink;
            loop {
                let i = self.path[j];
                self.row4col[j] = Some(i);
                let previous = self.col4row[i].replace(j);
                if i == cur_row {
                    break;
                }
                j = previous.expect("a row on the augmenting path is assigned");
            }
        }
        &self.col4row
    }

    /// The shortest augmenting path from row `i`: its sink column and its length.
    fn augmenting_path(&mut self, n: usize, mut i: usize) -> (usize, f64) {
        let mut min_val = 0.0;
        // The columns left, in reverse order so that a constant matrix gives the identity.
        self.remaining.clear();
        self.remaining.extend((0..n).rev());
        self.sr.fill(false);
        self.sc.fill(false);
        self.shortest_path_costs.fill(f64::INFINITY);
        loop {
            let mut index = None;
            let mut lowest = f64::INFINITY;
            self.sr[i] = true;
            for (it, &j) in self.remaining.iter().enumerate() {
                let r = min_val + self.cost[i * n + j] - self.u[i] - self.v[j];
                if r < self.shortest_path_costs[j] {
                    self.path[j] = i;
                    self.shortest_path_costs[j] = r;
                }
                // Among equal costs, prefer a column that ends the path.
                let s = self.shortest_path_costs[j];
                if s < lowest || (s == lowest && self.row4col[j].is_none()) {
                    lowest = s;
                    index = Some(it);
                }
            }
            min_val = lowest;
            let index = index.expect("finite costs always leave a column to extend the path");
            let j = self.remaining[index];
            self.sc[j] = true;
            self.remaining.swap_remove(index);
            match self.row4col[j] {
                None => return (j, min_val),
                Some(row) => i = row,
            }
        }
    }
}

/// numpy's `np.sum` of a float64 vector: pairwise summation (blocks of 8 partial sums up to 128
/// values, halves above), added to the identity 0.
pub(crate) fn numpy_sum(x: &[f64]) -> f64 {
    fn pairwise(x: &[f64]) -> f64 {
        let n = x.len();
        if n < 8 {
            x.iter().fold(0.0, |acc, &v| acc + v)
        } else if n <= 128 {
            let mut r = [0.0; 8];
            r.copy_from_slice(&x[..8]);
            let blocks = n - n % 8;
            for chunk in x[8..blocks].chunks_exact(8) {
                for (rk, &v) in r.iter_mut().zip(chunk) {
                    *rk += v;
                }
            }
            let mut res = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]));
            for &v in &x[blocks..] {
                res += v;
            }
            res
        } else {
            let half = n / 2;
            let half = half - half % 8;
            pairwise(&x[..half]) + pairwise(&x[half..])
        }
    }
    0.0 + pairwise(x)
}

/// The agents' matching to the target positions of one state.
#[derive(Clone, Debug)]
pub(crate) struct Matching {
    targets: Vec<[f64; 2]>,
    /// `dists[a·n + k] = ‖p_a − target_k‖`.
    dists: Vec<f64>,
    assignment: Assignment,
    /// Each agent's distance to its matched target, clipped to [0, 2] (`_delta_dists` clipped).
    clipped: Vec<f64>,
    /// Whether every matched distance is below [`DIST_THRESHOLD`].
    all_within: bool,
    /// Agents whose matched distance is below [`DIST_THRESHOLD`].
    within: u32,
}

impl Matching {
    /// Heap bytes of the matching's buffers.
    pub(crate) fn heap_bytes(&self) -> usize {
        use crate::world::heap_of;
        heap_of(&self.targets)
            + heap_of(&self.dists)
            + heap_of(&self.clipped)
            + self.assignment.heap_bytes()
    }

    /// Room for `n` agents and targets: matching them allocates nothing.
    pub(crate) fn new(n: usize) -> Self {
        Matching {
            targets: Vec::with_capacity(n),
            dists: Vec::with_capacity(n * n),
            assignment: Assignment::new(n),
            clipped: Vec::with_capacity(n),
            all_within: false,
            within: 0,
        }
    }

    /// Matches agents `0..n` to the `n` targets (mpe2's `_compute_formation` / `_compute_line`).
    pub(crate) fn solve_for(&mut self, world: &World, targets: impl IntoIterator<Item = [f64; 2]>) {
        self.targets.clear();
        self.targets.extend(targets);
        let n = self.targets.len();
        self.dists.clear();
        for a in 0..n {
            let p = world.pos[a];
            for t in &self.targets {
                self.dists.push(norm(p[0] - t[0], p[1] - t[1]));
            }
        }
        let cols = self.assignment.solve(&self.dists, n);
        self.clipped.clear();
        self.within = 0;
        self.all_within = true;
        for (a, col) in cols.iter().enumerate() {
            let delta = self.dists[a * n + col.expect("every row is assigned")];
            self.within += (delta < DIST_THRESHOLD) as u32;
            self.all_within &= delta < DIST_THRESHOLD;
            self.clipped.push(delta.clamp(0.0, 2.0));
        }
    }

    /// The mean clipped matched distance (`np.mean(np.clip(_delta_dists, 0, 2))`).
    pub(crate) fn mean_distance(&self) -> f64 {
        numpy_sum(&self.clipped) / self.clipped.len() as f64
    }

    /// Every agent's reward: `−mean_distance`, blended by `SimpleEnv` with `local_ratio = 0`.
    pub(crate) fn reward(&self) -> f64 {
        let joint = -self.mean_distance();
        let local = 0.0;
        joint * (1.0 - LOCAL_RATIO) + local * LOCAL_RATIO
    }

    /// Whether every agent is within [`DIST_THRESHOLD`] of its matched target (`is_terminal`).
    pub(crate) fn all_within(&self) -> bool {
        self.all_within
    }

    /// Task indicators: overlapping agent pairs, agents within [`DIST_THRESHOLD`] of their
    /// matched target, and the mean clipped matched distance.
    pub(crate) fn indicators(&self, world: &World) -> Indicators {
        Indicators {
            collisions: agent_collisions(world, 0..self.targets.len()),
            occupied_landmarks: self.within,
            captures: 0,
            min_dist: self.mean_distance(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Cost matrices full of ties, with the assignments scipy 1.17.1 returns for them.
    const SCIPY: &[(&[f64], &[usize])] = &[
        (&[0.0; 16], &[0, 1, 2, 3]),
        (&[1.0; 9], &[0, 1, 2]),
        (&[2.0, 1.0, 2.0, 2.0], &[1, 0]),
        (
            &[
                1.0, 2.0, 2.0, 0.0, 0.0, 0.0, 0.0, 2.0, 2.0, 0.0, 1.0, 2.0, 0.0, 2.0, 0.0, 1.0,
                2.0, 0.0, 1.0, 0.0, 2.0, 0.0, 2.0, 1.0, 1.0,
            ],
            &[3, 0, 2, 4, 1],
        ),
        (
            &[
                1.0, 1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 2.0, 1.0, 1.0, 2.0, 1.0, 0.0, 2.0, 0.0, 2.0,
                1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 2.0, 1.0, 2.0, 2.0, 2.0, 1.0, 1.0, 1.0, 0.0,
                1.0, 1.0, 0.0, 2.0,
            ],
            &[0, 2, 5, 3, 4, 1],
        ),
        (
            &[
                0.0, 0.0, 0.0, 2.0, 2.0, 2.0, 0.0, 2.0, 1.0, 1.0, 0.0, 1.0, 2.0, 1.0, 0.0, 1.0,
                0.0, 2.0, 2.0, 0.0, 1.0, 2.0, 2.0, 2.0, 1.0, 0.0, 2.0, 1.0, 0.0, 0.0, 1.0, 2.0,
                1.0, 1.0, 2.0, 2.0, 1.0, 1.0, 1.0, 0.0, 0.0, 1.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0,
                2.0, 1.0, 1.0, 1.0, 2.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 2.0, 2.0, 0.0, 1.0,
            ],
            &[0, 2, 3, 1, 7, 4, 5, 6],
        ),
        (&[0.1, 0.2, 0.3, 0.2, 0.4, 0.6, 0.3, 0.6, 0.9], &[2, 1, 0]),
    ];

    #[test]
    fn assignments_match_scipy_also_among_ties() {
        let mut solver = Assignment::default();
        for (cost, want) in SCIPY {
            let n = want.len();
            let got: Vec<usize> = solver.solve(cost, n).iter().map(|c| c.unwrap()).collect();
            assert_eq!(got, *want, "cost {cost:?}");
        }
    }

    #[test]
    fn numpy_sum_is_pairwise_above_eight_values() {
        let x: Vec<f64> = (0..300).map(|k| 1.0 / (k as f64 + 3.0)).collect();
        for n in [0, 1, 7, 8, 9, 17, 128, 129, 300] {
            let s = numpy_sum(&x[..n]);
            if n < 8 {
                assert_eq!(s, x[..n].iter().fold(0.0, |a, &v| a + v));
            }
            assert!((s - x[..n].iter().sum::<f64>()).abs() < 1e-12);
        }
        // Nine values: eight partial sums, combined as a tree, then the ninth.
        let x = [1e16, 1.0, -1e16, 1.0, 0.5, 0.25, 3.0, -2.0, 1.0];
        let r = ((x[0] + x[1]) + (x[2] + x[3])) + ((x[4] + x[5]) + (x[6] + x[7]));
        assert_eq!(numpy_sum(&x), 0.0 + (r + x[8]));
    }
}

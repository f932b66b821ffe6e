//! Replay buffer of joint transitions in flat f32 arrays.

use std::ops::Range;

use crate::error::{invalid, Error};
use crate::kernels::prefetch::{advise_huge_pages, prefetch};
use crate::linalg::MatMut;
use crate::real::Real;
use crate::rng::Rng;

/// The rows of one piece of agent `i`'s minibatch, as [`Replay::gather_rows`] fills them: the
/// critic inputs `x = (o, a)`, the observation columns of `x′ = (o′, a′)`, `r_i` and
/// `γ·(1 − done_i)`.
pub(crate) struct MinibatchRows<'a, T> {
    pub(crate) x: MatMut<'a, T>,
    pub(crate) x_next: MatMut<'a, T>,
    pub(crate) reward: &'a mut [T],
    pub(crate) discount: &'a mut [T],
}

/// Which columns of a transition a critic sees: ranges of the joint observation and action
/// vectors (all of both for a centralised critic, agent `i`'s own for a local one), and whose
/// reward and done flag.
#[derive(Clone, Debug)]
pub(crate) struct CriticView {
    pub(crate) agent: usize,
    pub(crate) obs: Range<usize>,
    pub(crate) act: Range<usize>,
}

/// A FIFO buffer of joint transitions `(o, a, r, o', done)` for all agents at once.
///
/// Each transition is one record of f32: all agents' observations concatenated in agent
/// order, all actions, one reward per agent, all next observations and one done flag per
/// agent (0 or 1). A minibatch gathers scattered records from hundreds of megabytes, so it
/// waits on memory: one record of 516 bytes spans 9 cache lines, where five arrays (one per
/// field) spanned 12 to 13. Bytes per transition: `4 · (2·Σ obs_dim + Σ action_dim + 2·N)`;
/// for simple_spread (N = 3, obs 18, action 5) that is `4 · (108 + 15 + 6) = 516` bytes, so a
/// full buffer of 10⁶ takes 516 MB. Records are allocated zeroed up front (pages are touched
/// only when written), on 2 MiB pages where the kernel allows.
#[derive(Clone, Debug)]
pub struct Replay {
    capacity: usize,
    len: usize,
    pos: usize,
    agents: usize,
    obs_width: usize,
    act_width: usize,
    /// Floats per record.
    width: usize,
    records: Vec<f32>,
    /// Transitions pushed since the buffer was made, a restore counting as `capacity`
    /// ([`Replay::pushes`]).
    pushes: u64,
}

/// A buffer's stored rows `0..len` as one array per field, the form checkpoints hold.
#[derive(Clone, Copy, Debug)]
pub struct ReplayArrays<'a> {
    /// Number of stored transitions.
    pub len: usize,
    /// Row the next transition is written to.
    pub pos: usize,
    /// `len × Σ obs_dim`.
    pub obs: &'a [f32],
    /// `len × Σ action_dim`.
    pub actions: &'a [f32],
    /// `len × N`.
    pub rewards: &'a [f32],
    /// `len × Σ obs_dim`.
    pub next_obs: &'a [f32],
    /// `len × N`, 0 or 1.
    pub dones: &'a [u8],
}

/// The arrays of [`ReplayArrays`], copied out of a buffer ([`Replay::columns`]).
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayColumns {
    /// Number of stored transitions.
    pub len: usize,
    /// Row the next transition is written to.
    pub pos: usize,
    /// `len × Σ obs_dim`.
    pub obs: Vec<f32>,
    /// `len × Σ action_dim`.
    pub actions: Vec<f32>,
    /// `len × N`.
    pub rewards: Vec<f32>,
    /// `len × Σ obs_dim`.
    pub next_obs: Vec<f32>,
    /// `len × N`, 0 or 1.
    pub dones: Vec<u8>,
}

impl ReplayColumns {
    /// Borrowed views, for [`Replay::restore`].
    pub fn view(&self) -> ReplayArrays<'_> {
        ReplayArrays {
            len: self.len,
            pos: self.pos,
            obs: &self.obs,
            actions: &self.actions,
            rewards: &self.rewards,
            next_obs: &self.next_obs,
            dones: &self.dones,
        }
    }
}

impl Replay {
    /// Bytes one joint transition occupies.
    pub fn bytes_per_transition(obs_dims: &[usize], action_dims: &[usize]) -> usize {
        let n = obs_dims.len();
        4 * (2 * obs_dims.iter().sum::<usize>() + action_dims.iter().sum::<usize>() + 2 * n)
    }

    /// An empty buffer of `capacity` joint transitions for agents with these dimensions.
    pub fn new(capacity: usize, obs_dims: &[usize], action_dims: &[usize]) -> Result<Self, Error> {
        if capacity == 0 {
            return Err(invalid("capacity", "must be at least 1"));
        }
        if obs_dims.is_empty() || obs_dims.len() != action_dims.len() {
            return Err(invalid(
                "obs_dims",
                "need one observation and one action size per agent, at least one agent",
            ));
        }
        if obs_dims.iter().chain(action_dims).any(|&d| d == 0) {
            return Err(invalid(
                "obs_dims",
                "observation and action sizes must be at least 1",
            ));
        }
        let agents = obs_dims.len();
        let obs_width: usize = obs_dims.iter().sum();
        let act_width: usize = action_dims.iter().sum();
        let width = 2 * obs_width + act_width + 2 * agents;
        let mut replay = Replay {
            capacity,
            len: 0,
            pos: 0,
            agents,
            obs_width,
            act_width,
            width,
            records: vec![0.0; capacity * width],
            pushes: 0,
        };
        advise_huge_pages(&mut replay.records);
        Ok(replay)
    }

    /// Where the fields start in a record: actions, rewards, next observations, dones.
    fn offsets(&self) -> [usize; 4] {
        let (ow, aw, n) = (self.obs_width, self.act_width, self.agents);
        [ow, ow + aw, ow + aw + n, 2 * ow + aw + n]
    }

    fn record(&self, i: usize) -> &[f32] {
        &self.records[i * self.width..(i + 1) * self.width]
    }

    /// Stores one joint transition, overwriting the oldest when full.
    pub fn push(
        &mut self,
        obs: &[f32],
        actions: &[f32],
        rewards: &[f64],
        next_obs: &[f32],
        dones: &[bool],
    ) {
        let (ow, aw, n, p) = (self.obs_width, self.act_width, self.agents, self.pos);
        assert!(obs.len() == ow && next_obs.len() == ow && actions.len() == aw);
        assert!(rewards.len() == n && dones.len() == n);
        let [a, r, o, d] = self.offsets();
        let rec = &mut self.records[p * self.width..(p + 1) * self.width];
        rec[..a].copy_from_slice(obs);
        rec[a..r].copy_from_slice(actions);
        for (dst, &v) in rec[r..o].iter_mut().zip(rewards) {
            *dst = v as f32;
        }
        rec[o..d].copy_from_slice(next_obs);
        for (dst, &v) in rec[d..].iter_mut().zip(dones) {
            *dst = if v { 1.0 } else { 0.0 };
        }
        self.pos = (p + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
        self.pushes += 1;
    }

    /// Fills `idx` with uniform indices of stored transitions, with replacement.
    pub fn sample_indices(&self, rng: &mut Rng, idx: &mut [usize]) {
        assert!(self.len > 0, "sampling from an empty replay buffer");
        for i in idx {
            *i = rng.below(self.len);
        }
    }

    /// Hints the processor to start loading transition `i` (sampled rows are scattered over
    /// hundreds of megabytes, so gathering a minibatch is bound by memory latency).
    #[inline]
    pub fn prefetch(&self, i: usize) {
        prefetch(self.record(i));
    }

    /// Step 1 of an update, for the transitions `rows` of a minibatch: row `r` of `out.x`
    /// becomes `(o, a)` of transition `rows[r]` in the columns of `view`, the first columns of
    /// row `r` of `out.x_next` its `o′`, and `out.reward[r]`, `out.discount[r]` the view's agent's
    /// reward and `γ·(1 − done)`. Each row hints its successors a few ahead: the gather waits
    /// on memory, not on arithmetic.
    pub(crate) fn gather_rows<T: Real>(
        &self,
        rows: &[usize],
        view: &CriticView,
        gamma: f64,
        out: &mut MinibatchRows<'_, T>,
    ) {
        const AHEAD: usize = 16;
        let (o, i) = (view.obs.len(), view.agent);
        for &t in rows.iter().take(AHEAD) {
            self.prefetch(t);
        }
        for (row, &t) in rows.iter().enumerate() {
            if let Some(&ahead) = rows.get(row + AHEAD) {
                self.prefetch(ahead);
            }
            let x = out.x.row_mut(row);
            copy_into(&mut x[..o], &self.obs(t)[view.obs.clone()]);
            copy_into(
                &mut x[o..o + view.act.len()],
                &self.actions(t)[view.act.clone()],
            );
            copy_into(
                &mut out.x_next.row_mut(row)[..o],
                &self.next_obs(t)[view.obs.clone()],
            );
            out.reward[row] = T::from_f32(self.rewards(t)[i]);
            let done = self.dones(t)[i] != 0.0;
            out.discount[row] = T::from_f64(if done { 0.0 } else { gamma });
        }
    }

    /// Number of stored transitions.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Whether nothing is stored.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// Maximum number of transitions.
    pub fn capacity(&self) -> usize {
        self.capacity
    }

    /// Row the next transition is written to.
    pub fn position(&self) -> usize {
        self.pos
    }

    /// Number of agents.
    pub fn agents(&self) -> usize {
        self.agents
    }

    /// Bytes held by the records.
    pub fn allocated_bytes(&self) -> usize {
        4 * self.records.capacity()
    }

    /// All agents' observations of transition `i`.
    pub fn obs(&self, i: usize) -> &[f32] {
        &self.record(i)[..self.obs_width]
    }

    /// All agents' actions of transition `i`.
    pub fn actions(&self, i: usize) -> &[f32] {
        let [a, r, ..] = self.offsets();
        &self.record(i)[a..r]
    }

    /// All agents' rewards of transition `i`.
    pub fn rewards(&self, i: usize) -> &[f32] {
        let [_, r, o, _] = self.offsets();
        &self.record(i)[r..o]
    }

    /// All agents' next observations of transition `i`.
    pub fn next_obs(&self, i: usize) -> &[f32] {
        let [.., o, d] = self.offsets();
        &self.record(i)[o..d]
    }

    /// All agents' done flags of transition `i` (0 or 1).
    pub fn dones(&self, i: usize) -> &[f32] {
        let [.., d] = self.offsets();
        &self.record(i)[d..]
    }

    /// Transitions pushed since the buffer was made; a [`Replay::restore`] counts as
    /// `capacity` pushes (every row replaced). [`Replay::refresh_columns`] reads it.
    pub fn pushes(&self) -> u64 {
        self.pushes
    }

    /// The stored rows copied out field by field, with the cursor.
    pub fn columns(&self) -> ReplayColumns {
        let mut c = ReplayColumns {
            len: 0,
            pos: 0,
            obs: Vec::new(),
            actions: Vec::new(),
            rewards: Vec::new(),
            next_obs: Vec::new(),
            dones: Vec::new(),
        };
        self.copy_columns(&mut c, self.len);
        c
    }

    /// Makes `c` what [`Replay::columns`] would give now, where `c` is what it gave (or
    /// what this call made of it) when [`Replay::pushes`] was `then`: only the rows pushed
    /// since are copied (a checkpoint every 10,000 episodes of a full 10⁶-row buffer copies a
    /// quarter of it, into memory already mapped). Columns of another shape, and a `then`
    /// ahead of the buffer, from before a restore or `capacity` or more pushes ago, get a copy
    /// of every row instead, into the same allocations.
    pub fn refresh_columns(&self, c: &mut ReplayColumns, then: u64) {
        let (ow, aw, n) = (self.obs_width, self.act_width, self.agents);
        let shaped = c.len <= self.len
            && (c.pos == c.len || c.len == self.capacity)
            && c.obs.len() == c.len * ow
            && c.actions.len() == c.len * aw
            && c.rewards.len() == c.len * n
            && c.next_obs.len() == c.len * ow
            && c.dones.len() == c.len * n;
        let since = self.pushes.checked_sub(then);
        let Some(since) = since.filter(|&d| shaped && d < self.capacity as u64) else {
            // Room for a full buffer (address space only until rows arrive), so that later
            // refreshes of a growing buffer never move the arrays.
            self.copy_columns(c, self.capacity);
            return;
        };
        self.resize_columns(c);
        let mut p = c.pos;
        for _ in 0..since {
            self.copy_row(c, p);
            p = (p + 1) % self.capacity;
        }
        debug_assert_eq!(p, self.pos);
        c.pos = self.pos;
    }

    /// Every stored row into `c`, keeping its allocations and making room for at least
    /// `room` rows.
    fn copy_columns(&self, c: &mut ReplayColumns, room: usize) {
        let (ow, aw, n) = (self.obs_width, self.act_width, self.agents);
        for (v, w) in [
            (&mut c.obs, ow),
            (&mut c.actions, aw),
            (&mut c.rewards, n),
            (&mut c.next_obs, ow),
        ] {
            v.clear();
            v.reserve_exact(room * w);
        }
        c.dones.clear();
        c.dones.reserve_exact(room * n);
        self.resize_columns(c);
        for p in 0..self.len {
            self.copy_row(c, p);
        }
        c.pos = self.pos;
    }

    /// `c`'s arrays at this buffer's length (new rows zero until copied).
    fn resize_columns(&self, c: &mut ReplayColumns) {
        let (ow, aw, n, len) = (self.obs_width, self.act_width, self.agents, self.len);
        c.obs.resize(len * ow, 0.0);
        c.actions.resize(len * aw, 0.0);
        c.rewards.resize(len * n, 0.0);
        c.next_obs.resize(len * ow, 0.0);
        c.dones.resize(len * n, 0);
        c.len = len;
    }

    /// Transition `p` into row `p` of `c`'s arrays.
    fn copy_row(&self, c: &mut ReplayColumns, p: usize) {
        let (ow, aw, n) = (self.obs_width, self.act_width, self.agents);
        let [a, r, o, d] = self.offsets();
        let rec = self.record(p);
        c.obs[p * ow..(p + 1) * ow].copy_from_slice(&rec[..a]);
        c.actions[p * aw..(p + 1) * aw].copy_from_slice(&rec[a..r]);
        c.rewards[p * n..(p + 1) * n].copy_from_slice(&rec[r..o]);
        c.next_obs[p * ow..(p + 1) * ow].copy_from_slice(&rec[o..d]);
        for (dst, &v) in c.dones[p * n..(p + 1) * n].iter_mut().zip(&rec[d..]) {
            *dst = (v != 0.0) as u8;
        }
    }

    /// Replaces the contents with rows of the same sizes (as [`Replay::columns`] gives them).
    pub fn restore(&mut self, a: ReplayArrays<'_>) -> Result<(), Error> {
        let (ow, aw, n, len) = (self.obs_width, self.act_width, self.agents, a.len);
        if a.len > self.capacity
            || a.pos >= self.capacity
            || (a.len < self.capacity && a.pos != a.len)
        {
            return Err(invalid(
                "replay",
                "length and position are inconsistent with the capacity",
            ));
        }
        let same = a.obs.len() == len * ow
            && a.actions.len() == len * aw
            && a.rewards.len() == len * n
            && a.next_obs.len() == len * ow
            && a.dones.len() == len * n;
        if !same {
            return Err(invalid(
                "replay",
                "arrays do not match this buffer's dimensions and the stored length",
            ));
        }
        let [ac, r, o, d] = self.offsets();
        self.records[len * self.width..].fill(0.0);
        for (i, rec) in self
            .records
            .chunks_exact_mut(self.width)
            .take(len)
            .enumerate()
        {
            rec[..ac].copy_from_slice(&a.obs[i * ow..(i + 1) * ow]);
            rec[ac..r].copy_from_slice(&a.actions[i * aw..(i + 1) * aw]);
            rec[r..o].copy_from_slice(&a.rewards[i * n..(i + 1) * n]);
            rec[o..d].copy_from_slice(&a.next_obs[i * ow..(i + 1) * ow]);
            for (dst, &v) in rec[d..].iter_mut().zip(&a.dones[i * n..(i + 1) * n]) {
                *dst = if v != 0 { 1.0 } else { 0.0 };
            }
        }
        self.len = a.len;
        self.pos = a.pos;
        self.pushes = self.pushes.saturating_add(self.capacity as u64);
        Ok(())
    }
}

/// `dst[k] = src[k]` for the shorter of the two, converted to `T`.
pub(crate) fn copy_into<T: Real>(dst: &mut [T], src: &[f32]) {
    for (d, &s) in dst.iter_mut().zip(src) {
        *d = T::from_f32(s);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fifo_overwrites_the_oldest_and_keeps_every_field() {
        let mut r = Replay::new(3, &[2, 1], &[1, 2]).unwrap();
        for t in 0..5 {
            let f = t as f32;
            r.push(
                &[f, f + 0.1, f + 0.2],
                &[-f, -f - 0.5, 1.0],
                &[t as f64, 2.0 * t as f64],
                &[f + 1.0; 3],
                &[t % 2 == 0, false],
            );
        }
        assert_eq!(r.len(), 3);
        // Rows 0, 1, 2 now hold t = 3, 4, 2.
        assert_eq!(r.obs(0), &[3.0, 3.1, 3.2]);
        assert_eq!(r.obs(1), &[4.0, 4.1, 4.2]);
        assert_eq!(r.actions(2), &[-2.0, -2.5, 1.0]);
        assert_eq!(r.rewards(1), &[4.0, 8.0]);
        assert_eq!(r.next_obs(2), &[3.0; 3]);
        assert_eq!(r.dones(0), &[0.0, 0.0]);
        assert_eq!(r.dones(1), &[1.0, 0.0]);
    }

    #[test]
    fn sampling_is_uniform_with_replacement_over_stored_rows() {
        let mut r = Replay::new(100, &[1], &[1]).unwrap();
        for _ in 0..10 {
            r.push(&[0.0], &[0.0], &[0.0], &[0.0], &[false]);
        }
        let mut rng = Rng::new(5);
        let mut idx = vec![0; 20_000];
        r.sample_indices(&mut rng, &mut idx);
        let mut counts = [0usize; 10];
        idx.iter().for_each(|&i| counts[i] += 1);
        assert!(
            counts.iter().all(|&c| (1800..2200).contains(&c)),
            "{counts:?}"
        );
    }

    #[test]
    fn a_full_simple_spread_buffer_fits_in_600_mb() {
        let (obs, act) = ([18; 3], [5; 3]);
        assert_eq!(Replay::bytes_per_transition(&obs, &act), 516);
        let r = Replay::new(1_000_000, &obs, &act).unwrap();
        assert!(
            r.allocated_bytes() <= 600_000_000,
            "{}",
            r.allocated_bytes()
        );
        assert_eq!(r.allocated_bytes(), 516_000_000);
    }

    /// Refreshed columns equal fresh ones after any number of pushes: before the buffer is
    /// full, across its wrap, after more than `capacity` pushes, after a restore, and from
    /// columns of another shape.
    #[test]
    fn refreshed_columns_equal_fresh_ones() {
        let (obs, act) = ([2, 1], [1, 2]);
        let mut r = Replay::new(7, &obs, &act).unwrap();
        let mut rng = Rng::new(9);
        let mut push = |r: &mut Replay| {
            let mut v = || rng.uniform(-1.0, 1.0) as f32;
            let (o, a, o2) = ([v(), v(), v()], [v(), v(), v()], [v(), v(), v()]);
            let rw = [v() as f64, v() as f64];
            r.push(&o, &a, &rw, &o2, &[v() > 0.0, v() > 0.5]);
        };
        let mut c = r.columns();
        let mut then = r.pushes();
        for step in [0, 1, 3, 2, 1, 4, 6, 7, 9, 0, 5] {
            for _ in 0..step {
                push(&mut r);
            }
            r.refresh_columns(&mut c, then);
            then = r.pushes();
            assert_eq!(c, r.columns(), "after {then} pushes");
        }
        let mut other = Replay::new(7, &obs, &act).unwrap();
        push(&mut other);
        let mut c2 = other.columns();
        r.refresh_columns(&mut c2, other.pushes());
        assert_eq!(c2, r.columns(), "columns of another shape");
        let before = r.pushes();
        r.restore(other.columns().view()).unwrap();
        r.refresh_columns(&mut c, before);
        assert_eq!(c, r.columns(), "after a restore");
    }

    #[test]
    fn columns_restore_into_a_fresh_buffer() {
        let mut a = Replay::new(4, &[1, 2], &[2, 1]).unwrap();
        for t in 0..6 {
            let f = t as f32;
            a.push(
                &[f, f, f],
                &[f; 3],
                &[f as f64, 1.0],
                &[-f; 3],
                &[t == 3, false],
            );
        }
        let mut b = Replay::new(4, &[1, 2], &[2, 1]).unwrap();
        b.restore(a.columns().view()).unwrap();
        for i in 0..4 {
            assert_eq!(
                (
                    a.obs(i),
                    a.actions(i),
                    a.rewards(i),
                    a.next_obs(i),
                    a.dones(i)
                ),
                (
                    b.obs(i),
                    b.actions(i),
                    b.rewards(i),
                    b.next_obs(i),
                    b.dones(i)
                )
            );
        }
        a.push(
            &[9.0; 3],
            &[9.0; 3],
            &[9.0, 9.0],
            &[9.0; 3],
            &[false, false],
        );
        b.push(
            &[9.0; 3],
            &[9.0; 3],
            &[9.0, 9.0],
            &[9.0; 3],
            &[false, false],
        );
        assert_eq!(a.columns(), b.columns());
        let mut c = Replay::new(5, &[1, 2], &[2, 1]).unwrap();
        assert!(c.restore(a.columns().view()).is_err());
        // A partly filled buffer: only its rows, and the cursor after them.
        let mut d = Replay::new(6, &[1, 2], &[2, 1]).unwrap();
        for t in 0..2 {
            d.push(
                &[t as f32; 3],
                &[1.0; 3],
                &[1.0, 2.0],
                &[2.0; 3],
                &[true, false],
            );
        }
        let cols = d.columns();
        assert_eq!((cols.len, cols.pos, cols.obs.len()), (2, 2, 6));
        assert_eq!(cols.dones, [1, 0, 1, 0]);
        let mut e = Replay::new(6, &[1, 2], &[2, 1]).unwrap();
        e.restore(cols.view()).unwrap();
        assert_eq!(e.columns(), cols);
        assert_eq!(e.obs(1), &[1.0; 3]);
    }

    #[test]
    fn bad_shapes_are_errors() {
        assert!(Replay::new(0, &[1], &[1]).is_err());
        assert!(Replay::new(5, &[1, 2], &[1]).is_err());
        assert!(Replay::new(5, &[0], &[1]).is_err());
    }
}

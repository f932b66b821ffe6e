//! The training loop on a tiny deterministic environment: agents on a line, each rewarded for
//! being close to its own target.

use learners::{
    train, ActionKind, AgentSettings, Ending, EnvError, MultiAgentEnv, Rng, Settings, Trainer,
};

/// Agent i sits at x_i ∈ [−1, 1] and sees `[x_i − t_i, t_i]`; its action is a 3-vector
/// (stay, right, left) and it moves by `0.2·(a₁ − a₂)` — or, in the continuous version, one
/// number a ∈ [−1, 1] ([`ActionKind::Box`]) and it moves by `0.2·a`; its reward is
/// `−|x_i − t_i|`.
struct Line {
    x: Vec<f64>,
    t: Vec<f64>,
    rng: Rng,
    steps: usize,
    /// The episode terminates once every agent is within this distance of its target.
    reach: Option<f64>,
    /// One action in [−1, 1] per agent instead of a point of the simplex.
    continuous: bool,
}

impl Line {
    fn new(n: usize) -> Self {
        Line {
            x: vec![0.0; n],
            t: vec![0.0; n],
            rng: Rng::new(0),
            steps: 0,
            reach: None,
            continuous: false,
        }
    }

    /// The continuous version: agent i moves by `0.2·a_i`, `a_i ∈ [−1, 1]`.
    fn continuous(n: usize) -> Self {
        Line {
            continuous: true,
            ..Line::new(n)
        }
    }

    /// The same task, terminated once every agent is within `reach` of its target.
    fn reaching(n: usize, reach: f64) -> Self {
        Line {
            reach: Some(reach),
            ..Line::new(n)
        }
    }

    fn write_obs(&self, obs: &mut [f32]) {
        for i in 0..self.x.len() {
            obs[2 * i] = (self.x[i] - self.t[i]) as f32;
            obs[2 * i + 1] = self.t[i] as f32;
        }
    }
}

impl MultiAgentEnv for Line {
    fn num_agents(&self) -> usize {
        self.x.len()
    }
    fn obs_dim(&self, _: usize) -> usize {
        2
    }
    fn action_dim(&self, _: usize) -> usize {
        if self.continuous {
            1
        } else {
            3
        }
    }
    fn action_kind(&self, _: usize) -> ActionKind {
        if self.continuous {
            ActionKind::Box
        } else {
            ActionKind::Simplex
        }
    }
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) -> Result<(), EnvError> {
        if let Some(s) = seed {
            self.rng = Rng::new(s);
        }
        for i in 0..self.x.len() {
            self.x[i] = self.rng.uniform(-1.0, 1.0);
            self.t[i] = self.rng.uniform(-1.0, 1.0);
        }
        self.write_obs(obs);
        Ok(())
    }
    fn step(
        &mut self,
        actions: &[f32],
        obs: &mut [f32],
        rewards: &mut [f64],
    ) -> Result<Ending, EnvError> {
        if actions.iter().any(|a| !a.is_finite()) {
            return Err(EnvError("non-finite action".into()));
        }
        self.steps += 1;
        if self.continuous && actions.iter().any(|a| a.abs() > 1.0) {
            return Err(EnvError("action outside [−1, 1]".into()));
        }
        for i in 0..self.x.len() {
            let step = if self.continuous {
                actions[i]
            } else {
                let a = &actions[3 * i..3 * i + 3];
                a[1] - a[2]
            };
            self.x[i] = (self.x[i] + 0.2 * step as f64).clamp(-1.0, 1.0);
            rewards[i] = -(self.x[i] - self.t[i]).abs();
        }
        self.write_obs(obs);
        let reached = self
            .reach
            .is_some_and(|d| self.x.iter().zip(&self.t).all(|(x, t)| (x - t).abs() < d));
        Ok(if reached {
            Ending::Terminated
        } else {
            Ending::Running
        })
    }
}

fn toy_settings(agents: AgentSettings, seed: u64) -> Settings {
    Settings {
        batch: 128,
        hidden: vec![32, 32],
        update_every: 4,
        episode_len: 25,
        buffer: 50_000,
        seed,
        agents: vec![agents],
        ..Settings::default()
    }
}

fn mean(v: &[f64]) -> f64 {
    v.iter().sum::<f64>() / v.len() as f64
}

#[test]
fn loop_cadence_and_reports() {
    let s = Settings {
        batch: 8,
        episode_len: 25,
        update_every: 100,
        ..toy_settings(AgentSettings::maddpg(), 1)
    };
    let mut t = Trainer::new(Line::new(2), &s, Some(3)).unwrap();
    let mut reports = vec![];
    t.run(10, |r| reports.push(r.clone())).unwrap();
    assert_eq!(t.global_step(), 250);
    assert_eq!(t.replay().len(), 250);
    assert!(
        t.replay().dones(17).iter().all(|&d| d == 0.0),
        "time limits are not terminal"
    );
    assert_eq!(reports.len(), 10);
    for (k, r) in reports.iter().enumerate() {
        assert_eq!(r.episode, k);
        assert_eq!(r.agent_returns.len(), 2);
        assert!((r.total_return - r.agent_returns.iter().sum::<f64>()).abs() < 1e-12);
    }
    // Learning starts at 8 · 25 = 200 transitions, so rounds ran at steps 200 only.
    assert_eq!(t.learner().state().critic_updates, vec![1, 1]);
    // The stored next observation of an episode's last step is the true last observation,
    // not the next episode's first.
    let last = t.replay().next_obs(24).to_vec();
    let first_of_next = t.replay().obs(25).to_vec();
    assert_ne!(last, first_of_next);
}

#[test]
fn same_seeds_give_identical_runs() {
    let s = toy_settings(AgentSettings::maddpg_pc(2), 4);
    let (_, a) = train(Line::new(2), &s, Some(1), 60).unwrap();
    let (_, b) = train(Line::new(2), &s, Some(1), 60).unwrap();
    assert_eq!(a, b);
}

/// Random policy: about −0.7 per agent-step, ≈ −35 per episode for two agents; a learned one
/// walks to its target within a few steps (measured: ≈ −4 over the last 50 episodes for every
/// algorithm). Each run takes well under a second.
#[test]
fn every_algorithm_learns_the_line_task() {
    for (name, a) in [
        ("maddpg", AgentSettings::maddpg()),
        ("ddpg", AgentSettings::ddpg()),
        ("matd3", AgentSettings::matd3()),
        ("maddpg-3pc", AgentSettings::maddpg_pc(3)),
    ] {
        let (_, reports) = train(Line::new(2), &toy_settings(a, 7), Some(2), 400).unwrap();
        let ret: Vec<f64> = reports.iter().map(|r| r.total_return).collect();
        let (first, last) = (mean(&ret[..50]), mean(&ret[350..]));
        assert!(
            first < -25.0 && last > -10.0,
            "{name}: first 50 episodes {first:.1}, last 50 {last:.1}"
        );
    }
}

#[test]
fn a_terminal_step_ends_the_episode_and_is_stored_as_done() {
    let s = Settings {
        batch: 8,
        update_every: 100,
        ..toy_settings(AgentSettings::maddpg(), 1)
    };
    // A reach so wide that some episodes start inside it and end after one step.
    let mut t = Trainer::new(Line::reaching(1, 0.6), &s, Some(3)).unwrap();
    let mut reports = vec![];
    t.run(40, |r| reports.push(r.clone())).unwrap();
    let steps: usize = reports.iter().map(|r| r.steps).sum();
    assert_eq!(t.global_step() as usize, steps);
    assert_eq!(t.replay().len(), steps);
    let terminated: Vec<_> = reports
        .iter()
        .filter(|r| r.ending == Ending::Terminated)
        .collect();
    assert!(
        terminated.iter().filter(|r| r.steps < 25).count() > 5,
        "some episodes end early: {:?}",
        reports.iter().map(|r| r.steps).collect::<Vec<_>>()
    );
    // Every stored transition is done exactly when it was an episode's terminal step.
    let mut row = 0;
    for r in &reports {
        for k in 0..r.steps {
            let last = k + 1 == r.steps;
            let want = last && r.ending == Ending::Terminated;
            assert_eq!(t.replay().dones(row), &[want as u8 as f32], "row {row}");
            row += 1;
        }
        assert!(r.ending != Ending::Running || r.steps == 25);
    }
}

/// With termination on reaching the targets, the return is the (negative) distance summed
/// until then: the first 50 episodes (random play) ≈ −35 for two agents, which rarely reach
/// both targets at once; the learned policy reaches them in about 5 steps (≈ −3.3 over the
/// last 50 episodes; measured on seed 7).
#[test]
fn maddpg_pc_learns_a_task_with_terminations() {
    let s = toy_settings(AgentSettings::maddpg_pc(3), 7);
    let (_, reports) = train(Line::reaching(2, 0.1), &s, Some(2), 400).unwrap();
    let ret: Vec<f64> = reports.iter().map(|r| r.total_return).collect();
    let len: Vec<f64> = reports.iter().map(|r| r.steps as f64).collect();
    let (first, last) = (mean(&ret[..50]), mean(&ret[350..]));
    assert!(
        first < -25.0 && last > -8.0 && mean(&len[350..]) < 12.0,
        "first 50 episodes {first:.1}, last 50 {last:.1}, last 50 lengths {:.1}",
        mean(&len[350..])
    );
}

/// The continuous line with Box actors (learning from episode 64 on, at batch 64 · 25 steps):
/// the untrained actors (tanh of an untrained network plus N(0, 0.1²) noise) drift away from
/// the targets, −39 (MADDPG) and −44 (MADDPG-3PC) per episode for two agents over the first 30
/// episodes; the learned policies walk to their targets and stay, −3.2 for both over the last
/// 30 of 200 (measured on these seeds; four other seed pairs gave −25 to −35 first and −3.4 to
/// −4.3 last). Both runs take about a second together.
#[test]
fn box_actors_learn_the_continuous_line_task() {
    for (name, a) in [
        ("maddpg", AgentSettings::maddpg()),
        ("maddpg-3pc", AgentSettings::maddpg_pc(3)),
    ] {
        let s = Settings {
            batch: 64,
            ..toy_settings(a, 7)
        };
        let (trained, reports) = train(Line::continuous(2), &s, Some(2), 200).unwrap();
        assert_eq!(trained.action_kinds(), &[ActionKind::Box; 2]);
        let ret: Vec<f64> = reports.iter().map(|r| r.total_return).collect();
        let (first, last) = (mean(&ret[..30]), mean(&ret[170..]));
        assert!(
            first < -20.0 && last > -8.0,
            "{name}: first 30 episodes {first:.1}, last 30 {last:.1}"
        );
    }
}

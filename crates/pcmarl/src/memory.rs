//! Whether a run fits in memory: an estimate made before anything is allocated, so that sizes
//! the validation allows but the machine cannot hold are refused with the figures instead of
//! aborting on a failed allocation.

use learners::Settings;

/// A run that would not fit.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("the run needs about {need} of memory (replay buffer {replay}, networks {networks}; {agents} agents, observations of up to {largest_obs} values) but this machine has {limit} available; lower `buffer`, `hidden` or `critics`, or the number of agents or the observation sizes (`agents`, `scenario_args`)")]
pub struct TooLarge {
    /// The key most responsible for the size (`buffer` or `hidden`).
    pub key: &'static str,
    /// Estimated total.
    pub need: Bytes,
    /// Of which the replay buffer (including the copies a checkpoint makes when written or read).
    pub replay: Bytes,
    /// Of which networks, targets, gradients, optimiser moments and batch activations.
    pub networks: Bytes,
    /// Memory available.
    pub limit: Bytes,
    /// Agents of the run.
    pub agents: usize,
    /// The largest observation of an agent (the scenario's arguments decide it).
    pub largest_obs: usize,
}

/// A byte count, shown in GiB or MiB.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub struct Bytes(pub u128);

impl std::fmt::Display for Bytes {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let gib = self.0 as f64 / (1u64 << 30) as f64;
        if gib >= 1.0 {
            write!(f, "{gib:.1} GiB")
        } else {
            write!(f, "{:.0} MiB", self.0 as f64 / (1u64 << 20) as f64)
        }
    }
}

/// The estimate for these settings and sizes: (replay, networks) in bytes.
pub fn estimate(settings: &Settings, obs_dims: &[usize], action_dims: &[usize]) -> (u128, u128) {
    let obs: u128 = obs_dims.iter().map(|&d| d as u128).sum();
    let act: u128 = action_dims.iter().map(|&d| d as u128).sum();
    let row = learners::Replay::bytes_per_transition(obs_dims, action_dims) as u128;
    // The buffer itself, plus the copies a checkpoint holds: one kept from the first
    // checkpoint on (run::Writer writes it in the background and refreshes it for the next),
    // two while one is read back.
    let replay = 3 * settings.buffer as u128 * row;
    let hidden: Vec<u128> = settings.hidden.iter().map(|&h| h as u128).collect();
    let layers = |input: u128, output: u128| -> (u128, u128) {
        let mut widths = vec![input];
        widths.extend(&hidden);
        widths.push(output);
        let params = widths.windows(2).map(|w| w[0] * w[1] + w[1]).sum();
        (params, widths.iter().sum())
    };
    let batch = settings.batch as u128;
    let mut networks = 0u128;
    for i in 0..obs_dims.len() {
        let a = settings.agent(i);
        let critic_in = match a.critic_input {
            learners::CriticInput::Centralized => obs + act,
            learners::CriticInput::Local => (obs_dims[i] + action_dims[i]) as u128,
        };
        let (actor_params, actor_width) = layers(obs_dims[i] as u128, action_dims[i] as u128);
        let (critic_params, critic_width) = layers(critic_in, 1);
        let critics = a.critics as u128;
        // Online, target, gradient and two Adam moments of every parameter.
        networks += 4 * 5 * (actor_params + critics * critic_params);
        // Activations and their gradients for one minibatch, online and target passes.
        networks += 4 * 4 * batch * (actor_width + critics * critic_width);
    }
    (replay, networks)
}

/// Memory available to this process: `MemAvailable` of /proc/meminfo, or `None` where unknown.
pub fn available() -> Option<u128> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: u128 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// Refuses settings whose estimate exceeds the available memory.
pub fn check(
    settings: &Settings,
    obs_dims: &[usize],
    action_dims: &[usize],
) -> Result<(), TooLarge> {
    let (replay, networks) = estimate(settings, obs_dims, action_dims);
    // Unknown: assume a 64-bit address space's practical limit, so absurd sizes still fail.
    let limit = available().unwrap_or(1 << 44);
    if replay + networks <= limit {
        return Ok(());
    }
    Err(TooLarge {
        key: if replay >= networks {
            "buffer"
        } else {
            "hidden"
        },
        need: Bytes(replay + networks),
        replay: Bytes(replay),
        networks: Bytes(networks),
        limit: Bytes(limit),
        agents: obs_dims.len(),
        largest_obs: obs_dims.iter().copied().max().unwrap_or(0),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_run_is_about_a_gigabyte_and_fits() {
        let s = Settings::default();
        let (replay, networks) = estimate(&s, &[18; 3], &[5; 3]);
        // 10⁶ rows of 516 bytes, three times.
        assert_eq!(replay, 3 * 1_000_000 * 4 * (2 * 54 + 15 + 2 * 3));
        assert!(networks < 100 << 20, "{networks}");
        check(&s, &[18; 3], &[5; 3]).unwrap();
    }

    #[test]
    fn absurd_sizes_are_refused_with_the_figures() {
        let s = Settings {
            hidden: vec![100_000, 100_000],
            ..Settings::default()
        };
        let e = check(&s, &[18; 3], &[5; 3]).unwrap_err();
        assert_eq!(e.key, "hidden");
        assert!(e.to_string().contains("GiB"), "{e}");
        let s = Settings {
            buffer: usize::MAX / 4,
            ..Settings::default()
        };
        assert_eq!(check(&s, &[18; 3], &[5; 3]).unwrap_err().key, "buffer");
    }
}

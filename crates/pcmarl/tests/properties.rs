//! Random configurations, scenario arguments and actions thrown at the validation and the
//! environment: the outcome is a clean error or a valid run, never a panic.

use pcmarl::config::TrainConfig;
use pcmarl::tracked_env::TrackedEnv;
use proptest::prelude::*;

const KEYS: &[&str] = &[
    "scenario",
    "flavour",
    "agents",
    "algorithm",
    "adversaries",
    "good",
    "critics",
    "phi",
    "smoothing",
    "sigma",
    "noise_clip",
    "clamp_noisy_actions",
    "noise_geometry",
    "smooth_replay_actions",
    "critic_loss",
    "target_init",
    "exploration_noise",
    "lr",
    "gamma",
    "tau",
    "batch",
    "hidden",
    "update_every",
    "buffer",
    "episodes",
    "episode_len",
    "checkpoint_every",
    "scenario_args.N",
    "scenario_args.num_good",
    "scenario_args.num_adversaries",
    "scenario_args.num_obstacles",
    "scenario_args.local_ratio",
    "scenario_args.max_cycles",
    "scenario_args.bogus",
    "no_such_key",
];

fn value() -> impl Strategy<Value = String> {
    prop_oneof![
        (-3i64..12).prop_map(|v| v.to_string()),
        prop_oneof![Just(0i64), Just(1), Just(1 << 20), Just(i64::MAX), Just(-1)]
            .prop_map(|v| v.to_string()),
        prop_oneof![
            Just("0.5"),
            Just("-0.5"),
            Just("1.5"),
            Just("nan"),
            Just("inf"),
            Just("1e300"),
            Just("0.0")
        ]
        .prop_map(String::from),
        prop_oneof![
            Just("\"simple_tag\""),
            Just("\"simple_adversary\""),
            Just("\"simple_world_comm\""),
            Just("\"simple_crypto\""),
            Just("\"mpe2\""),
            Just("\"openai\""),
            Just("\"maddpg\""),
            Just("\"ddpg\""),
            Just("\"matd3\""),
            Just("\"maddpg-2pc-wo-ps\""),
            Just("\"copy\""),
            Just("\"simplex\""),
            Just("\"sum\""),
            Just("\"bogus\""),
            Just("true"),
            Just("[8, 4]"),
            Just("[]"),
            Just("[0]"),
        ]
        .prop_map(String::from),
        "[a-z]{0,6}",
    ]
}

/// A run small enough to take one episode of in a test.
fn small(c: &TrainConfig) -> bool {
    c.buffer <= 100_000 && c.hidden.iter().all(|&h| h <= 64) && c.batch <= 4096
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, .. ProptestConfig::default() })]

    #[test]
    fn random_configs_are_refused_cleanly_or_run(
        pairs in prop::collection::vec((prop::sample::select(KEYS), value()), 1..6),
        seed in 0u64..1000,
    ) {
        let mut c = TrainConfig {
            buffer: 20_000,
            batch: 16,
            hidden: vec![8, 8],
            episode_len: 10,
            ..TrainConfig::default()
        };
        for (k, v) in &pairs {
            let _ = c.set(k, v);
        }
        c.seed = seed;
        if let Ok((env_config, settings)) = c.validate() {
            if small(&c) {
                let env = mpe::Env::new(env_config).expect("a validated config makes an env");
                let mut t = learners::Trainer::new(TrackedEnv::new(env), &settings, Some(seed))
                    .expect("a validated config makes a trainer");
                let report = t.run_episode().expect("one episode runs");
                prop_assert_eq!(report.agent_returns.len(), settings.agents.len());
            }
        }
    }

    #[test]
    fn random_actions_step_or_are_refused(
        scenario in prop::sample::select(mpe::ScenarioKind::NAMES.to_vec()),
        openai in any::<bool>(),
        continuous in any::<bool>(),
        values in prop::collection::vec(
            prop_oneof![
                -2.0f32..2.0,
                Just(f32::NAN),
                Just(f32::INFINITY),
                Just(f32::NEG_INFINITY),
                Just(1e30f32),
            ],
            0..40,
        ),
        index in 0usize..30,
        steps in 1usize..30,
    ) {
        let kind: mpe::ScenarioKind = scenario.parse().unwrap();
        let openai = openai && kind.has_openai();
        let flavour = if openai { mpe::Flavour::OpenAi } else { mpe::Flavour::Mpe2 };
        let mut config = mpe::EnvConfig::new(kind, flavour);
        config.continuous_actions = continuous || openai;
        let mut env = mpe::Env::new(config).unwrap();
        env.reset(Some(index as u64));
        let mut obs = vec![0.0f32; env.total_obs_dim()];
        let mut rewards = vec![0.0f64; env.num_agents()];
        for s in 0..steps {
            let actions: Vec<mpe::Action> = (0..env.num_agents())
                .map(|i| {
                    if config_is_discrete(&env, i) {
                        mpe::Action::Discrete(index + s + i)
                    } else {
                        let d = env.action_dim(i);
                        let take = (index + i) % (d + 2);
                        mpe::Action::Continuous(values.iter().cycle().take(take.min(values.len() * d)).copied().collect())
                    }
                })
                .collect();
            let _ = env.step(&actions);
            let flat: Vec<f32> = values.iter().cycle().take(env.total_action_dim() + (index % 3)).copied().collect();
            let _ = env.step_flat(&flat, &mut obs, &mut rewards);
        }
    }
}

fn config_is_discrete(env: &mpe::Env, i: usize) -> bool {
    matches!(env.action_space(i), mpe::Space::Discrete(_))
}

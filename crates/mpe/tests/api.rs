//! The parallel and flat APIs: spaces, seeding, bad input, state access, indicators.

use mpe::{Action, Env, EnvConfig, Error, Flavour, ScenarioKind, Space};

fn all_envs() -> Vec<Env> {
    let mut envs = Vec::new();
    for flavour in [Flavour::Mpe2, Flavour::OpenAi] {
        for kind in ScenarioKind::ALL {
            for continuous in [false, true] {
                if flavour == Flavour::OpenAi && (!continuous || !kind.has_openai()) {
                    continue;
                }
                let mut cfg = EnvConfig::new(kind, flavour);
                cfg.continuous_actions = continuous;
                envs.push(Env::new(cfg.clone()).unwrap());
                for (key, default) in kind.count_args() {
                    for v in [default + 1, default + 2] {
                        let mut c = cfg.clone();
                        c.set(key, &v.to_string()).unwrap();
                        envs.push(Env::new(c).unwrap());
                    }
                }
            }
        }
    }
    envs
}

fn random_actions(env: &Env, k: usize) -> Vec<Action> {
    (0..env.num_agents())
        .map(|i| match env.action_space(i) {
            Space::Discrete(n) => Action::Discrete((k * 7 + i * 3) % n),
            Space::Box { dim, .. } => Action::Continuous(
                (0..*dim)
                    .map(|j| ((k * 31 + i * 17 + j * 5) % 11) as f32 / 10.0)
                    .collect(),
            ),
        })
        .collect()
}

#[test]
fn spaces_match_observation_and_action_sizes_everywhere() {
    for mut env in all_envs() {
        let obs = env.reset(Some(3));
        assert_eq!(obs.len(), env.num_agents());
        for (i, o) in obs.iter().enumerate() {
            assert_eq!(
                env.observation_space(i),
                Space::Box {
                    low: f32::NEG_INFINITY,
                    high: f32::INFINITY,
                    dim: o.len()
                }
            );
        }
        let mut flat_obs = vec![0.0f32; env.total_obs_dim()];
        env.reset_flat(Some(3), &mut flat_obs).unwrap();
        assert_eq!(flat_obs, obs.concat());
        for k in 0..30 {
            let out = env.step(&random_actions(&env, k)).unwrap();
            for (i, o) in out.observations.iter().enumerate() {
                assert_eq!(o.len(), env.obs_dim(i), "{:?}", env.config());
                assert!(o.iter().all(|x| x.is_finite()));
            }
            assert!(out.rewards.iter().all(|r| r.is_finite()));
            if out.truncations[0] {
                assert_eq!(env.steps(), 25);
                break;
            }
        }
    }
}

#[test]
fn default_dimensions_follow_the_spec_table() {
    let dims = |name: &str, args: &[(&str, &str)]| {
        let e = Env::from_args(name, Flavour::Mpe2, args).unwrap();
        (
            e.obs_dims().to_vec(),
            (0..e.num_agents())
                .map(|i| e.action_space(i).clone())
                .collect::<Vec<_>>(),
        )
    };
    assert_eq!(dims("simple_spread", &[]).0, vec![18; 3]);
    assert_eq!(dims("simple_spread", &[("N", "5")]).0, vec![30; 5]);
    assert_eq!(dims("simple_tag", &[]).0, vec![16, 16, 16, 14]);
    assert_eq!(dims("simple_adversary", &[]).0, vec![8, 10, 10]);
    assert_eq!(
        dims("simple_world_comm", &[]).0,
        vec![34, 34, 34, 34, 28, 28]
    );
    assert_eq!(
        dims("simple_reference", &[]).1,
        vec![Space::Discrete(50); 2]
    );
    assert_eq!(
        dims("simple_speaker_listener", &[]).1,
        vec![Space::Discrete(3), Space::Discrete(5)]
    );
    assert_eq!(
        dims("simple_crypto", &[("continuous_actions", "true")]).1,
        vec![
            Space::Box {
                low: 0.0,
                high: 1.0,
                dim: 4
            };
            3
        ]
    );
    let wc = dims("simple_world_comm", &[]).1;
    assert_eq!(wc[0], Space::Discrete(20));
    assert_eq!(wc[1], Space::Discrete(5));
    let names = Env::from_args("simple_world_comm", Flavour::Mpe2, &[])
        .unwrap()
        .agents()
        .to_vec();
    assert_eq!(
        names,
        [
            "leadadversary_0",
            "adversary_0",
            "adversary_1",
            "adversary_2",
            "agent_0",
            "agent_1"
        ]
    );
    let names = Env::from_args("simple_tag", Flavour::OpenAi, &[])
        .unwrap()
        .agents()
        .to_vec();
    assert_eq!(names, ["agent 0", "agent 1", "agent 2", "agent 3"]);
}

fn episode(env: &mut Env, seed: Option<u64>) -> Vec<f64> {
    let mut trace: Vec<f64> = env.reset(seed).concat().iter().map(|&x| x as f64).collect();
    for k in 0..25 {
        let out = env.step(&random_actions(env, k)).unwrap();
        trace.extend(out.rewards);
        trace.extend(out.observations.concat().iter().map(|&x| x as f64));
    }
    trace
}

#[test]
fn same_seed_same_episode_different_seed_different_episode() {
    for kind in ScenarioKind::ALL {
        let mut a = Env::new(EnvConfig::new(kind, Flavour::Mpe2)).unwrap();
        let mut b = Env::new(EnvConfig::new(kind, Flavour::Mpe2)).unwrap();
        let ea = episode(&mut a, Some(11));
        assert_eq!(ea, episode(&mut b, Some(11)), "{kind}");
        assert_ne!(ea, episode(&mut b, Some(12)), "{kind}");
        // Unseeded resets continue the stream: the same on both copies, different from the first.
        let na = episode(&mut a, None);
        episode(&mut b, Some(11));
        assert_eq!(na, episode(&mut b, None), "{kind}");
        assert_ne!(na, ea, "{kind}");
    }
}

#[test]
fn unknown_scenario_flavour_and_argument_are_named_with_the_valid_ones() {
    let e = Env::from_args("simple_sprad", Flavour::Mpe2, &[]).unwrap_err();
    assert!(
        e.to_string().contains("unknown scenario `simple_sprad`"),
        "{e}"
    );
    assert!(e.to_string().contains("simple_spread, simple_tag"), "{e}");
    let e = "gym".parse::<Flavour>().unwrap_err();
    assert_eq!(
        e.to_string(),
        "unknown flavour `gym`; valid flavours: mpe2, openai"
    );
    let e = Env::from_args("simple_spread", Flavour::Mpe2, &[("num_good", "2")]).unwrap_err();
    assert_eq!(
        e.to_string(),
        "simple_spread (mpe2) takes no argument `num_good`; valid arguments: N, local_ratio, terminate_on_success, curriculum, num_agent_neighbors, num_landmark_neighbors, radius, knn_mode, max_cycles, continuous_actions"
    );
    let e =
        Env::from_args("simple_spread", Flavour::OpenAi, &[("local_ratio", "0.5")]).unwrap_err();
    assert!(
        e.to_string().contains("valid arguments: N, max_cycles"),
        "{e}"
    );
    let e = Env::from_args("simple_spread", Flavour::Mpe2, &[("local_ratio", "1.5")]).unwrap_err();
    assert_eq!(
        e.to_string(),
        "bad value for `local_ratio`: 1.5 is out of range; valid: [0, 1]"
    );
    let e = Env::from_args("simple_tag", Flavour::Mpe2, &[("num_adversaries", "0")]).unwrap_err();
    assert!(
        e.to_string()
            .contains("`num_adversaries`: 0 is out of range; valid: 1..=1000"),
        "{e}"
    );
    let e = Env::from_args("simple_spread", Flavour::Mpe2, &[("N", "three")]).unwrap_err();
    assert_eq!(
        e.to_string(),
        "bad value for `N`: `three` is not a non-negative integer"
    );
    let e = Env::from_args("simple_spread", Flavour::Mpe2, &[("max_cycles", "0")]).unwrap_err();
    assert!(e.to_string().contains("max_cycles"), "{e}");
}

fn assert_unchanged(env: &Env, before: &mpe::WorldState) {
    assert_eq!(&env.get_state(), before, "a refused step changed the state");
}

#[test]
fn bad_actions_are_refused_and_change_nothing() {
    let mut env = Env::from_args("simple_spread", Flavour::Mpe2, &[]).unwrap();
    env.reset(Some(0));
    env.step(&random_actions(&env, 1)).unwrap();
    let before = env.get_state();
    let ok = random_actions(&env, 2);

    let e = env.step(&ok[..2]).unwrap_err();
    assert_eq!(
        e.to_string(),
        "expected 3 actions (one per agent: agent_0, agent_1, agent_2), got 2"
    );
    let mut bad = ok.clone();
    bad[2] = Action::Discrete(5);
    let e = env.step(&bad).unwrap_err();
    assert_eq!(e.to_string(), "action 5 for agent_2 is out of range: its action space is Discrete(5), valid indices 0..=4");
    bad[2] = Action::Continuous(vec![0.0; 5]);
    let e = env.step(&bad).unwrap_err();
    assert!(matches!(e, Error::WrongActionKind { .. }), "{e}");
    assert_unchanged(&env, &before);

    let mut env = Env::from_args(
        "simple_spread",
        Flavour::Mpe2,
        &[("continuous_actions", "true")],
    )
    .unwrap();
    env.reset(Some(0));
    let before = env.get_state();
    let mut acts = vec![0.5f32; 15];
    acts[7] = f32::NAN;
    let (mut obs, mut rew) = (vec![0.0; 54], vec![0.0; 3]);
    let e = env.step_flat(&acts, &mut obs, &mut rew).unwrap_err();
    assert_eq!(
        e.to_string(),
        "action for agent_1 has a non-finite value NaN at index 2; actions must be finite numbers"
    );
    acts[7] = f32::INFINITY;
    assert!(env.step_flat(&acts, &mut obs, &mut rew).is_err());
    let e = env.step_flat(&acts[..14], &mut obs, &mut rew).unwrap_err();
    assert_eq!(e.to_string(), "action buffer has length 14, expected 15");
    let e = env
        .step(&[
            Action::Continuous(vec![0.0; 4]),
            Action::Continuous(vec![0.0; 5]),
            Action::Continuous(vec![0.0; 5]),
        ])
        .unwrap_err();
    assert_eq!(e.to_string(), "action for agent_0 has length 4, expected 5 (its action space is Box(0, 1, (5,), float32))");
    assert_unchanged(&env, &before);
    let mut named = std::collections::HashMap::new();
    named.insert("agent_0".to_string(), Action::Continuous(vec![0.0; 5]));
    named.insert("agent_9".to_string(), Action::Continuous(vec![0.0; 5]));
    let e = env.step_named(&named).unwrap_err();
    assert!(
        e.to_string()
            .contains("unknown: [agent_9], missing: [agent_1, agent_2]"),
        "{e}"
    );
    assert_unchanged(&env, &before);
}

#[test]
fn out_of_range_continuous_actions_are_clipped_in_mpe2() {
    let mut a = Env::from_args(
        "simple_spread",
        Flavour::Mpe2,
        &[("continuous_actions", "true")],
    )
    .unwrap();
    let mut b = a.clone();
    a.reset(Some(5));
    b.reset(Some(5));
    let wild = vec![Action::Continuous(vec![-3.0, 7.0, -0.5, 0.25, 1.5]); 3];
    let tame = vec![Action::Continuous(vec![0.0, 1.0, 0.0, 0.25, 1.0]); 3];
    assert_eq!(a.step(&wild).unwrap(), b.step(&tame).unwrap());
}

#[test]
fn step_after_truncation_needs_reset() {
    let mut env = Env::from_args("simple_tag", Flavour::Mpe2, &[("max_cycles", "3")]).unwrap();
    env.reset(Some(1));
    for k in 0..3 {
        let out = env.step(&random_actions(&env, k)).unwrap();
        assert_eq!(out.truncations, vec![k == 2; 4]);
    }
    let e = env.step(&random_actions(&env, 3)).unwrap_err();
    assert_eq!(
        e.to_string(),
        "the episode has ended (step 3 of max_cycles 3); call reset() before step()"
    );
    env.reset(None);
    assert!(env.step(&random_actions(&env, 3)).is_ok());
    // The openai flavour has no step limit unless asked for one.
    let mut env = Env::from_args("simple_tag", Flavour::OpenAi, &[]).unwrap();
    env.reset(Some(1));
    for k in 0..60 {
        assert!(!env.step(&random_actions(&env, k)).unwrap().truncations[0]);
    }
}

#[test]
fn state_round_trips_and_bad_states_are_refused() {
    let mut env = Env::from_args(
        "simple_adversary",
        Flavour::Mpe2,
        &[("continuous_actions", "true")],
    )
    .unwrap();
    env.reset(Some(9));
    for k in 0..5 {
        env.step(&random_actions(&env, k)).unwrap();
    }
    let saved = env.get_state();
    let mut copy = Env::from_args(
        "simple_adversary",
        Flavour::Mpe2,
        &[("continuous_actions", "true")],
    )
    .unwrap();
    copy.set_state(&saved).unwrap();
    for k in 5..25 {
        assert_eq!(
            env.step(&random_actions(&env, k)).unwrap(),
            copy.step(&random_actions(&copy, k)).unwrap()
        );
    }
    assert_eq!(env.reset(None), copy.reset(None));
    let mut wrong = saved.clone();
    wrong.pos.pop();
    let e = copy.set_state(&wrong).unwrap_err();
    assert!(
        e.to_string()
            .contains("5 entities here, the state has 4 positions"),
        "{e}"
    );
    let mut wrong = saved.clone();
    wrong.goals.goal_landmark = Some(7);
    assert!(copy
        .set_state(&wrong)
        .unwrap_err()
        .to_string()
        .contains("goal_landmark in 0..2"));
    let mut wrong = saved;
    wrong.vel[0][1] = f64::NAN;
    assert!(copy.set_state(&wrong).is_err());
}

#[test]
fn indicators_count_collisions_captures_and_occupied_landmarks() {
    let mut env = Env::from_args("simple_spread", Flavour::OpenAi, &[]).unwrap();
    env.reset(Some(0));
    let mut s = env.get_state();
    // Agents 0 and 1 overlap (distance 0.2 < 0.3); agent 2 sits on landmark 0.
    s.pos = vec![
        [0.0, 0.0],
        [0.2, 0.0],
        [0.5, 0.5],
        [0.5, 0.55],
        [-0.8, 0.8],
        [0.8, -0.8],
    ];
    env.set_state(&s).unwrap();
    let ind = env.indicators();
    assert_eq!(ind.collisions, 1);
    assert_eq!(ind.occupied_landmarks, 1);
    let d = |a: [f64; 2], b: [f64; 2]| ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt();
    let want = d([0.5, 0.5], [0.5, 0.55]) + d([0.0, 0.0], [-0.8, 0.8]) + d([0.2, 0.0], [0.8, -0.8]);
    assert!((ind.min_dist - want).abs() < 1e-12);

    let mut env = Env::from_args("simple_tag", Flavour::Mpe2, &[]).unwrap();
    env.reset(Some(0));
    let mut s = env.get_state();
    s.pos[..4].copy_from_slice(&[[0.0, 0.0], [0.1, 0.0], [0.9, 0.9], [0.05, 0.05]]);
    env.set_state(&s).unwrap();
    let ind = env.indicators();
    assert_eq!(ind.captures, 2);
    assert!((ind.min_dist - (0.05f64 * 0.05 * 2.0).sqrt()).abs() < 1e-15);
}

#[test]
fn teams_follow_the_scenario_roles() {
    let adv = |name: &str| {
        let e = Env::from_args(name, Flavour::Mpe2, &[]).unwrap();
        (0..e.num_agents())
            .map(|i| e.is_adversary(i))
            .collect::<Vec<_>>()
    };
    assert_eq!(adv("simple_tag"), [true, true, true, false]);
    assert_eq!(adv("simple_adversary"), [true, false, false]);
    assert_eq!(
        adv("simple_world_comm"),
        [true, true, true, true, false, false]
    );
    assert_eq!(adv("simple_push"), [true, false]);
    assert_eq!(adv("simple_crypto"), [true, false, false]);
    assert_eq!(adv("simple_spread"), [false; 3]);
}

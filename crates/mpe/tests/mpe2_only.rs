//! collect_treasure, simple_formation and simple_line (mpe2 only): names, sizes, arguments,
//! termination, hidden state and drawing. Their dynamics are checked by the fixtures.

use mpe::{Action, Env, EnvConfig, Flavour, ScenarioKind, Space};

fn env(name: &str, args: &[(&str, &str)]) -> Env {
    Env::from_args(name, Flavour::Mpe2, args).unwrap()
}

fn err(name: &str, flavour: Flavour, args: &[(&str, &str)]) -> String {
    Env::from_args(name, flavour, args).unwrap_err().to_string()
}

#[test]
fn names_sizes_and_spaces_follow_mpe2() {
    let e = env("collect_treasure", &[]);
    let names: Vec<&str> = e.agents().iter().map(String::as_str).collect();
    assert_eq!(
        names,
        [
            "collector_0",
            "collector_1",
            "collector_2",
            "collector_3",
            "collector_4",
            "collector_5",
            "deposit_0",
            "deposit_1"
        ]
    );
    assert_eq!(e.obs_dims(), [86, 86, 86, 86, 86, 86, 84, 84]);
    assert_eq!(e.state().len(), 684);
    assert!((0..8).all(|i| *e.action_space(i) == Space::Discrete(5)));
    let e = env(
        "collect_treasure_v1",
        &[
            ("num_collectors", "3"),
            ("num_deposits", "3"),
            ("num_treasures", "4"),
        ],
    );
    // 4 + D + (C + D − 1)(4 + 2D) + L(2 + D), D less for deposits.
    assert_eq!(e.obs_dims(), [77, 77, 77, 74, 74, 74]);

    let e = env("simple_formation_v2", &[("continuous_actions", "true")]);
    assert_eq!(e.agents(), ["agent_0", "agent_1", "agent_2", "agent_3"]);
    assert_eq!(e.obs_dims(), [6; 4]);
    assert_eq!(
        *e.action_space(0),
        Space::Box {
            low: 0.0,
            high: 1.0,
            dim: 5
        }
    );
    assert_eq!(e.world().entities[4].name, "landmark_0");
    let e = env("simple_line_v2", &[("N", "7")]);
    assert_eq!(e.obs_dims(), [8; 7]);
    assert_eq!(e.world().entities[8].name, "landmark_1");
}

#[test]
fn there_is_no_openai_flavour_of_them() {
    for kind in [
        ScenarioKind::CollectTreasure,
        ScenarioKind::SimpleFormation,
        ScenarioKind::SimpleLine,
    ] {
        assert!(!kind.has_openai());
        let e = Env::new(EnvConfig::new(kind, Flavour::OpenAi)).unwrap_err();
        assert_eq!(
            e.to_string(),
            format!("{kind} has no openai flavour: the original openai/multiagent-particle-envs code has no such scenario (mpe2 added it); use the mpe2 flavour")
        );
    }
    assert!(ScenarioKind::SimpleSpread.has_openai());
}

#[test]
fn arguments_are_taken_at_every_value_mpe2_allows_or_refused_by_name() {
    let e = err("collect_treasure", Flavour::Mpe2, &[("N", "3")]);
    assert_eq!(
        e,
        "collect_treasure (mpe2) takes no argument `N`; valid arguments: num_collectors, num_deposits, num_treasures, num_agent_neighbors, num_landmark_neighbors, radius, knn_mode, benchmark_data, max_cycles, continuous_actions"
    );
    // Partial observability: every value mpe2 allows; benchmark data: its default only.
    let defaults = [
        ("num_agent_neighbors", "None"),
        ("num_landmark_neighbors", "null"),
        ("radius", "none"),
        ("knn_mode", "compact"),
        ("benchmark_data", "False"),
    ];
    env("collect_treasure", &defaults);
    env(
        "collect_treasure",
        &[
            ("num_agent_neighbors", "3"),
            ("num_landmark_neighbors", "9"),
            ("radius", "0.5"),
            ("knn_mode", "masked"),
        ],
    );
    for (key, value, why) in [
        (
            "num_agent_neighbors",
            "0",
            "`0` is not a positive integer or None",
        ),
        (
            "num_landmark_neighbors",
            "-1",
            "`-1` is not a positive integer or None",
        ),
        ("radius", "0", "`0` is not a positive finite number or None"),
        (
            "radius",
            "inf",
            "`inf` is not a positive finite number or None",
        ),
        (
            "radius",
            "NaN",
            "`NaN` is not a positive finite number or None",
        ),
        (
            "knn_mode",
            "knn",
            "`knn` is not a mode; valid: compact, masked",
        ),
    ] {
        let e = err("collect_treasure", Flavour::Mpe2, &[(key, value)]);
        assert_eq!(e, format!("bad value for `{key}`: {why}"));
    }
    for name in ["simple_spread", "simple_tag", "simple_world_comm"] {
        assert!(err(name, Flavour::OpenAi, &[("radius", "0.5")]).contains("takes no argument"));
    }
    assert!(
        err("simple_line", Flavour::Mpe2, &[("benchmark_data", "true")])
            .contains("`benchmark_data`: `true` is not supported")
    );
    let e = err("collect_treasure", Flavour::Mpe2, &[("num_deposits", "7")]);
    assert_eq!(e, "bad value for `num_deposits`: 7 is out of range; valid: 1..=6 (one colour per treasure type in mpe2's palette)");
    for key in ["num_collectors", "num_deposits", "num_treasures"] {
        assert!(err("collect_treasure", Flavour::Mpe2, &[(key, "0")]).contains("valid: 1..="));
    }
    env(
        "collect_treasure",
        &[("num_deposits", "6"), ("num_treasures", "1")],
    );
    for name in ["simple_formation", "simple_line"] {
        assert!(err(name, Flavour::Mpe2, &[("N", "0")]).contains("`N`: 0 is out of range"));
        env(name, &[("N", "1"), ("terminate_on_success", "True")]);
        assert!(err(name, Flavour::Mpe2, &[("terminate_on_success", "yes")])
            .contains("`terminate_on_success`: `yes` is not true or false"));
        assert!(err(name, Flavour::Mpe2, &[("knn_mode", "compact")]).contains("takes no argument"));
    }
    assert!(err("simple_formation_v1", Flavour::Mpe2, &[]).contains("unknown scenario"));
    // simple_spread and simple_tag take it in the mpe2 flavour only (the openai code has none).
    for name in ["simple_spread", "simple_tag"] {
        env(name, &[("terminate_on_success", "true")]);
        assert!(
            err(name, Flavour::OpenAi, &[("terminate_on_success", "true")])
                .contains("terminate_on_success")
        );
    }
}

/// Steps every agent toward its target position with continuous actions until the episode ends.
fn drive_to(env: &mut Env, targets: &[[f64; 2]], steps: usize) -> Vec<mpe::StepResult> {
    let mut out = Vec::new();
    for _ in 0..steps {
        let world = env.world();
        let actions: Vec<Action> = (0..env.num_agents())
            .map(|i| {
                let (p, v) = (world.pos[i], world.vel[i]);
                let f: Vec<f64> = (0..2)
                    .map(|k| (10.0 * (targets[i][k] - p[k]) - 5.0 * v[k]) / 5.0)
                    .collect();
                let c = |x: f64| x.clamp(0.0, 1.0) as f32;
                Action::Continuous(vec![0.0, c(-f[0]), c(f[0]), c(-f[1]), c(f[1])])
            })
            .collect();
        let r = env.step(&actions).unwrap();
        let ended = r.terminations[0] || r.truncations[0];
        out.push(r);
        if ended {
            break;
        }
    }
    out
}

#[test]
fn success_terminates_before_the_time_limit_and_on_it() {
    // One agent on a line: its only target is landmark 0.
    let args = [
        ("N", "1"),
        ("terminate_on_success", "true"),
        ("continuous_actions", "true"),
    ];
    let mut e = env("simple_line", &args);
    e.reset(Some(3));
    let target = [e.world().pos[1]];
    let run = drive_to(&mut e, &target, 60);
    let last = run.last().unwrap();
    assert!(last.terminations[0] && !last.truncations[0]);
    assert!(run[..run.len() - 1].iter().all(|r| !r.terminations[0]));
    assert!(last.rewards[0] > -0.05);
    assert_eq!(
        e.step(&[Action::Continuous(vec![0.0; 5])])
            .unwrap_err()
            .to_string(),
        format!("the episode has ended: the scenario's success condition held at step {} (terminate_on_success); call reset() before step()", run.len())
    );
    // With max_cycles at that very step, mpe2 1.2 reports a termination, not a truncation.
    let n = run.len().to_string();
    let mut e = env(
        "simple_line",
        &[args.as_slice(), &[("max_cycles", n.as_str())]].concat(),
    );
    e.reset(Some(3));
    let last = drive_to(&mut e, &target, 60).pop().unwrap();
    assert_eq!((last.terminations[0], last.truncations[0]), (true, false));
    // Without terminate_on_success the same success only truncates at the limit.
    let mut e = env(
        "simple_line",
        &[
            ("N", "1"),
            ("continuous_actions", "true"),
            ("max_cycles", &n),
        ],
    );
    e.reset(Some(3));
    let run2 = drive_to(&mut e, &target, 60);
    assert_eq!(run2.len(), run.len());
    let last = run2.last().unwrap();
    assert_eq!((last.terminations[0], last.truncations[0]), (false, true));
}

#[test]
fn pickups_deliveries_and_respawns_follow_the_hidden_state() {
    let mut e = env(
        "collect_treasure",
        &[
            ("num_collectors", "1"),
            ("num_deposits", "1"),
            ("num_treasures", "1"),
            ("continuous_actions", "true"),
        ],
    );
    e.reset(Some(0));
    // Collector 0 sits on treasure 0, far from deposit 0.
    let mut s = e.get_state();
    s.pos = vec![[0.5, 0.5], [-0.5, -0.5], [0.5, 0.5]];
    e.set_state(&s).unwrap();
    let still = vec![Action::Continuous(vec![0.0; 5]); 2];
    let r = e.step(&still).unwrap();
    let g = e.get_state().goals;
    assert_eq!(
        (g.holding.clone(), g.treasure_alive.clone()),
        (vec![Some(0)], vec![false])
    );
    assert_eq!(e.world().pos[2], [-999.0, -999.0]);
    assert_eq!(
        e.render_circles().len(),
        2,
        "a picked-up treasure is not drawn"
    );
    // +5 for the pickup, minus the shaping distance to the deposit.
    let d = (2.0f64 * 1.0 * 1.0).sqrt();
    assert_eq!(r.rewards[0], 0.0 - 0.1 * d + 5.0);
    assert_eq!(e.observations()[0][4], 1.0, "held type one-hot");
    assert_eq!(e.indicators().occupied_landmarks, 1);
    assert_eq!(e.indicators().captures, 1);
    // Next step: the treasure respawns somewhere in the arena.
    e.step(&still).unwrap();
    assert_eq!(e.get_state().goals.treasure_alive, [true]);
    assert!(e.world().pos[2].iter().all(|x| x.abs() < 0.95));
    assert_eq!(e.render_circles().len(), 3);
    // The collector reaches the deposit and delivers.
    let mut s = e.get_state();
    s.pos[1] = [0.5, 0.55];
    e.set_state(&s).unwrap();
    let r = e.step(&still).unwrap();
    assert_eq!(e.get_state().goals.holding, [None]);
    assert!(r.rewards[1] > 4.0, "the deposit shares the global +5");
    assert_eq!(e.world().entities[0].color, [0.85, 0.85, 0.85]);
}

#[test]
fn hidden_state_round_trips_and_bad_hidden_state_is_refused() {
    for (name, continuous) in [("collect_treasure", "true"), ("simple_line", "false")] {
        let mut a = env(name, &[("continuous_actions", continuous)]);
        a.reset(Some(5));
        let act = |k: usize, env: &Env| -> Vec<Action> {
            (0..env.num_agents())
                .map(|i| match env.action_space(i) {
                    Space::Discrete(n) => Action::Discrete((k + i) % n),
                    Space::Box { dim, .. } => Action::Continuous(
                        (0..*dim)
                            .map(|j| ((k * 3 + i + j) % 5) as f32 / 4.0)
                            .collect(),
                    ),
                })
                .collect()
        };
        for k in 0..12 {
            a.step(&act(k, &a)).unwrap();
        }
        let saved = a.get_state();
        let mut b = env(name, &[("continuous_actions", continuous)]);
        b.set_state(&saved).unwrap();
        for k in 12..25 {
            assert_eq!(a.step(&act(k, &a)).unwrap(), b.step(&act(k, &b)).unwrap());
        }
        assert_eq!(a.reset(None), b.reset(None));
        let mut wrong = saved.clone();
        wrong.goals = mpe::Goals::default();
        let e = b.set_state(&wrong).unwrap_err().to_string();
        assert!(e.contains(&format!("{name} needs")), "{e}");
    }
}

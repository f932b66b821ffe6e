//! mpe2's optional features beside the scenarios' own arguments: `curriculum` (simple_spread,
//! simple_tag) and the benchmark data. Their values against mpe2 itself are checked live by
//! python/tests/test_benchmark_curriculum.py; these check the Rust API's own promises.

use mpe::{Action, Benchmark, BenchmarkValue, Env, Flavour};

fn env(name: &str, args: &[(&str, &str)]) -> Env {
    Env::from_args(name, Flavour::Mpe2, args).unwrap()
}

/// All agents within 0.03 of each other, so that every pair collides (and keeps colliding for
/// a step).
fn stacked(e: &mut Env) {
    let mut s = e.get_state();
    let n = e.num_agents();
    for (k, p) in s.pos[..n].iter_mut().enumerate() {
        *p = [0.1 + 0.01 * k as f64, -0.2];
    }
    e.set_state(&s).unwrap();
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12
}

fn stay(e: &Env) -> Vec<Action> {
    vec![Action::Discrete(0); e.num_agents()]
}

#[test]
fn spread_curriculum_stage_0_drops_the_collision_penalty() {
    let mut staged = env("simple_spread", &[("curriculum", "true")]);
    let mut plain = env("simple_spread", &[]);
    assert_eq!(staged.curriculum_stage(), Some(0));
    for stage in [0, 1] {
        for e in [&mut staged, &mut plain] {
            e.reset(Some(4));
            stacked(e);
        }
        let a = staged.step(&stay(&staged)).unwrap().rewards;
        let b = plain.step(&stay(&plain)).unwrap().rewards;
        if stage == 0 {
            // Two other agents overlap each agent: −2 · local_ratio less.
            for (x, y) in a.iter().zip(&b) {
                assert!(close(*x, *y + 1.0), "{a:?} {b:?}");
            }
        } else {
            assert_eq!(a, b);
        }
        staged.set_curriculum_stage(stage + 1).unwrap();
    }
    // Clamped to the two stages, as mpe2 clamps; kept across resets.
    staged.set_curriculum_stage(-5).unwrap();
    assert_eq!(staged.curriculum_stage(), Some(0));
    staged.set_curriculum_stage(i64::MAX).unwrap();
    staged.reset(None);
    assert_eq!(staged.curriculum_stage(), Some(1));
}

#[test]
fn tag_curriculum_slows_the_prey_at_the_next_reset() {
    let mut e = env("simple_tag", &[("curriculum", "true")]);
    let prey = 3; // three adversaries, then the prey
    let speeds = |e: &Env| {
        let p = &e.world().entities[prey];
        (p.max_speed, p.accel)
    };
    e.reset(Some(0));
    assert_eq!(speeds(&e), (Some(1.3 * 0.5), Some(2.0)));
    e.set_curriculum_stage(1).unwrap();
    assert_eq!(
        speeds(&e),
        (Some(1.3 * 0.5), Some(2.0)),
        "changes at the reset"
    );
    e.reset(Some(0));
    assert_eq!(speeds(&e), (Some(1.3 * 0.75), Some(3.0)));
    e.set_curriculum_stage(7).unwrap();
    e.reset(Some(0));
    assert_eq!(e.curriculum_stage(), Some(2));
    assert_eq!(speeds(&e), (Some(1.3), Some(4.0)));
    // The adversaries keep theirs; without `curriculum` the stage changes nothing.
    assert_eq!(e.world().entities[0].max_speed, Some(1.0));
    let mut plain = env("simple_tag", &[]);
    plain.set_curriculum_stage(0).unwrap();
    plain.reset(Some(0));
    assert_eq!(speeds(&plain), (Some(1.3), Some(4.0)));
}

#[test]
fn curriculum_exists_where_mpe2_has_it() {
    let mut e = env("simple_adversary", &[]);
    assert_eq!(e.curriculum_stage(), None);
    let msg = e.set_curriculum_stage(1).unwrap_err().to_string();
    assert!(msg.contains("simple_adversary has no curriculum"), "{msg}");
    let msg = Env::from_args("simple_spread", Flavour::OpenAi, &[("curriculum", "true")])
        .unwrap_err()
        .to_string();
    assert!(msg.contains("takes no argument `curriculum`"), "{msg}");
}

#[test]
fn spread_benchmark_data_agrees_with_the_indicators() {
    let mut e = env("simple_spread", &[]);
    e.reset(Some(9));
    stacked(&mut e);
    e.step(&stay(&e)).unwrap();
    let ind = e.indicators();
    for i in 0..3 {
        let Benchmark::Tuple(v) = e.benchmark_data(i) else {
            panic!("spread's benchmark data is a tuple");
        };
        let [BenchmarkValue::Float(rew), BenchmarkValue::Int(collisions), BenchmarkValue::Float(min_dists), BenchmarkValue::Int(occupied)] =
            v[..]
        else {
            panic!("(rew, collisions, min_dists, occupied), got {v:?}");
        };
        assert_eq!(collisions, 2);
        assert_eq!(min_dists, ind.min_dist);
        assert_eq!(occupied, ind.occupied_landmarks as i64);
        assert!(close(rew, -min_dists - 2.0), "{rew} {min_dists}");
    }
    assert_eq!(env("simple_push", &[]).benchmark_data(0), Benchmark::Empty);
}

#[test]
fn benchmark_data_of_the_other_scenarios_has_mpe2s_shape() {
    let mut e = env("simple_tag", &[]);
    e.reset(Some(1));
    let mut s = e.get_state();
    s.pos[0] = s.pos[3]; // adversary 0 on the prey
    e.set_state(&s).unwrap();
    assert_eq!(
        e.benchmark_data(0),
        Benchmark::Value(BenchmarkValue::Int(1))
    );
    assert_eq!(
        e.benchmark_data(3),
        Benchmark::Value(BenchmarkValue::Int(0))
    );
    let mut e = env("collect_treasure", &[]);
    e.reset(Some(1));
    assert_eq!(
        e.benchmark_data(0),
        Benchmark::Tuple(vec![BenchmarkValue::Null, BenchmarkValue::Int(6)])
    );
    assert_eq!(
        e.benchmark_data(6),
        Benchmark::Tuple(vec![BenchmarkValue::Int(0), BenchmarkValue::Int(6)])
    );
    let mut e = env("simple_adversary", &[]);
    e.reset(Some(1));
    assert!(matches!(
        e.benchmark_data(0),
        Benchmark::Value(BenchmarkValue::Float(_))
    ));
    assert!(matches!(e.benchmark_data(1), Benchmark::Tuple(v) if v.len() == 3));
    let mut e = env("simple_crypto", &[]);
    e.reset(Some(1));
    let Benchmark::Tuple(v) = e.benchmark_data(2) else {
        panic!("crypto's benchmark data is a tuple");
    };
    assert_eq!(v[0], BenchmarkValue::Array(vec![0.0; 4]));
    assert!(matches!(&v[1], BenchmarkValue::Array(c) if c.iter().sum::<f64>() == 1.0));
}

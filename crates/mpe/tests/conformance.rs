//! Every vendored fixture must replay exactly: mpe2 from seeds, openai from injected resets.

use std::path::Path;

fn replay_all(dir: &str, min_cases: usize) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests")
        .join(dir);
    let reports = mpe::conformance::replay_dir(&dir).expect("fixture directory");
    assert!(
        reports.len() >= min_cases,
        "only {} cases in {}",
        reports.len(),
        dir.display()
    );
    let failures: Vec<String> = reports
        .iter()
        .filter_map(|r| r.mismatch.as_ref().map(|m| format!("{}: {m}", r.case_id)))
        .collect();
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n{}",
        failures.len(),
        reports.len(),
        failures.join("\n")
    );
    assert!(reports.iter().all(|r| r.steps > 0));
}

#[test]
fn mpe2_fixtures_replay_exactly() {
    replay_all("fixtures-mpe2", 68);
}

#[test]
fn openai_fixtures_replay_exactly() {
    replay_all("fixtures-openai", 12);
}

/// The replay really compares: a case with one state value moved by one ulp fails, and says where.
#[test]
fn a_tampered_fixture_fails_with_its_first_mismatch() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures-mpe2");
    let text = std::fs::read_to_string(dir.join("simple_tag__cont__s0.json")).unwrap();
    let mut case: serde_json::Value = serde_json::from_str(&text).unwrap();
    let x = &mut case["episodes"][0]["steps"][9]["state"]["p_vel"][3][1];
    let v = x.as_f64().unwrap();
    *x = serde_json::json!(f64::from_bits(v.to_bits() + 1));
    let (_, result) = mpe::conformance::replay_case(&case);
    let err = result.unwrap_err();
    assert!(err.contains("episode 0 step 10 p_vel[3]"), "{err}");

    let mut case: serde_json::Value = serde_json::from_str(&text).unwrap();
    let r = &mut case["episodes"][0]["steps"][20]["rewards"][3];
    *r = serde_json::json!(r.as_f64().unwrap() + 1e-9);
    let err = mpe::conformance::replay_case(&case).1.unwrap_err();
    assert!(err.contains("step 21: reward of agent_0"), "{err}");
}

//! Every vendored fixture must replay exactly: mpe2 from seeds, openai from injected resets.

use std::path::Path;

/// Cases of the vendored mpe2 set (every one passes but the one a test breaks).
const MPE2_CASES: usize = 88;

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
    replay_all("fixtures-mpe2", MPE2_CASES);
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

/// A copy of a vendored fixture directory in a temporary directory, removed when dropped.
struct FixtureCopy(std::path::PathBuf);

impl FixtureCopy {
    fn of(set: &str, tag: &str) -> FixtureCopy {
        let src = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests")
            .join(set);
        let dir = std::env::temp_dir().join(format!("mpe-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        for entry in std::fs::read_dir(src).unwrap() {
            let path = entry.unwrap().path();
            std::fs::copy(&path, dir.join(path.file_name().unwrap())).unwrap();
        }
        FixtureCopy(dir)
    }

    /// Rewrites one file's JSON.
    fn edit(&self, file: &str, change: impl FnOnce(&mut serde_json::Value)) {
        let path = self.0.join(file);
        let mut v: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        change(&mut v);
        std::fs::write(&path, serde_json::to_string(&v).unwrap()).unwrap();
    }

    /// Every case's id and mismatch, and the number that passed.
    fn outcome(&self) -> (Vec<(String, String)>, usize) {
        let reports = mpe::conformance::replay_dir(&self.0).expect("fixture directory");
        let passed = reports.iter().filter(|r| r.passed()).count();
        let failed = reports
            .into_iter()
            .filter_map(|r| r.mismatch.map(|m| (r.case_id, m)))
            .collect();
        (failed, passed)
    }
}

impl Drop for FixtureCopy {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

fn only_failure(copy: &FixtureCopy, case_id: &str, passed: usize) -> String {
    let (failed, n) = copy.outcome();
    assert_eq!(failed.len(), 1, "{failed:?}");
    assert_eq!(failed[0].0, case_id);
    assert_eq!(n, passed);
    failed[0].1.clone()
}

/// A case file of another format is replayed and fails, instead of being skipped.
#[test]
fn a_case_of_an_unknown_format_fails() {
    let copy = FixtureCopy::of("fixtures-mpe2", "unknown-format");
    let path = copy.0.join("simple__cont__s0.json");
    let text = std::fs::read_to_string(&path).unwrap();
    std::fs::write(&path, text.replace("mpe-fixture/1", "mpe-fixture/9")).unwrap();
    let m = only_failure(&copy, "simple__cont__s0", MPE2_CASES - 1);
    assert!(
        m.contains("unknown format `mpe-fixture/9`; this version reads `mpe-fixture/1`"),
        "{m}"
    );
    copy.edit("simple__cont__s1.json", |v| {
        v.as_object_mut().unwrap().remove("format");
    });
    let (failed, _) = copy.outcome();
    let m = &failed.iter().find(|f| f.0 == "simple__cont__s1").unwrap().1;
    assert!(
        m.contains("no `format` field; expected `mpe-fixture/1`"),
        "{m}"
    );
}

/// A case with no episodes checks nothing: a failure, whether or not the index agrees.
#[test]
fn a_case_without_episodes_fails() {
    let copy = FixtureCopy::of("fixtures-openai", "no-episodes");
    let file = "simple_spread__N2__vec__simplex__s0.json";
    copy.edit(file, |v| v["episodes"] = serde_json::json!([]));
    let id = "simple_spread__N2__vec__simplex__s0";
    let m = only_failure(&copy, id, 20);
    assert!(
        m.contains("the file has 0 episode(s) of [] steps; index.json lists 1 of 50 steps"),
        "{m}"
    );
    copy.edit("index.json", |v| {
        for case in v["cases"].as_array_mut().unwrap() {
            if case["file"] == file {
                case["episodes"] = serde_json::json!(0);
            }
        }
    });
    let m = only_failure(&copy, id, 20);
    assert!(
        m.contains("`episodes` is empty: the case checks nothing"),
        "{m}"
    );
    let (_, result) = mpe::conformance::replay_case(&serde_json::json!({
        "format": "mpe-fixture/1", "scenario": "simple", "agents": ["agent_0"], "episodes": []
    }));
    assert!(result.unwrap_err().contains("checks nothing"));
}

/// A case cut short (its last steps removed) no longer matches its index entry.
#[test]
fn a_case_with_fewer_steps_than_listed_fails() {
    let copy = FixtureCopy::of("fixtures-mpe2", "short-case");
    copy.edit("simple_tag__disc__s2.json", |v| {
        v["episodes"][0]["steps"]
            .as_array_mut()
            .unwrap()
            .truncate(3)
    });
    let m = only_failure(&copy, "simple_tag__disc__s2", MPE2_CASES - 1);
    assert!(
        m.contains("the file has 1 episode(s) of [3] steps; index.json lists 1 of 50 steps"),
        "{m}"
    );
}

/// A fixture that index.json lists but that is gone or unreadable fails; one that the index does
/// not list fails too; the RNG vector file is not a case.
#[test]
fn missing_unreadable_and_unlisted_cases_fail() {
    let copy = FixtureCopy::of("fixtures-mpe2", "missing-case");
    std::fs::remove_file(copy.0.join("simple_push__cont__s0.json")).unwrap();
    let m = only_failure(&copy, "simple_push__cont__s0", MPE2_CASES - 1);
    assert!(
        m.starts_with("listed in index.json, but cannot read ")
            && m.contains("simple_push__cont__s0.json"),
        "{m}"
    );
    std::fs::write(copy.0.join("simple_push__cont__s0.json"), "{\"format\": ").unwrap();
    let m = only_failure(&copy, "simple_push__cont__s0", MPE2_CASES - 1);
    assert!(m.contains("is not valid JSON"), "{m}");

    let copy = FixtureCopy::of("fixtures-mpe2", "unlisted-case");
    std::fs::copy(
        copy.0.join("simple__cont__s0.json"),
        copy.0.join("extra.json"),
    )
    .unwrap();
    let m = only_failure(&copy, "simple__cont__s0", MPE2_CASES);
    assert!(
        m.contains("a case file that index.json does not list"),
        "{m}"
    );
}

/// The index is where the cases come from: without it (or with a broken one) the directory is
/// refused; an entry naming a file outside the directory, or a file twice, is a failure.
#[test]
fn the_index_lists_the_cases() {
    let copy = FixtureCopy::of("fixtures-openai", "bad-index");
    copy.edit("index.json", |v| {
        let cases = v["cases"].as_array_mut().unwrap();
        cases[1]["file"] = serde_json::json!("../simple_tag__vec__dirichlet__s0.json");
        let again = cases[2].clone();
        cases.push(again);
    });
    let (failed, passed) = copy.outcome();
    assert_eq!(passed, 20, "{failed:?}");
    let ids: Vec<&str> = failed.iter().map(|f| f.0.as_str()).collect();
    assert_eq!(
        ids,
        [
            "simple_spread__vec__simplex__s1",
            "simple_tag__vec__dirichlet__s0",
            "simple_spread__vec__simplex__s1"
        ]
    );
    assert!(failed[0]
        .1
        .contains("`file` must name a case file in the directory, got `../"));
    assert!(failed[1]
        .1
        .contains("lists simple_tag__vec__dirichlet__s0.json twice"));
    // Its file, no longer listed, is a case the index forgot.
    assert!(failed[2].1.contains("does not list"));

    copy.edit("index.json", |v| v["cases"] = serde_json::json!([]));
    let e = mpe::conformance::replay_dir(&copy.0).unwrap_err();
    assert!(e.ends_with("index.json lists no cases"), "{e}");
    copy.edit("index.json", |v| {
        v["format"] = serde_json::json!("mpe-fixture/2")
    });
    let e = mpe::conformance::replay_dir(&copy.0).unwrap_err();
    assert!(e.contains("unknown format `mpe-fixture/2`"), "{e}");
    std::fs::remove_file(copy.0.join("index.json")).unwrap();
    let e = mpe::conformance::replay_dir(&copy.0).unwrap_err();
    assert!(
        e.contains("cannot read")
            && e.contains("a fixture directory lists its cases in index.json"),
        "{e}"
    );
}

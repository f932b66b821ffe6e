//! The `pcmarl mpe` and `pcmarl bench env` commands, run as a user runs them.

mod common;

use common::*;
use std::path::Path;

fn fixtures(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../mpe/tests")
        .join(name)
        .display()
        .to_string()
}

#[test]
fn verify_passes_every_vendored_fixture_and_ends_with_the_count() {
    let (code, out, _) = pcmarl(&["mpe", "verify", &fixtures("fixtures-mpe2")]);
    assert_eq!(code, 0, "{out}");
    assert_eq!(out.lines().last().unwrap(), "88 passed, 0 failed");
    let (code, out, _) = pcmarl(&["mpe", "verify", &fixtures("fixtures-openai")]);
    assert_eq!(code, 0, "{out}");
    assert_eq!(out.lines().last().unwrap(), "21 passed, 0 failed");
}

#[test]
fn verify_reports_a_failing_case_and_exits_non_zero() {
    let dir = std::env::temp_dir().join(format!("pcmarl-verify-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(fixture_case()).unwrap().replacen(
        "\"reset_seed\":0",
        "\"reset_seed\":1",
        1,
    );
    two_case_fixture(&dir, text.as_bytes());
    let (code, out, _) = pcmarl(&["mpe", "verify", dir.to_str().unwrap()]);
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(code, 1, "{out}");
    assert!(
        out.contains("FAIL  simple__cont__s0 (b.json): episode 0 reset p_pos[0]"),
        "{out}"
    );
    assert_eq!(out.lines().last().unwrap(), "1 passed, 1 failed");
}

/// The probe's broken directory: one case of another format among the vendored ones fails.
#[test]
fn verify_fails_a_case_of_an_unknown_format() {
    let dir = std::env::temp_dir().join(format!("pcmarl-verify-format-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for entry in std::fs::read_dir(fixtures("fixtures-mpe2")).unwrap() {
        let path = entry.unwrap().path();
        std::fs::copy(&path, dir.join(path.file_name().unwrap())).unwrap();
    }
    let case = dir.join("simple__cont__s0.json");
    let text = std::fs::read_to_string(&case).unwrap();
    std::fs::write(&case, text.replace("mpe-fixture/1", "mpe-fixture/9")).unwrap();
    let (code, out, _) = pcmarl(&["mpe", "verify", dir.to_str().unwrap()]);
    std::fs::remove_dir_all(&dir).unwrap();
    assert_eq!(code, 1, "{out}");
    assert!(
        out.contains(
            "FAIL  simple__cont__s0 (simple__cont__s0.json): unknown format `mpe-fixture/9`"
        ),
        "{out}"
    );
    assert_eq!(out.lines().last().unwrap(), "87 passed, 1 failed");
}

#[test]
fn bad_input_gives_a_message_not_a_backtrace() {
    let (code, _, err) = pcmarl(&["mpe", "info", "--scenario", "simple_sprad"]);
    assert_eq!(code, 2);
    assert!(
        err.starts_with(
            "error: unknown scenario `simple_sprad`; valid scenarios: collect_treasure, simple,"
        ),
        "{err}"
    );
    let (code, _, err) = pcmarl(&["mpe", "verify", "/no/such/dir"]);
    assert_eq!(code, 2);
    assert!(err.contains("cannot read directory /no/such/dir"), "{err}");
    let (code, _, err) = pcmarl(&[
        "bench",
        "env",
        "--flavour",
        "openai",
        "--mode",
        "discrete",
        "--seconds",
        "0.1",
    ]);
    assert_eq!(code, 2);
    assert!(
        err.contains("openai flavour takes action vectors only"),
        "{err}"
    );
    assert!(!err.contains("panicked"));
}

#[test]
fn bench_env_ends_with_steps_per_sec_and_render_writes_a_gif() {
    let (code, out, err) = pcmarl(&["bench", "env", "--seconds", "0.2", "--threads", "2"]);
    assert_eq!(code, 0, "{err}");
    let last = out.lines().last().unwrap();
    let rate: f64 = last
        .strip_prefix("steps_per_sec: ")
        .unwrap()
        .parse()
        .unwrap();
    assert!(rate > 0.0);
    let dir = std::env::temp_dir().join(format!("pcmarl-render-{}", std::process::id()));
    let gif = dir.join("ep.gif");
    let pngs = dir.join("frames");
    std::fs::create_dir_all(&dir).unwrap();
    let (code, _, err) = pcmarl(&[
        "mpe",
        "render",
        "--scenario",
        "simple_tag",
        "--steps",
        "5",
        "--size",
        "120",
        "--out",
        gif.to_str().unwrap(),
        "--png-dir",
        pngs.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(std::fs::metadata(&gif).unwrap().len() > 0);
    assert_eq!(std::fs::read_dir(&pngs).unwrap().count(), 6);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_closed_output_pipe_ends_the_program_quietly() {
    use std::process::{Command, Stdio};
    let mut child = Command::new(env!("CARGO_BIN_EXE_pcmarl"))
        .args(["mpe", "verify", &fixtures("fixtures-mpe2")])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Close the reading end before the program prints anything: its first line hits a broken pipe.
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("panicked"), "{err}");
}

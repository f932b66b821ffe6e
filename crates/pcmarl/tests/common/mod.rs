//! Helpers shared by the command-line tests.

use std::process::Command;

/// Runs `pcmarl` with `args`; returns the exit code, stdout and stderr.
pub fn pcmarl(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_pcmarl"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A fresh, empty scratch directory for one test.
#[allow(dead_code)]
pub fn scratch(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("pcmarl-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A small but real run: MADDPG-2PC on simple_spread, small batch and buffer.
#[allow(dead_code)]
pub const SMALL: &[&str] = &[
    "train",
    "--quiet",
    "--critics",
    "2",
    "--batch",
    "32",
    "--buffer",
    "4000",
    "--hidden",
    "32,32",
    "--checkpoint-every",
    "40",
];

/// The arguments of a [`SMALL`] run of `episodes` episodes into `dir`.
#[allow(dead_code)]
pub fn small_args(dir: &std::path::Path, episodes: usize) -> Vec<String> {
    let mut args: Vec<String> = SMALL.iter().map(|s| s.to_string()).collect();
    args.extend([
        "--episodes".into(),
        episodes.to_string(),
        "--out".into(),
        dir.display().to_string(),
    ]);
    args
}

/// Trains a [`SMALL`] run of `episodes` episodes into `dir`.
#[allow(dead_code)]
pub fn train_small(dir: &std::path::Path, episodes: usize) -> (i32, String, String) {
    let args = small_args(dir, episodes);
    pcmarl(&args.iter().map(String::as_str).collect::<Vec<_>>())
}

/// The vendored fixture case `simple__cont__s0` (mpe2, one episode of 50 steps).
#[allow(dead_code)]
pub fn fixture_case() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../mpe/tests/fixtures-mpe2/simple__cont__s0.json")
}

/// Makes `dir` a fixture directory of two cases listed in its index.json: `a.json`, a copy of
/// [`fixture_case`], and `b.json` holding `b` (a changed copy).
#[allow(dead_code)]
pub fn two_case_fixture(dir: &std::path::Path, b: &[u8]) {
    std::fs::copy(fixture_case(), dir.join("a.json")).unwrap();
    std::fs::write(dir.join("b.json"), b).unwrap();
    let entry = |file: &str| {
        format!(
            r#"{{"case_id": "simple__cont__s0", "file": "{file}", "episodes": 1, "steps_per_episode": 50}}"#
        )
    };
    let index = format!(
        r#"{{"format": "mpe-fixture/1", "cases": [{}, {}]}}"#,
        entry("a.json"),
        entry("b.json")
    );
    std::fs::write(dir.join("index.json"), index).unwrap();
}

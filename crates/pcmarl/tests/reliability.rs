//! Runs that cannot lose or corrupt data, tried as a hostile user would: two writers on one
//! run, signals and kills at random moments, corrupt checkpoints, finished and half-finished
//! runs resumed, sizes that do not fit, broken fixtures, a full disk.

mod common;

use common::*;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn spawn_small(dir: &Path, episodes: usize) -> Child {
    Command::new(env!("CARGO_BIN_EXE_pcmarl"))
        .args(small_args(dir, episodes))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn wait_for(path: &Path, child: &mut Child) {
    while !path.exists() && child.try_wait().unwrap().is_none() {
        std::thread::sleep(Duration::from_millis(1));
    }
}

fn signal(child: &Child, sig: i32) {
    let status = Command::new("kill")
        .arg(format!("-{sig}"))
        .arg(child.id().to_string())
        .status()
        .unwrap();
    assert!(status.success());
}

fn same_files(a: &Path, b: &Path, what: &str) {
    for f in ["episodes.csv", "checkpoint.safetensors"] {
        let (x, y) = (
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
        );
        assert!(x == y, "{f} differs from the uninterrupted run ({what})");
    }
}

fn final_return(dir: &Path) -> f64 {
    let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["final_return_all"].as_f64().unwrap()
}

#[test]
fn sigterm_and_sigint_checkpoint_and_resume_to_identical_results() {
    let root = scratch("signals");
    let reference = root.join("reference");
    let t = Instant::now();
    let (code, _, err) = train_small(&reference, 900);
    assert_eq!(code, 0, "{err}");
    let full = t.elapsed();
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .subsec_nanos() as f64
        / 1e9;
    for (k, (sig, frac)) in [
        (15, 0.1 + 0.6 * nanos),
        (2, 0.1 + 0.6 * (1.0 - nanos)),
        (9, 0.05 + 0.8 * nanos),
    ]
    .into_iter()
    .enumerate()
    {
        let dir = root.join(format!("signalled{k}"));
        let mut child = spawn_small(&dir, 900);
        wait_for(&dir.join("config.toml"), &mut child);
        let at = full.mul_f64(frac);
        std::thread::sleep(at);
        signal(&child, sig);
        let out = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        if sig != 9 && out.status.code() != Some(0) {
            assert_eq!(out.status.code(), Some(128 + sig), "{err}");
            assert!(
                err.contains("Continue with: pcmarl train --resume"),
                "{err}"
            );
        }
        let (code, _, err) = pcmarl(&["train", "--quiet", "--resume", dir.to_str().unwrap()]);
        assert_eq!(code, 0, "resume after signal {sig} failed: {err}");
        same_files(
            &reference,
            &dir,
            &format!("signal {sig} after {at:?} of {full:?}"),
        );
        // The summary covers the last 100 episodes of the whole run, not only those since the
        // resume.
        assert_eq!(final_return(&reference), final_return(&dir));
    }
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn a_second_signal_ends_the_process_at_once() {
    let root = scratch("double-signal");
    let dir = root.join("run");
    let mut child = spawn_small(&dir, 100_000);
    wait_for(&dir.join("config.toml"), &mut child);
    std::thread::sleep(Duration::from_millis(300));
    signal(&child, 2);
    signal(&child, 2);
    let t = Instant::now();
    let status = child.wait().unwrap();
    assert!(t.elapsed() < Duration::from_secs(20));
    assert_eq!(status.code(), Some(130));
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn a_second_writer_is_refused_with_the_holders_pid() {
    let root = scratch("two-writers");
    let dir = root.join("run");
    let mut first = spawn_small(&dir, 100_000);
    wait_for(&dir.join("config.toml"), &mut first);
    let (code, _, err) = pcmarl(&["train", "--quiet", "--resume", dir.to_str().unwrap()]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains(&format!("pid {}", first.id())), "{err}");
    assert!(err.contains("one writer at a time"), "{err}");
    let (code, _, err) = train_small(&dir, 10);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("in use by another pcmarl process"), "{err}");
    first.kill().unwrap();
    first.wait().unwrap();
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn finished_runs_resume_as_a_no_op_and_stale_temporaries_are_removed() {
    let root = scratch("finished");
    let dir = root.join("run");
    let (code, _, err) = train_small(&dir, 50);
    assert_eq!(code, 0, "{err}");
    let summary = std::fs::read(dir.join("summary.json")).unwrap();
    let stale = dir.join(".checkpoint.safetensors.tmp");
    std::fs::write(&stale, vec![0u8; 1 << 20]).unwrap();
    let (code, out, err) = pcmarl(&["train", "--quiet", "--resume", dir.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("already finished (50 episodes)"), "{out}");
    assert_eq!(std::fs::read(dir.join("summary.json")).unwrap(), summary);
    assert!(!stale.exists(), "the stale temporary file was left");
    // A kill between the last checkpoint and the summary: the summary is rebuilt from the CSV.
    std::fs::remove_file(dir.join("summary.json")).unwrap();
    let (code, _, err) = pcmarl(&["train", "--quiet", "--resume", dir.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    let before: serde_json::Value = serde_json::from_slice(&summary).unwrap();
    assert_eq!(
        final_return(&dir),
        before["final_return_all"].as_f64().unwrap()
    );
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn corrupt_checkpoints_are_refused_by_resume_eval_and_render() {
    let root = scratch("corrupt");
    let dir = root.join("run");
    let (code, _, err) = train_small(&dir, 50);
    assert_eq!(code, 0, "{err}");
    let path = dir.join("checkpoint.safetensors");
    let mut bytes = std::fs::read(&path).unwrap();
    let mid = bytes.len() / 2;
    bytes[mid] ^= 0x40;
    bytes[mid + 1000] ^= 0x01;
    std::fs::write(&path, &bytes).unwrap();
    std::fs::remove_file(dir.join("summary.json")).unwrap();
    let d = dir.to_str().unwrap();
    let gif = root.join("x.gif");
    for args in [
        vec!["train", "--quiet", "--resume", d],
        vec!["eval", d, "--episodes", "2"],
        vec!["render", d, "--out", gif.to_str().unwrap()],
    ] {
        let (code, _, err) = pcmarl(&args);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains("do not match its digest"), "{args:?}: {err}");
        assert!(err.contains("checkpoint.safetensors"), "{args:?}: {err}");
    }
    std::fs::remove_dir_all(&root).unwrap();
}

/// A log whose checkpoint is gone is trained again from episode 0, and says so: training is
/// deterministic, so the rebuilt log and checkpoint are the bytes that were there.
#[test]
fn a_log_without_its_checkpoint_trains_again_to_the_same_bytes() {
    let root = scratch("no-checkpoint");
    let dir = root.join("run");
    let (code, _, err) = train_small(&dir, 50);
    assert_eq!(code, 0, "{err}");
    let log = std::fs::read(dir.join("episodes.csv")).unwrap();
    let ckpt = std::fs::read(dir.join("checkpoint.safetensors")).unwrap();
    std::fs::remove_file(dir.join("checkpoint.safetensors")).unwrap();
    std::fs::remove_file(dir.join("summary.json")).unwrap();
    let (code, _, err) = pcmarl(&["train", "--quiet", "--resume", dir.to_str().unwrap()]);
    assert_eq!(code, 0, "{err}");
    assert!(
        err.contains("50 logged episodes but no checkpoint yet; training it again from episode 0"),
        "{err}"
    );
    assert!(std::fs::read(dir.join("episodes.csv")).unwrap() == log);
    assert!(std::fs::read(dir.join("checkpoint.safetensors")).unwrap() == ckpt);
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn sizes_that_do_not_fit_are_errors_not_aborts_and_failed_starts_leave_nothing() {
    let root = scratch("sizes");
    let cases: Vec<Vec<&str>> = vec![
        vec!["--hidden", "100000,100000"],
        vec!["--buffer", "100000000000"],
        vec!["--agents", "1000"],
        vec![
            "--scenario",
            "simple_tag",
            "--arg",
            "num_obstacles=1000",
            "--agents",
            "1000",
        ],
        vec!["--batch", "1024", "--buffer", "20000"],
    ];
    for extra in cases {
        let dir = root.join("run");
        let mut args = vec!["train", "--quiet", "--out", dir.to_str().unwrap()];
        args.extend(&extra);
        let (code, _, err) = pcmarl(&args);
        assert_eq!(code, 2, "{extra:?}: {err}");
        assert!(
            err.starts_with("error: --") || err.starts_with("error: the run needs about"),
            "{extra:?}: {err}"
        );
        assert!(!dir.exists(), "{extra:?} left {} behind", dir.display());
    }
    let (code, _, err) = pcmarl(&["mpe", "render", "--size", "100000"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--size"), "{err}");
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn output_to_a_full_device_is_an_error_and_files_come_before_printing() {
    if !Path::new("/dev/full").exists() {
        eprintln!("SKIPPED: no /dev/full on this machine");
        return;
    }
    let root = scratch("dev-full");
    let dir = root.join("run");
    let (code, _, err) = train_small(&dir, 30);
    assert_eq!(code, 0, "{err}");
    let out = Command::new(env!("CARGO_BIN_EXE_pcmarl"))
        .args(["eval", dir.to_str().unwrap(), "--episodes", "3"])
        .stdout(std::fs::File::create("/dev/full").unwrap())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("cannot write to standard output"), "{err}");
    // The files were written before anything was printed.
    assert!(dir.join("eval.csv").exists() && dir.join("eval.json").exists());
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn a_truncated_fixture_is_a_failure() {
    let dir = scratch("truncated-fixture");
    let text = std::fs::read(fixture_case()).unwrap();
    two_case_fixture(&dir, &text[..text.len() / 2]);
    let (code, out, _) = pcmarl(&["mpe", "verify", dir.to_str().unwrap()]);
    assert_eq!(code, 1, "{out}");
    assert!(out.contains("b.json"), "{out}");
    assert_eq!(out.lines().last().unwrap(), "1 passed, 1 failed");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A filesystem of `size` made for the test (tmpfs, as root), or `None` where the machine does
/// not allow it.
fn small_filesystem(dir: &Path, size: &str) -> Option<()> {
    std::fs::create_dir_all(dir).unwrap();
    let ok = Command::new("mount")
        .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
        .arg(dir)
        .stderr(Stdio::null())
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    ok.then_some(())
}

#[test]
fn a_full_disk_stops_the_run_with_a_message_and_keeps_the_previous_checkpoint() {
    let root = scratch("disk-full");
    let mount = root.join("fs");
    if small_filesystem(&mount, "3m").is_none() {
        eprintln!(
            "SKIPPED: cannot mount a small tmpfs here (needs root); the disk-full test did not run"
        );
        return;
    }
    let dir = mount.join("run");
    let (code, _, err) = train_small(&dir, 200);
    let listing: Vec<String> = std::fs::read_dir(&dir)
        .map(|d| {
            d.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .collect()
        })
        .unwrap_or_default();
    let copy = root.join("kept");
    std::fs::create_dir_all(&copy).unwrap();
    let kept = dir.join("checkpoint.safetensors");
    let have_kept = kept.exists();
    if have_kept {
        std::fs::copy(&kept, copy.join("checkpoint.safetensors")).unwrap();
    }
    let _ = Command::new("umount").arg(&mount).status();
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("No space left on device"), "{err}");
    assert!(!listing.iter().any(|f| f.ends_with(".tmp")), "{listing:?}");
    assert!(have_kept, "the previous checkpoint is gone: {listing:?}");
    let (code, _, err) = pcmarl(&["eval", copy.to_str().unwrap(), "--episodes", "1"]);
    assert_eq!(code, 0, "the kept checkpoint does not load: {err}");
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn a_report_refuses_non_finite_returns_with_the_file_and_line() {
    let root = scratch("report-nan");
    let run = root.join("runs/r1");
    std::fs::create_dir_all(&run).unwrap();
    std::fs::write(
        run.join("config.toml"),
        "scenario = \"simple_spread\"\nlabel = \"MADDPG\"\nseed = 1\nepisodes = 3\n",
    )
    .unwrap();
    std::fs::write(
        run.join("episodes.csv"),
        "episode,return_all,collisions,occupied_landmarks,captures,min_dist\n0,-1,0,0,0,0\n1,NaN,0,0,0,0\n2,-2,0,0,0,0\n",
    )
    .unwrap();
    let (code, _, err) = pcmarl(&[
        "report",
        root.join("runs").to_str().unwrap(),
        "--out",
        root.join("out").to_str().unwrap(),
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("episodes.csv, line 3"), "{err}");
    assert!(err.contains("not a finite number"), "{err}");
    std::fs::remove_dir_all(&root).unwrap();
}

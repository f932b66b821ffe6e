//! The second hostile probe's defects in run directories, grids and the command line
//! (`shared/reliability/defects.md` of 2026-12-21), each as it was reproduced: a foreign
//! directory given to `--out`, a lock file removed under a running run, a run killed before its
//! first checkpoint, a log that does not belong to its checkpoint, a FIFO for a checkpoint,
//! hostile experiment files and Slurm values, a hanging `sbatch`, SIGHUP.

mod common;

use common::*;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn spawn(args: &[String]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_pcmarl"))
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

fn rows(dir: &Path) -> usize {
    std::fs::read_to_string(dir.join("episodes.csv"))
        .map(|t| t.lines().count().saturating_sub(1))
        .unwrap_or(0)
}

fn wait_for_rows(dir: &Path, n: usize, child: &mut Child) {
    let t = Instant::now();
    while rows(dir) < n {
        assert!(child.try_wait().unwrap().is_none(), "the run ended early");
        assert!(t.elapsed() < Duration::from_secs(120), "no progress");
        std::thread::sleep(Duration::from_millis(2));
    }
}

fn names_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

fn resume(dir: &Path) -> (i32, String, String) {
    pcmarl(&["train", "--quiet", "--resume", dir.to_str().unwrap()])
}

fn write(path: &Path, text: &str) -> PathBuf {
    std::fs::write(path, text).unwrap();
    path.to_path_buf()
}

/// Defect 1 (and 24): `--out` on a directory that is not a run removed the user's `.*.tmp`
/// files and overwrote their `config.toml`; `--resume` on a directory with a foreign
/// `config.toml` removed them before refusing and left a lock file behind.
#[test]
fn a_directory_that_is_not_a_run_is_never_touched() {
    let root = scratch("foreign");
    let notes = root.join("notes");
    std::fs::create_dir_all(&notes).unwrap();
    write(&notes.join(".draft.tmp"), "draft");
    write(&notes.join("config.toml"), "my tool's settings");
    write(&notes.join("episodes.tmp"), "x");
    let before = names_in(&notes);
    let (code, _, err) = train_small(&notes, 5);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("is not empty and is not a pcmarl run directory"),
        "{err}"
    );
    assert!(err.contains("new or empty directory"), "{err}");
    assert_eq!(names_in(&notes), before);
    assert_eq!(
        std::fs::read_to_string(notes.join("config.toml")).unwrap(),
        "my tool's settings"
    );

    let proj = root.join("proj");
    std::fs::create_dir_all(&proj).unwrap();
    write(&proj.join("config.toml"), "name = \"x\"\n");
    write(&proj.join(".main.rs.tmp"), "unsaved");
    let before = names_in(&proj);
    let (code, _, err) = resume(&proj);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("does not look like a pcmarl run directory"),
        "{err}"
    );
    assert_eq!(names_in(&proj), before, "nothing added or removed");

    // An empty directory, and one a failed start left its lock record in, are fine.
    let empty = root.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    write(&empty.join(".pcmarl-lock"), "");
    let (code, _, err) = train_small(&empty, 5);
    assert_eq!(code, 0, "{err}");
    std::fs::remove_dir_all(&root).unwrap();
}

/// Defect 2: deleting `.pcmarl-lock` while a run trained let a second writer in.
#[test]
fn removing_the_lock_file_of_a_running_run_lets_no_second_writer_in() {
    let root = scratch("lock-removed");
    let dir = root.join("run");
    let mut first = spawn(&small_args(&dir, 100_000));
    wait_for_rows(&dir, 1, &mut first);
    std::fs::remove_file(dir.join(".pcmarl-lock")).unwrap();
    let (code, _, err) = resume(&dir);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("in use by another pcmarl process"), "{err}");
    first.kill().unwrap();
    first.wait().unwrap();
    std::fs::remove_dir_all(&root).unwrap();
}

/// A small run whose only checkpoint is its last.
fn no_checkpoint_until_the_end(dir: &Path, episodes: usize) -> Vec<String> {
    let mut args = small_args(dir, episodes);
    let k = args.iter().position(|a| a == "--checkpoint-every").unwrap();
    args[k + 1] = episodes.to_string();
    args
}

/// Defect 4: a run killed before its first checkpoint could never be continued. It now trains
/// again from episode 0, to the same bytes as a run never killed, and `--status` says so.
#[test]
fn a_run_killed_before_its_first_checkpoint_trains_again_from_the_start() {
    let root = scratch("before-first");
    let reference = root.join("reference");
    let args = no_checkpoint_until_the_end(&reference, 120);
    let (code, _, err) = pcmarl(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(code, 0, "{err}");

    let dir = root.join("killed");
    let mut child = spawn(&no_checkpoint_until_the_end(&dir, 120));
    wait_for_rows(&dir, 30, &mut child);
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(!dir.join("checkpoint.safetensors").exists());
    let (code, _, err) = resume(&dir);
    assert_eq!(code, 0, "{err}");
    assert!(err.contains("training it again from episode 0"), "{err}");
    for f in ["episodes.csv", "checkpoint.safetensors"] {
        assert!(
            std::fs::read(dir.join(f)).unwrap() == std::fs::read(reference.join(f)).unwrap(),
            "{f} differs from the run never killed"
        );
    }

    // The grid's view of such a run.
    let exp = write(
        &root.join("e.toml"),
        "name = \"e\"\n[defaults]\nepisodes = 600\nbatch = 32\nbuffer = 4000\nhidden = [32, 32]\n[[axis]]\nname = \"a\"\n[[axis.values]]\nid = \"v\"\n",
    );
    let grid = root.join("g");
    let run = grid.join("v-seed1");
    let mut child = spawn(&[
        "reproduce".into(),
        exp.display().to_string(),
        "--out".into(),
        grid.display().to_string(),
        "--seeds".into(),
        "1".into(),
        "--jobs".into(),
        "1".into(),
    ]);
    wait_for_rows(&run, 20, &mut child);
    child.kill().unwrap();
    child.wait().unwrap();
    let (code, out, err) = pcmarl(&[
        "reproduce",
        exp.to_str().unwrap(),
        "--out",
        grid.to_str().unwrap(),
        "--seeds",
        "1",
        "--status",
    ]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("no checkpoint yet"), "{out}");
    assert!(out.contains("trains again from episode 0"), "{out}");
    std::fs::remove_dir_all(&root).unwrap();
}

/// A finished small run of `episodes` under `root`, killed (as it were) before its summary.
fn finished_without_summary(root: &Path, episodes: usize) -> PathBuf {
    let dir = root.join("run");
    let (code, _, err) = train_small(&dir, episodes);
    assert_eq!(code, 0, "{err}");
    std::fs::remove_file(dir.join("summary.json")).unwrap();
    dir
}

/// Defect 8: a finished checkpoint beside a shorter log was "already finished", and the
/// summary was computed from the short log.
#[test]
fn a_finished_checkpoint_with_a_short_log_is_refused() {
    let root = scratch("short-log");
    let dir = finished_without_summary(&root, 80);
    let text = std::fs::read_to_string(dir.join("episodes.csv")).unwrap();
    let cut: Vec<&str> = text.lines().take(51).collect();
    write(&dir.join("episodes.csv"), &(cut.join("\n") + "\n"));
    let (code, _, err) = resume(&dir);
    assert_eq!(code, 2, "{err}");
    assert!(
        err.contains("has 50 complete rows but the checkpoint has 80 episodes"),
        "{err}"
    );
    assert!(!dir.join("summary.json").exists());
    std::fs::remove_dir_all(&root).unwrap();
}

/// Defects 18 and 22: a checkpoint that is a FIFO blocked `--resume` for ever; a dangling link
/// was called a missing checkpoint.
#[test]
fn a_checkpoint_that_is_no_regular_file_is_refused_at_once() {
    let root = scratch("fifo");
    let dir = finished_without_summary(&root, 50);
    let ckpt = dir.join("checkpoint.safetensors");
    std::fs::remove_file(&ckpt).unwrap();
    let fifo = root.join("fifo");
    assert!(Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    std::os::unix::fs::symlink(&fifo, &ckpt).unwrap();
    let t = Instant::now();
    let (code, _, err) = resume(&dir);
    assert!(t.elapsed() < Duration::from_secs(30));
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("is not a regular file"), "{err}");
    let (code, _, err) = pcmarl(&["eval", dir.to_str().unwrap(), "--episodes", "1"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("is not a regular file"), "{err}");

    std::fs::remove_file(&ckpt).unwrap();
    std::os::unix::fs::symlink(root.join("gone"), &ckpt).unwrap();
    let (code, _, err) = resume(&dir);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("is a link to"), "{err}");
    assert!(err.contains("leads nowhere"), "{err}");
    std::fs::remove_dir_all(&root).unwrap();
}

/// Defect 25: a summary rebuilt from the files reported every timing as 0.
#[test]
fn a_rebuilt_summary_says_its_timing_is_unknown() {
    let root = scratch("rebuilt");
    let dir = finished_without_summary(&root, 40);
    let (code, _, err) = resume(&dir);
    assert_eq!(code, 0, "{err}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    assert!(s["timing"].is_null(), "{s}");
    assert!(s["episodes_per_sec"].is_null(), "{s}");
    assert!(s["final_return_all"].as_f64().is_some(), "{s}");
    std::fs::remove_dir_all(&root).unwrap();
}

/// Defect 26: SIGHUP (a closed terminal) killed a run without a checkpoint.
#[test]
fn sighup_checkpoints_like_sigterm() {
    let root = scratch("sighup");
    let dir = root.join("run");
    let mut child = spawn(&small_args(&dir, 100_000));
    wait_for_rows(&dir, 3, &mut child);
    assert!(Command::new("kill")
        .args(["-HUP", &child.id().to_string()])
        .status()
        .unwrap()
        .success());
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(129));
    assert!(dir.join("checkpoint.safetensors").exists());
    std::fs::remove_dir_all(&root).unwrap();
}

fn experiment(root: &Path, name: &str, text: &str) -> String {
    write(&root.join(name), text).display().to_string()
}

/// Defects 13, 14, 20 and 23: experiment files whose names, ids or defaults would escape the
/// grid, inject commands, collide or be silently overridden.
#[test]
fn hostile_experiment_files_are_refused_before_anything_is_written() {
    let root = scratch("hostile-experiments");
    let out = root.join("a/b/grid");
    let cases = [
        (
            "name = \"x\\ntouch pwned\\n#\"\n[defaults]\nepisodes = 5\n[[axis]]\nname = \"a\"\n[[axis.values]]\nid = \"v\"\n",
            "the experiment's `name`",
        ),
        (
            "name = \"t\"\n[defaults]\nepisodes = 5\n[[axis]]\nname = \"a\"\n[[axis.values]]\nid = \"../../escaped\"\n",
            "id \"../../escaped\" of axis `a`",
        ),
        (
            "name = \"t\"\n[defaults]\nepisodes = 5\n[[axis]]\nname = \"a\"\n[[axis.values]]\nid = \"/tmp/absolute\"\n",
            "id \"/tmp/absolute\"",
        ),
        (
            "name = \"c\"\n[defaults]\nepisodes = 5\n[[axis]]\nname = \"x\"\n[[axis.values]]\nid = \"a-b\"\nlr = 0.01\n[[axis.values]]\nid = \"a\"\nlr = 0.02\n[[axis]]\nname = \"y\"\n[[axis.values]]\nid = \"c\"\n[[axis.values]]\nid = \"b-c\"\ntau = 0.02\n",
            "both give the run name \"a-b-c\"",
        ),
        (
            "name = \"t\"\n[defaults]\nepisodes = 5\nseed = 42\n[[axis]]\nname = \"a\"\n[[axis.values]]\nid = \"v\"\n",
            "[defaults] sets `seed`",
        ),
        (
            "name = \"t\"\n[defaults]\nepisodes = 5\n[[axis]]\nname = \"a\"\n[[axis.values]]\nid = \"v\"\nexperiment = \"other\"\n",
            "axis `a` sets `experiment`",
        ),
        (
            "name = \"t\"\n[defaults]\nepisodes = 5\nagents = 4\nscenario_args = { N = 3 }\n[[axis]]\nname = \"a\"\n[[axis.values]]\nid = \"v\"\n",
            "both set simple_spread's `N`",
        ),
        (
            "name = \"t\"\n[defaults]\nepisodes = five\n",
            "line 3",
        ),
    ];
    for (k, (text, want)) in cases.iter().enumerate() {
        let file = experiment(&root, &format!("e{k}.toml"), text);
        for extra in [&["--dry-run"][..], &["--jobs", "1"][..]] {
            let mut args = vec![
                "reproduce",
                &file,
                "--out",
                out.to_str().unwrap(),
                "--seeds",
                "1",
            ];
            args.extend(extra);
            let (code, _, err) = pcmarl(&args);
            assert_eq!(code, 2, "case {k}: {err}");
            assert!(err.contains(want), "case {k}: {want:?} not in {err}");
        }
    }
    assert!(!root.join("a").exists(), "a refused grid wrote something");
    assert!(!root.join("escaped-seed1").exists());
    std::fs::remove_dir_all(&root).unwrap();
}

fn slurm_experiment(root: &Path) -> String {
    experiment(
        root,
        "s.toml",
        "name = \"s\"\n[defaults]\nepisodes = 5\n[[axis]]\nname = \"a\"\n[[axis.values]]\nid = \"v\"\n",
    )
}

/// Defect 13: a newline in a Slurm value became a command in the generated script.
#[test]
fn slurm_values_with_line_breaks_are_refused_naming_the_flag() {
    let root = scratch("slurm-values");
    let file = slurm_experiment(&root);
    let out = root.join("grid");
    for flag in [
        "--partition",
        "--time",
        "--mem",
        "--account",
        "--sbatch-arg",
    ] {
        let value = format!("cpu\ntouch {}/pwned\n#", root.display());
        let (code, _, err) = pcmarl(&[
            "reproduce",
            &file,
            "--out",
            out.to_str().unwrap(),
            "--seeds",
            "1",
            "--slurm",
            "--dry-run",
            &format!("{flag}={value}"),
        ]);
        assert_eq!(code, 2, "{flag}: {err}");
        assert!(
            err.contains(&format!("{flag} holds a newline")),
            "{flag}: {err}"
        );
    }
    let odd = root.join("grid\nrm -rf x");
    let (code, _, err) = pcmarl(&[
        "reproduce",
        &file,
        "--out",
        odd.to_str().unwrap(),
        "--seeds",
        "1",
        "--slurm",
        "--dry-run",
    ]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--out holds a newline"), "{err}");
    assert!(!root.join("pwned").exists());
    std::fs::remove_dir_all(&root).unwrap();
}

/// Defect 19: a hanging `sbatch` hung `reproduce --slurm`, and a second line of its answer was
/// recorded as a job.
#[test]
fn a_hanging_or_chatty_sbatch_is_bounded() {
    let root = scratch("fake-sbatch");
    let file = slurm_experiment(&root);
    let bin = root.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    let fake = |body: &str| {
        let p = bin.join("sbatch");
        write(&p, &format!("#!/bin/sh\n{body}\n"));
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&p, std::fs::Permissions::from_mode(0o755)).unwrap();
    };
    let path = format!(
        "{}:{}",
        bin.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let submit = |out: &Path| {
        let o = Command::new(env!("CARGO_BIN_EXE_pcmarl"))
            .args([
                "reproduce",
                &file,
                "--out",
                out.to_str().unwrap(),
                "--seeds",
                "1",
                "--slurm",
            ])
            .env("PATH", &path)
            .env("PCMARL_SLURM_TIMEOUT_S", "2")
            .output()
            .unwrap();
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    fake("echo 4242\necho --qos=evil");
    let out = root.join("chatty");
    let (code, err) = submit(&out);
    assert_eq!(code, Some(0), "{err}");
    assert_eq!(
        std::fs::read_to_string(out.join("slurm-jobs.txt")).unwrap(),
        "4242\n"
    );
    fake("sleep 100");
    let t = Instant::now();
    let (code, err) = submit(&root.join("hanging"));
    assert!(t.elapsed() < Duration::from_secs(30));
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("sbatch did not answer within 2 s"), "{err}");
    std::fs::remove_dir_all(&root).unwrap();
}

/// Defect 21: causes said twice, and a negative seed taken for a flag.
#[test]
fn messages_say_each_cause_once_and_name_the_seed() {
    let (code, _, err) = pcmarl(&[
        "mpe",
        "render",
        "--scenario",
        "simple",
        "--out",
        "/proc/x.gif",
    ]);
    assert_eq!(code, 2, "{err}");
    assert_eq!(err.matches("os error").count(), 1, "{err}");
    for args in [["train", "--seed", "-1"], ["train", "--seed=-1", "--quiet"]] {
        let (code, _, err) = pcmarl(&args);
        assert_eq!(code, 2, "{err}");
        assert!(
            err.contains("`seed` must be a whole number from 0"),
            "{err}"
        );
    }
}

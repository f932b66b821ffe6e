//! `pcmarl train`, `eval` and `render` as a user runs them: exact resume after SIGKILL, bad
//! configs and checkpoints, divergence, and evaluation of a trained checkpoint.

mod common;

use common::*;
use std::process::{Command, Stdio};
use std::time::Instant;

#[test]
fn a_run_killed_at_a_random_moment_resumes_to_identical_weights_and_csv() {
    let root = scratch("kill");
    let reference = root.join("reference");
    let t = Instant::now();
    let (code, _, err) = train_small(&reference, 1200);
    assert_eq!(code, 0, "{err}");
    let full = t.elapsed();
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .subsec_nanos() as f64
        / 1e9;
    for (k, frac) in [0.05 + 0.6 * nanos, 0.05 + 0.6 * (1.0 - nanos)]
        .into_iter()
        .enumerate()
    {
        let killed = root.join(format!("killed{k}"));
        let mut args: Vec<String> = SMALL.iter().map(|s| s.to_string()).collect();
        args.extend([
            "--episodes".into(),
            "1200".into(),
            "--out".into(),
            killed.display().to_string(),
        ]);
        let mut child = Command::new(env!("CARGO_BIN_EXE_pcmarl"))
            .args(&args)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        // The random moment is counted from the run's first file, so a slow process start on a
        // busy machine cannot leave nothing to resume.
        while !killed.join("config.toml").exists() && child.try_wait().unwrap().is_none() {
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        let at = full.mul_f64(frac);
        std::thread::sleep(at);
        child.kill().unwrap(); // SIGKILL
        child.wait().unwrap();
        let logged = std::fs::read_to_string(killed.join("episodes.csv"))
            .map(|s| s.lines().count())
            .unwrap_or(0);
        eprintln!("killed after {at:?} of {full:?}, {logged} CSV lines on disk");
        let (code, _, err) = pcmarl(&["train", "--quiet", "--resume", killed.to_str().unwrap()]);
        assert_eq!(code, 0, "resume failed: {err}");
        for f in ["episodes.csv", "checkpoint.safetensors"] {
            let (a, b) = (
                std::fs::read(reference.join(f)).unwrap(),
                std::fs::read(killed.join(f)).unwrap(),
            );
            assert!(
                a == b,
                "{f} differs from the uninterrupted run (killed after {at:?})"
            );
        }
    }
    std::fs::remove_dir_all(&root).unwrap();
}

/// Update rounds on 1 or 2 threads, and a run resumed on another thread count, give the same
/// bytes (a batch of 300 rows is cut into pieces of 256 and 44 rows; a round every step).
#[test]
fn one_and_two_threads_give_byte_identical_checkpoints_and_csv() {
    let root = scratch("threads");
    let args = |threads: &str, dir: &std::path::Path| -> Vec<String> {
        let mut v: Vec<String> = [
            "train",
            "--quiet",
            "--critics",
            "2",
            "--buffer",
            "4000",
            "--hidden",
            "32,32",
            "--batch",
            "300",
            "--episode-len",
            "10",
            "--episodes",
            "400",
            "--checkpoint-every",
            "320",
            "--update-every",
            "1",
            "--threads",
            threads,
            "--out",
        ]
        .map(String::from)
        .to_vec();
        v.push(dir.display().to_string());
        v
    };
    let run = |name: &str, threads: &str| {
        let dir = root.join(name);
        let a = args(threads, &dir);
        let (code, _, err) = pcmarl(&a.iter().map(String::as_str).collect::<Vec<_>>());
        assert_eq!(code, 0, "{err}");
        dir
    };
    let read = |dir: &std::path::Path, f: &str| std::fs::read(dir.join(f)).unwrap();
    let one = run("one", "1");
    let two = run("two", "2");
    for f in ["episodes.csv", "checkpoint.safetensors"] {
        assert!(
            read(&one, f) == read(&two, f),
            "{f} differs between 1 and 2 threads"
        );
    }
    // Part of the run on 2 threads (stopped by SIGTERM after its first checkpoint), the
    // rest on 1.
    let mixed = root.join("mixed");
    let mut child = Command::new(env!("CARGO_BIN_EXE_pcmarl"))
        .args(args("2", &mixed))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    while !mixed.join("checkpoint.safetensors").exists() && child.try_wait().unwrap().is_none() {
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    let _ = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status();
    let status = child.wait().unwrap();
    assert!(
        !status.success(),
        "the run finished before SIGTERM reached it"
    );
    // The thread count is a run option: the recorded config does not hold it.
    let recorded = std::fs::read_to_string(mixed.join("config.toml")).unwrap();
    assert!(!recorded.contains("threads"), "{recorded}");
    let (code, _, err) = pcmarl(&[
        "train",
        "--quiet",
        "--resume",
        mixed.to_str().unwrap(),
        "--threads",
        "1",
    ]);
    assert_eq!(code, 0, "{err}");
    for f in ["episodes.csv", "checkpoint.safetensors"] {
        assert!(
            read(&one, f) == read(&mixed, f),
            "{f} differs after resuming on 1 thread"
        );
    }
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn bad_configs_name_the_key_and_the_valid_range() {
    let dir = scratch("badcfg");
    let cfg = dir.join("c.toml");
    let check = |toml: &str, want: &str| {
        std::fs::write(&cfg, toml).unwrap();
        let (code, _, err) = pcmarl(&[
            "train",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            dir.join("r").to_str().unwrap(),
        ]);
        assert_eq!(code, 2, "{toml}");
        assert!(
            err.contains(want),
            "for {toml:?} expected {want:?} in {err}"
        );
        assert!(!err.contains("panicked"));
    };
    check(
        "critic = 3\n",
        "at line 1: unknown field `critic`, expected one of",
    );
    check(
        "scenario = \"simple_tag\"\ncritics = 0\n",
        "`critics` = 0 is out of range; valid: 1..=64",
    );
    check("phi = 1.5\n", "`phi` = 1.5 is out of range; valid: [0, 1]");
    check(
        "sigma = -0.1\n",
        "`sigma` = -0.1 is out of range; valid: 0 or more",
    );
    check(
        "batch = 2048\nbuffer = 1000\n",
        "`batch` = 2048 is larger than `buffer` = 1000",
    );
    check(
        "algorithm = \"maddpg-0pc\"\n",
        "`algorithm` = \"maddpg-0pc\" is not an algorithm",
    );
    check("good = \"ppo\"\n", "`good` = \"ppo\" is not an algorithm");
    check(
        "scenario = \"simple_sprd\"\n",
        "unknown scenario `simple_sprd`",
    );
    check(
        "scenario = \"simple_tag\"\n[scenario_args]\nN = 3\n",
        "simple_tag (openai) takes no argument `N`",
    );
    check(
        "flavour = \"gym\"\n",
        "unknown flavour `gym`; valid flavours: mpe2, openai",
    );
    check(
        "target_init = \"zero\"\n",
        "`target_init` = \"zero\" is not valid; valid: independent, copy",
    );
    check(
        "episodes = \"many\"\n",
        "at line 1: invalid type: string \"many\", expected usize",
    );
    let (code, _, err) = pcmarl(&["train", "--tau", "0", "--out", "x"]);
    assert_eq!(code, 2);
    assert!(
        err.contains("`tau` = 0 is out of range; valid: (0, 1]"),
        "{err}"
    );
    let (code, _, err) = pcmarl(&[
        "train",
        "--quiet",
        "--episodes",
        "2",
        "--out",
        "/proc/no/such",
    ]);
    assert_eq!(code, 2);
    assert!(
        err.contains("cannot create run directory /proc/no/such"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn checkpoints_that_do_not_fit_are_refused_with_what_differs() {
    let dir = scratch("badckpt");
    let run = dir.join("run");
    assert_eq!(train_small(&run, 80).0, 0);
    let (code, _, err) = train_small(&run, 80);
    assert_eq!(code, 2);
    assert!(
        err.contains("already holds a run; continue it with `pcmarl train --resume"),
        "{err}"
    );
    let (code, _, err) = pcmarl(&["train", "--resume", run.to_str().unwrap(), "--critics", "3"]);
    assert_eq!(code, 2);
    assert!(
        err.contains("--resume continues a run with the config recorded in its directory"),
        "{err}"
    );

    // The recorded config edited to another scenario: the checkpoint no longer fits.
    let cfg = run.join("config.toml");
    let text = std::fs::read_to_string(&cfg).unwrap();
    std::fs::write(
        &cfg,
        text.replace("scenario = \"simple_spread\"", "scenario = \"simple_tag\""),
    )
    .unwrap();
    let (code, _, err) = pcmarl(&["train", "--resume", run.to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(
        err.contains("`scenario` is \"simple_spread\" in the checkpoint, \"simple_tag\" here"),
        "{err}"
    );
    std::fs::write(&cfg, text).unwrap();

    // A corrupt checkpoint file.
    let ck = run.join("checkpoint.safetensors");
    let mut bytes = std::fs::read(&ck).unwrap();
    bytes.truncate(bytes.len() / 2);
    std::fs::write(&ck, &bytes).unwrap();
    let (code, _, err) = pcmarl(&["eval", run.to_str().unwrap(), "--episodes", "2"]);
    assert_eq!(code, 2);
    assert!(
        err.contains("is not a usable checkpoint: corrupt file"),
        "{err}"
    );
    std::fs::write(&ck, b"not a checkpoint at all").unwrap();
    let (code, _, err) = pcmarl(&["train", "--resume", run.to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(err.contains("is not a usable checkpoint"), "{err}");
    let (code, _, err) = pcmarl(&["eval", dir.join("nothing").to_str().unwrap()]);
    assert_eq!(code, 2);
    assert!(err.contains("cannot read checkpoint"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn divergence_stops_the_run_and_keeps_the_last_good_checkpoint() {
    let dir = scratch("nan");
    let run = dir.join("run");
    let d = run.to_str().unwrap();
    let (code, _, err) = pcmarl(&[
        "train",
        "--quiet",
        "--batch",
        "32",
        "--buffer",
        "4000",
        "--episodes",
        "400",
        "--checkpoint-every",
        "40",
        "--lr",
        "1e30",
        "--out",
        d,
    ]);
    assert_eq!(code, 2);
    assert!(err.contains("training diverged at episode"), "{err}");
    assert!(err.contains("the last good checkpoint in"), "{err}");
    if run.join("checkpoint.safetensors").exists() {
        let (code, out, err) = pcmarl(&["eval", d, "--episodes", "2"]);
        assert_eq!(code, 0, "{err}");
        assert!(out.contains("return_all"));
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

fn column(csv: &str, name: &str) -> Vec<f64> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let k = header.iter().position(|h| *h == name).unwrap();
    lines
        .map(|l| l.split(',').nth(k).unwrap().parse().unwrap())
        .collect()
}

fn mean_se(x: &[f64]) -> (f64, f64) {
    let n = x.len() as f64;
    let m = x.iter().sum::<f64>() / n;
    let v = x.iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0);
    (m, (v / n).sqrt())
}

#[test]
fn eval_reproduces_the_indicators_logged_at_the_end_of_training_and_render_writes_a_gif() {
    let dir = scratch("eval");
    let run = dir.join("run");
    let d = run.to_str().unwrap();
    let (code, _, err) = pcmarl(&[
        "train",
        "--quiet",
        "--scenario",
        "simple_tag",
        "--good",
        "ddpg",
        "--algorithm",
        "maddpg",
        "--batch",
        "64",
        "--buffer",
        "10000",
        "--hidden",
        "32,32",
        "--episodes",
        "700",
        "--checkpoint-every",
        "100",
        "--lr",
        "0.001",
        "--out",
        d,
    ]);
    assert_eq!(code, 0, "{err}");
    let (code, out, err) = pcmarl(&["eval", d, "--episodes", "400"]);
    assert_eq!(code, 0, "{err}");
    assert!(out.contains("captures"), "{out}");
    let train = std::fs::read_to_string(run.join("episodes.csv")).unwrap();
    let eval = std::fs::read_to_string(run.join("eval.csv")).unwrap();
    for name in ["return_all", "captures", "collisions", "min_dist"] {
        let t = column(&train, name);
        let (mt, st) = mean_se(&t[t.len() - 200..]);
        let (me, se) = mean_se(&column(&eval, name));
        let tol = 4.0 * (st * st + se * se).sqrt() + 1e-9;
        assert!(
            (mt - me).abs() <= tol,
            "{name}: training {mt} ± {st}, eval {me} ± {se}"
        );
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("eval.json")).unwrap()).unwrap();
    assert!(json["return_all"]["mean"].as_f64().unwrap().is_finite());

    let gif = dir.join("policy.gif");
    let (code, _, err) = pcmarl(&["render", d, "--out", gif.to_str().unwrap(), "--size", "100"]);
    assert_eq!(code, 0, "{err}");
    assert!(std::fs::metadata(&gif).unwrap().len() > 500);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_resolved_config_repeats_the_run_and_flags_override_the_file() {
    let dir = scratch("repeat");
    let a = dir.join("a");
    assert_eq!(train_small(&a, 60).0, 0);
    let b = dir.join("b");
    let (code, _, err) = pcmarl(&[
        "train",
        "--quiet",
        "--config",
        a.join("config.toml").to_str().unwrap(),
        "--out",
        b.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(
        std::fs::read(a.join("episodes.csv")).unwrap(),
        std::fs::read(b.join("episodes.csv")).unwrap()
    );
    let c = dir.join("c");
    let (code, _, err) = pcmarl(&[
        "train",
        "--quiet",
        "--config",
        a.join("config.toml").to_str().unwrap(),
        "--seed",
        "7",
        "--out",
        c.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    let cfg = std::fs::read_to_string(c.join("config.toml")).unwrap();
    assert!(
        cfg.contains("seed = 7") && cfg.contains("critics = 2") && cfg.contains("batch = 32"),
        "{cfg}"
    );
    assert_ne!(
        std::fs::read(a.join("episodes.csv")).unwrap(),
        std::fs::read(c.join("episodes.csv")).unwrap()
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(c.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["env_steps"], 60 * 25);
    assert_eq!(summary["label"], "MADDPG-2PC");
    std::fs::remove_dir_all(&dir).unwrap();
}

//! Watching a run: TensorBoard event files, the critic ensembles' diagnostics (rounds.csv) and
//! periodic evaluations and value measurements (values.csv) leave training bit-identical, agree
//! with episodes.csv and `pcmarl eval`, and survive a kill between checkpoints without a
//! duplicate or a gap.

mod common;

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

use common::*;
use pcmarl::run::tensorboard;

/// Monitoring flags: diagnostics every 10 episodes, an evaluation of 3 episodes every 50, a
/// value measurement from 2 states with 30 steps of return every 50.
const MONITOR: &[&str] = &[
    "--tensorboard",
    "--diagnostics-every",
    "10",
    "--eval-every",
    "50",
    "--eval-episodes",
    "3",
    "--value-every",
    "50",
    "--value-states",
    "2",
    "--value-horizon",
    "30",
];

fn args(dir: &Path, episodes: usize, monitored: bool, checkpoint_every: usize) -> Vec<String> {
    let mut a = small_args(dir, episodes);
    let at = a.iter().position(|x| x == "--checkpoint-every").unwrap();
    a[at + 1] = checkpoint_every.to_string();
    if monitored {
        a.extend(MONITOR.iter().map(|s| s.to_string()));
    }
    a
}

fn train(args: &[String]) {
    let (code, _, err) = pcmarl(&args.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(code, 0, "{err}");
}

fn read(dir: &Path, file: &str) -> Vec<u8> {
    std::fs::read(dir.join(file)).unwrap_or_else(|e| panic!("{}: {e}", dir.join(file).display()))
}

/// A CSV's column `name` by the value of its first column.
fn column(dir: &Path, file: &str, name: &str) -> BTreeMap<i64, f64> {
    let text = String::from_utf8(read(dir, file)).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let k = header.iter().position(|h| *h == name).unwrap();
    lines
        .map(|l| {
            let cells: Vec<&str> = l.split(',').collect();
            (cells[0].parse().unwrap(), cells[k].parse().unwrap())
        })
        .collect()
}

/// rounds.csv's column `name` for agent `agent`, as (episode, value) in row order (empty
/// cells left out).
fn rounds_column(dir: &Path, agent: &str, name: &str) -> Vec<(i64, f64)> {
    agent_column(dir, "rounds.csv", agent, name)
}

/// A CSV's column `name` for agent `agent` (rows of one agent each, its name second), as
/// (episode, value) in row order (empty cells left out).
fn agent_column(dir: &Path, file: &str, agent: &str, name: &str) -> Vec<(i64, f64)> {
    let text = String::from_utf8(read(dir, file)).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let k = header.iter().position(|h| *h == name).unwrap();
    lines
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|cells| cells[1] == agent && !cells[k].is_empty())
        .map(|cells| (cells[0].parse().unwrap(), cells[k].parse().unwrap()))
        .collect()
}

/// Every scalar of the run's event files by tag, as (step, value) in the order written.
fn scalars(dir: &Path) -> BTreeMap<String, Vec<(i64, f32)>> {
    let mut by_tag: BTreeMap<String, Vec<(i64, f32)>> = BTreeMap::new();
    for event in tensorboard::read_dir(&dir.join(tensorboard::DIR)).unwrap() {
        for (tag, value) in event.scalars {
            by_tag.entry(tag).or_default().push((event.step, value));
        }
    }
    by_tag
}

/// Checks that each tag's steps are written once each, in order, that the per-episode tags
/// cover every episode, and that `return/all` and `eval/return/all` are the CSVs' values.
fn check_events(dir: &Path, episodes: i64) {
    let by_tag = scalars(dir);
    for (tag, points) in &by_tag {
        assert!(
            points.windows(2).all(|w| w[0].0 < w[1].0),
            "{tag}: a step repeated or out of order"
        );
    }
    let steps = |tag: &str| -> Vec<i64> { by_tag[tag].iter().map(|p| p.0).collect() };
    let every_episode: Vec<i64> = (0..episodes).collect();
    for tag in [
        "return/all",
        "return/agent_0",
        "return/good",
        "task/min_dist",
    ] {
        assert_eq!(steps(tag), every_episode, "{tag}");
    }
    let every = |k: i64| (1..=episodes / k).map(|n| n * k - 1).collect::<Vec<_>>();
    assert_eq!(steps("speed/episodes_per_sec"), every(10));
    assert_eq!(steps("eval/return/all"), every(50));
    assert!(by_tag.contains_key("agent/agent_0/critic_loss"));
    // The diagnostics: each tag is rounds.csv's column, at diagnostics points only.
    for column in [
        "critic0_loss",
        "critic1_loss",
        "shared_loss",
        "q0_mean",
        "q_mean",
        "disagreement",
        "y_mean",
        "y_std",
        "yj_spread",
        "td_abs",
        "critic_grad_norm",
        "actor_grad_norm",
        "smoothing_abs",
    ] {
        for agent in ["agent_0", "agent_2"] {
            let tag = format!("agent/{agent}/{column}");
            let logged: Vec<(i64, f32)> = rounds_column(dir, agent, column)
                .into_iter()
                .map(|(step, v)| (step, v as f32))
                .collect();
            assert!(!logged.is_empty(), "{tag}");
            assert!(logged.iter().all(|(step, _)| (step + 1) % 10 == 0), "{tag}");
            assert_eq!(by_tag[&tag], logged, "{tag} against rounds.csv");
        }
    }
    // The value measurements: each tag is values.csv's column; Q_mean's bias is the mean of
    // the two critics' biases; 2 states × 25 steps each.
    assert_eq!(steps("value/agent_0/bias"), every(50));
    for agent in ["agent_0", "agent_2"] {
        let col = |c: &str| agent_column(dir, "values.csv", agent, c);
        for column in ["bias", "return_mean", "disagreement", "q1_error_std"] {
            let logged: Vec<(i64, f32)> = col(column)
                .into_iter()
                .map(|(step, v)| (step, v as f32))
                .collect();
            let tag = format!("value/{agent}/{column}");
            assert_eq!(by_tag[&tag], logged, "{tag} against values.csv");
        }
        let (bias, q0, q1) = (col("bias"), col("q0_bias"), col("q1_bias"));
        assert_eq!(bias.len() as i64, episodes / 50);
        for k in 0..bias.len() {
            let mean = 0.5 * (q0[k].1 + q1[k].1);
            assert!((bias[k].1 - mean).abs() <= 1e-9 * (1.0 + mean.abs()));
        }
        assert!(col("samples").iter().all(|&(_, n)| n == 50.0));
        assert!(col("disagreement").iter().all(|&(_, d)| d > 0.0));
    }
    // φ·L_PC + (1 − φ)·(L_0 + L_1) is the objective the update reported (φ = 0.5).
    let losses = |c: &str| rounds_column(dir, "agent_1", c);
    let (shared, l0, l1) = (
        losses("shared_loss"),
        losses("critic0_loss"),
        losses("critic1_loss"),
    );
    let reported = &by_tag["agent/agent_1/critic_loss"];
    for (k, &(step, pc)) in shared.iter().enumerate() {
        let objective = (0.5 * pc + 0.5 * (l0[k].1 + l1[k].1)) as f32;
        let (_, r) = *reported.iter().find(|r| r.0 == step).expect("a loss");
        assert!(
            (objective - r).abs() <= 1e-5 * r.abs().max(1.0),
            "{objective} vs {r}"
        );
    }
    for (tag, file, col) in [
        ("return/all", "episodes.csv", "return_all"),
        ("eval/return/all", "evaluations.csv", "return_all"),
        ("task/min_dist", "episodes.csv", "min_dist"),
    ] {
        let logged: Vec<(i64, f32)> = column(dir, file, col)
            .into_iter()
            .map(|(step, v)| (step, v as f32))
            .collect();
        assert_eq!(by_tag[tag], logged, "{tag} against {file}");
    }
}

#[test]
fn monitoring_leaves_training_bit_identical_and_evaluations_match_pcmarl_eval() {
    let root = scratch("monitor-same");
    let (plain, watched) = (root.join("plain"), root.join("watched"));
    let diagnosed = root.join("diagnosed");
    train(&args(&plain, 150, false, 40));
    train(&args(&watched, 150, true, 40));
    let mut diagnostics_only = args(&diagnosed, 150, false, 40);
    diagnostics_only.extend([
        "--diagnostics".to_string(),
        "--diagnostics-every".into(),
        "10".into(),
    ]);
    train(&diagnostics_only);
    for f in ["episodes.csv", "checkpoint.safetensors"] {
        assert!(
            read(&plain, f) == read(&watched, f),
            "{f} differs with monitoring on"
        );
        assert!(
            read(&plain, f) == read(&diagnosed, f),
            "{f} differs with diagnostics on"
        );
    }
    assert!(!plain.join("tb").exists() && !plain.join("evaluations.csv").exists());
    assert!(!plain.join("values.csv").exists());
    assert!(!plain.join("rounds.csv").exists() && !diagnosed.join("tb").exists());
    assert!(read(&diagnosed, "rounds.csv") == read(&watched, "rounds.csv"));
    check_events(&watched, 150);

    // The third evaluation (k = 2, after 150 episodes) is `pcmarl eval --deterministic` of
    // the final checkpoint with the seed 1 + 1,000,003 + 2.
    let out = root.join("eval");
    let (code, _, err) = pcmarl(&[
        "eval",
        watched.to_str().unwrap(),
        "--deterministic",
        "--episodes",
        "3",
        "--seed",
        "1000006",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(code, 0, "{err}");
    for col in ["return_all", "return_agent_1", "min_dist"] {
        let played = column(&out, "eval.csv", col);
        let mean = played.values().sum::<f64>() / played.len() as f64;
        assert_eq!(
            column(&watched, "evaluations.csv", col)[&149],
            mean,
            "{col}"
        );
    }

    // `pcmarl report` draws and tables the evaluations and the value measurements.
    let alone = root.join("report-input");
    std::fs::create_dir_all(&alone).unwrap();
    std::fs::rename(&watched, alone.join("watched")).unwrap();
    let report = root.join("report");
    let (code, _, err) = pcmarl(&[
        "report",
        alone.to_str().unwrap(),
        "--out",
        report.to_str().unwrap(),
        "--start-episode",
        "100",
    ]);
    assert_eq!(code, 0, "{err}");
    let watched = alone.join("watched");
    let row_of = |file: &str, measure: &str| -> Vec<String> {
        let text = String::from_utf8(read(&report, file)).unwrap();
        let line = text
            .lines()
            .find(|l| l.split(',').nth(4) == Some(measure))
            .unwrap_or_else(|| panic!("{measure} in {file}:\n{text}"));
        line.split(',').map(String::from).collect()
    };
    let evals = column(&watched, "evaluations.csv", "return_all");
    let row = row_of("periodic_evaluations.csv", "return_all");
    let whole: f64 = row[6].parse().unwrap();
    let mean = evals.values().sum::<f64>() / evals.len() as f64;
    assert!(
        (whole - mean).abs() <= 1e-9 * mean.abs(),
        "{whole} vs {mean}"
    );
    let after: f64 = row[9].parse().unwrap();
    assert_eq!(after, evals[&149], "the one evaluation from episode 100");
    let biases: Vec<f64> = (0..3)
        .map(|k| {
            let col = agent_column(&watched, "values.csv", &format!("agent_{k}"), "bias");
            col.iter().map(|p| p.1).sum::<f64>()
        })
        .collect();
    let bias: f64 = row_of("periodic_values.csv", "bias")[6].parse().unwrap();
    let expect = biases.iter().sum::<f64>() / 9.0; // 3 agents × 3 measurements
    assert!(
        (bias - expect).abs() <= 1e-9 * (1.0 + expect.abs()),
        "{bias} vs {expect}"
    );
    for f in ["fig_values", "fig_eval", "fig_diagnostics"] {
        let png = format!("{f}_runs_simple_spread.png");
        assert!(report.join(&png).is_file(), "{png}");
    }
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn a_run_killed_between_checkpoints_logs_each_step_and_evaluation_once() {
    let root = scratch("monitor-kill");
    let reference = root.join("reference");
    train(&args(&reference, 400, true, 100));
    check_events(&reference, 400);

    let killed = root.join("killed");
    let mut child = Command::new(env!("CARGO_BIN_EXE_pcmarl"))
        .args(args(&killed, 400, true, 100))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // Stopped once events past the first checkpoint are on disk, then killed: the event
    // file and evaluations.csv hold episodes that the resumed run trains again.
    let last_step = || {
        tensorboard::read_dir(&killed.join(tensorboard::DIR))
            .ok()
            .and_then(|events| events.last().map(|e| e.step))
            .unwrap_or(-1)
    };
    let checkpoint = killed.join("checkpoint.safetensors");
    while (last_step() < 160 || !checkpoint.exists()) && child.try_wait().unwrap().is_none() {
        std::thread::sleep(Duration::from_millis(1));
    }
    // SAFETY: a plain system call on the child's pid, which is not reaped yet.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGSTOP) };
    let checkpointed = pcmarl::checkpoint::load(&checkpoint)
        .unwrap()
        .meta
        .episodes_done;
    let written = last_step() + 1;
    child.kill().unwrap(); // SIGKILL
    let status = child.wait().unwrap();
    assert!(!status.success(), "the run finished before it was killed");
    eprintln!("killed with {written} episodes of events, {checkpointed} checkpointed");
    assert!(
        written as usize > checkpointed,
        "no event past the checkpoint"
    );

    let (code, _, err) = pcmarl(&["train", "--quiet", "--resume", killed.to_str().unwrap()]);
    assert_eq!(code, 0, "resume failed: {err}");
    for f in [
        "episodes.csv",
        "checkpoint.safetensors",
        "evaluations.csv",
        "rounds.csv",
        "values.csv",
    ] {
        assert!(
            read(&reference, f) == read(&killed, f),
            "{f} differs from the uninterrupted run's"
        );
    }
    check_events(&killed, 400);
    let (a, b) = (scalars(&reference), scalars(&killed));
    for tag in [
        "return/all",
        "eval/return/all",
        "eval/task/min_dist",
        "agent/agent_0/td_abs",
        "agent/agent_2/critic1_loss",
        "value/agent_1/q0_bias",
    ] {
        assert_eq!(a[tag], b[tag], "{tag}");
    }
    std::fs::remove_dir_all(&root).unwrap();
}

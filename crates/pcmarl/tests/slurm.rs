//! `pcmarl reproduce --slurm` against a real Slurm: a one-node cluster started on this host by
//! `scripts/slurm-local.sh` (which installs Debian's slurm-wlm and munge when they are missing).
//! A grid submitted as a job array ends with the same `episodes.csv`, byte for byte, as the same
//! grid trained locally; a task cancelled with SIGTERM checkpoints, and the resubmitted grid
//! still ends byte-identical.

mod common;

use common::*;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

const GRID: &str = r#"
name = "slurmtest"
description = "four small runs"
[defaults]
episodes = 200
batch = 32
buffer = 4000
hidden = [16, 16]
checkpoint_every = 50
[[axis]]
name = "algorithm"
[[axis.values]]
id = "MADDPG"
algorithm = "maddpg"
[[axis.values]]
id = "PC"
algorithm = "maddpg-pc"
critics = 2
"#;

/// The cluster, stopped (by its daemons' pid files) when dropped.
struct Cluster {
    dir: PathBuf,
    conf: String,
}

fn script() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scripts/slurm-local.sh")
}

impl Cluster {
    fn start(dir: &Path) -> Result<Cluster, String> {
        let out = Command::new("bash")
            .arg(script())
            .arg("start")
            .arg(dir)
            .output()
            .map_err(|e| e.to_string())?;
        if !out.status.success() {
            return Err(String::from_utf8_lossy(&out.stderr).into_owned());
        }
        Ok(Cluster {
            dir: dir.to_path_buf(),
            conf: dir.join("slurm.conf").display().to_string(),
        })
    }

    /// `pcmarl` with this cluster's configuration.
    fn pcmarl(&self, args: &[&str]) -> (i32, String, String) {
        let out = Command::new(env!("CARGO_BIN_EXE_pcmarl"))
            .args(args)
            .env("SLURM_CONF", &self.conf)
            .output()
            .unwrap();
        (
            out.status.code().unwrap_or(-1),
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    }

    fn slurm(&self, program: &str, args: &[&str]) -> String {
        let out = Command::new(program)
            .args(args)
            .env("SLURM_CONF", &self.conf)
            .output()
            .unwrap();
        String::from_utf8_lossy(&out.stdout).into_owned()
    }

    /// Waits until no task of `job` is in the queue.
    fn wait_job(&self, job: &str, limit: Duration) {
        let t = Instant::now();
        while !self.slurm("squeue", &["-h", "-j", job]).trim().is_empty() {
            assert!(
                t.elapsed() < limit,
                "job {job} still queued after {limit:?}"
            );
            std::thread::sleep(Duration::from_millis(300));
        }
    }
}

impl Drop for Cluster {
    fn drop(&mut self) {
        let _ = Command::new("bash")
            .arg(script())
            .arg("stop")
            .arg(&self.dir)
            .status();
    }
}

fn job_id(submit_out: &str) -> String {
    submit_out
        .split_whitespace()
        .skip_while(|w| *w != "job")
        .nth(1)
        .unwrap_or_default()
        .trim_end_matches(':')
        .to_string()
}

fn same_csvs(a: &Path, b: &Path, names: &[&str]) {
    for n in names {
        let (x, y) = (
            std::fs::read(a.join(n).join("episodes.csv")).unwrap(),
            std::fs::read(b.join(n).join("episodes.csv")).unwrap(),
        );
        assert!(
            x == y,
            "{n}: episodes.csv differs between the local and the Slurm grid"
        );
    }
}

#[test]
fn a_grid_on_slurm_equals_the_local_grid_and_survives_a_sigterm() {
    let root = scratch("slurm");
    let cluster = match Cluster::start(&root.join("cluster")) {
        Ok(c) => c,
        Err(e) => {
            let msg = format!(
                "SKIPPED: a local Slurm could not be started, so `reproduce --slurm` was NOT tested: {e}"
            );
            eprintln!("\n{}\n{msg}\n{}\n", "!".repeat(80), "!".repeat(80));
            println!("{msg}");
            return;
        }
    };
    let exp = root.join("grid.toml");
    std::fs::write(&exp, GRID).unwrap();
    let e = exp.to_str().unwrap();
    let local = root.join("local");
    let (code, out, err) = pcmarl(&[
        "reproduce",
        e,
        "--out",
        local.to_str().unwrap(),
        "--seeds",
        "2",
        "--jobs",
        "2",
    ]);
    assert_eq!(code, 0, "{out}{err}");
    let names = ["MADDPG-seed1", "MADDPG-seed2", "PC-seed1", "PC-seed2"];

    // The whole grid as a job array.
    let remote = root.join("remote");
    let r = remote.to_str().unwrap();
    let (code, out, err) = cluster.pcmarl(&[
        "reproduce",
        e,
        "--out",
        r,
        "--seeds",
        "2",
        "--slurm",
        "--max-parallel",
        "2",
    ]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("4 array tasks"), "{out}");
    let job = job_id(&out);
    cluster.wait_job(&job, Duration::from_secs(300));
    let (_, status, _) = cluster.pcmarl(&["reproduce", e, "--out", r, "--seeds", "2", "--status"]);
    assert!(status.contains("4 runs: 4 finished"), "{status}");
    same_csvs(&local, &remote, &names);
    // Nothing left: nothing is submitted.
    let (code, out, _) = cluster.pcmarl(&["reproduce", e, "--out", r, "--seeds", "2", "--slurm"]);
    assert_eq!(code, 0);
    assert!(out.contains("nothing to submit"), "{out}");

    // A long run cancelled with SIGTERM while it trains, then resubmitted.
    let long = GRID.replace("episodes = 200", "episodes = 1500");
    std::fs::write(&exp, &long).unwrap();
    let local_long = root.join("local-long");
    let (code, out, err) = pcmarl(&[
        "reproduce",
        e,
        "--out",
        local_long.to_str().unwrap(),
        "--seeds",
        "1",
        "--jobs",
        "2",
    ]);
    assert_eq!(code, 0, "{out}{err}");
    let cancelled = root.join("cancelled");
    let c = cancelled.to_str().unwrap();
    let (code, out, err) = cluster.pcmarl(&["reproduce", e, "--out", c, "--seeds", "1", "--slurm"]);
    assert_eq!(code, 0, "{out}{err}");
    let job = job_id(&out);
    let csv = cancelled.join("PC-seed1/episodes.csv");
    let t = Instant::now();
    while std::fs::read_to_string(&csv).map_or(0, |s| s.lines().count()) < 300 {
        assert!(
            t.elapsed() < Duration::from_secs(120),
            "the task never started training"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    cluster.slurm("scancel", &["--batch", "--signal=TERM", &job]);
    cluster.wait_job(&job, Duration::from_secs(120));
    let (_, status, _) = cluster.pcmarl(&["reproduce", e, "--out", c, "--seeds", "1", "--status"]);
    assert!(
        status.contains("partial"),
        "the SIGTERM came too late to test a resume: {status}"
    );
    let (code, out, err) = cluster.pcmarl(&["reproduce", e, "--out", c, "--seeds", "1", "--slurm"]);
    assert_eq!(code, 0, "{out}{err}");
    cluster.wait_job(&job_id(&out), Duration::from_secs(300));
    let (_, status, _) = cluster.pcmarl(&["reproduce", e, "--out", c, "--seeds", "1", "--status"]);
    assert!(status.contains("2 runs: 2 finished"), "{status}");
    same_csvs(&local_long, &cancelled, &["MADDPG-seed1", "PC-seed1"]);
    let log = std::fs::read_dir(cancelled.join("slurm-logs"))
        .unwrap()
        .flatten()
        .map(|f| std::fs::read_to_string(f.path()).unwrap_or_default())
        .collect::<String>();
    assert!(log.contains("stopped by SIGTERM"), "{log}");
    drop(cluster);
    std::fs::remove_dir_all(&root).unwrap();
}

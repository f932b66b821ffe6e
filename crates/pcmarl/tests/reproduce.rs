//! `pcmarl reproduce` and `pcmarl report` end to end on a tiny budget: every table and figure
//! file exists, parses and holds finite numbers; re-running skips finished runs.

mod common;

use common::*;
use std::path::Path;

fn repo(p: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../..")
        .join(p)
        .display()
        .to_string()
}

fn finite_csv(path: &Path) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    assert!(!header.is_empty());
    let mut numbers = 0;
    for line in lines {
        for cell in line.split(',') {
            if let Ok(x) = cell.trim().parse::<f64>() {
                assert!(x.is_finite(), "{}: {cell}", path.display());
                numbers += 1;
            }
        }
    }
    assert!(numbers > 0, "{} holds no numbers", path.display());
}

fn finite_json(v: &serde_json::Value) -> usize {
    match v {
        serde_json::Value::Number(n) => {
            assert!(n.as_f64().unwrap().is_finite());
            1
        }
        serde_json::Value::Array(a) => a.iter().map(finite_json).sum(),
        serde_json::Value::Object(o) => o.values().map(finite_json).sum(),
        _ => 0,
    }
}

#[test]
fn a_tiny_table3_grid_reproduces_and_reports() {
    let root = scratch("grid");
    let runs = root.join("runs");
    let (r, o) = (runs.to_str().unwrap(), root.join("report"));
    let args = [
        "reproduce",
        &repo("experiments/table3.toml"),
        "--out",
        r,
        "--seeds",
        "2",
        "--episodes",
        "240",
        "--jobs",
        "2",
    ];
    let (code, out, err) = pcmarl(&args);
    assert_eq!(code, 0, "{out}{err}");
    assert!(
        out.contains("24 trained, 0 already finished, 0 failed"),
        "{out}"
    );
    assert!(runs.join("tag-MADDPG-3PC-seed2/episodes.csv").exists());
    let cfg = std::fs::read_to_string(runs.join("tag-MADDPG-3PC-seed2/config.toml")).unwrap();
    assert!(
        cfg.contains("good = \"ddpg\"")
            && cfg.contains("critics = 3")
            && cfg.contains("experiment = \"table3\""),
        "{cfg}"
    );

    // Finished runs are skipped; one killed between its last checkpoint and its summary has
    // nothing left to train: it is counted as finished and its summary is written again.
    let summary = runs.join("spread-MADDPG-seed1/summary.json");
    std::fs::remove_file(&summary).unwrap();
    let (code, out, _) = pcmarl(&args);
    assert_eq!(code, 0);
    assert!(
        out.contains("0 trained, 24 already finished, 0 failed"),
        "{out}"
    );
    assert!(summary.exists());

    let (code, out, err) = pcmarl(&[
        "report",
        r,
        "--out",
        o.to_str().unwrap(),
        "--paper",
        &repo("experiments/paper_results.toml"),
    ]);
    assert_eq!(code, 0, "{out}{err}");
    assert!(out.contains("24 runs"), "{out}");
    for f in ["metrics_runs.csv", "metrics_configs.csv", "table3.csv"] {
        finite_csv(&o.join(f));
    }
    let md = std::fs::read_to_string(o.join("table3.md")).unwrap();
    assert!(
        md.contains("all-agent summed return") && md.contains("MADDPG-4PC"),
        "{md}"
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(o.join("metrics_configs.json")).unwrap())
            .unwrap();
    assert!(finite_json(&json) > 0);
    for scenario in ["simple_spread", "simple_tag", "simple_adversary"] {
        for kind in ["curves", "indicators"] {
            let stem = o.join(format!("fig_{kind}_table3_{scenario}"));
            let png = std::fs::File::open(stem.with_extension("png")).unwrap();
            let info = png::Decoder::new(std::io::BufReader::new(png))
                .read_info()
                .unwrap();
            assert!(info.info().width > 100);
            let svg = std::fs::read_to_string(stem.with_extension("svg")).unwrap();
            assert!(svg.contains("<svg"));
        }
    }
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn bad_experiments_and_empty_report_directories_are_explained() {
    let root = scratch("badexp");
    let exp = root.join("e.toml");
    let refused = |text: &str| {
        std::fs::write(&exp, text).unwrap();
        let (code, _, err) = pcmarl(&[
            "reproduce",
            exp.to_str().unwrap(),
            "--out",
            root.to_str().unwrap(),
        ]);
        assert_eq!(code, 2, "{err}");
        err
    };
    let head = "name = \"x\"\n[[axis]]\nname = \"a\"\n[[axis.values]]\n";
    let err = refused(&format!("{head}scenario = \"simple_spread\"\n"));
    assert!(
        err.contains("a value of axis `a` in experiment x has no `id` string"),
        "{err}"
    );
    let err = refused(&format!("{head}id = \"s\"\ncritics = 0\n"));
    assert!(
        err.contains("run s-seed1 of experiment x")
            && err.contains("`critics` = 0 is out of range"),
        "{err}"
    );
    let (code, _, err) = pcmarl(&[
        "report",
        root.to_str().unwrap(),
        "--out",
        root.join("r").to_str().unwrap(),
    ]);
    assert_eq!(code, 2);
    assert!(err.contains("no runs found under"), "{err}");
    std::fs::remove_dir_all(&root).unwrap();
}

//! Builds reports from synthetic run directories and checks every output file.

use std::fs;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use report::{build, build_with, Options, ReportError};

fn scratch(name: &str) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("report-{name}"));
    let _ = fs::remove_dir_all(&dir);
    fs::create_dir_all(&dir).unwrap();
    dir
}

/// A tiny deterministic noise source in [-0.5, 0.5).
fn noise(state: &mut u64) -> f64 {
    *state = state
        .wrapping_mul(6_364_136_223_846_793_005)
        .wrapping_add(1_442_695_040_888_963_407);
    (*state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
}

fn write_run(dir: &Path, label: &str, seed: i64, episodes: usize, planned: usize, level: f64) {
    fs::create_dir_all(dir).unwrap();
    fs::write(
        dir.join("config.toml"),
        format!(
            "experiment = \"table3\"\nlabel = \"{label}\"\nscenario = \"simple_spread\"\n\
             seed = {seed}\nepisodes = {planned}\nlr_actor = 0.01\n"
        ),
    )
    .unwrap();
    let mut csv = String::from(
        "episode,return_all,return_agent_0,return_agent_1,return_good,collisions,\
         occupied_landmarks,captures,min_dist\n",
    );
    let mut state = seed as u64 * 7919 + label.len() as u64;
    for e in 0..episodes {
        let r = level + 0.05 * e as f64 + 10.0 * noise(&mut state);
        let collisions = (3.0 - e as f64 / 150.0 + noise(&mut state)).max(0.0);
        let occupied = (e as f64 / episodes as f64 + 0.1 * noise(&mut state)).clamp(0.0, 1.0);
        let dist = 1.0 / (1.0 + e as f64 / 100.0);
        csv.push_str(&format!(
            "{e},{r},{},{},{r},{collisions},{occupied},0,{dist}\n",
            r / 2.0,
            r / 2.0
        ));
    }
    fs::write(dir.join("episodes.csv"), csv).unwrap();
}

fn write_config(
    dir: &Path,
    experiment: &str,
    scenario: &str,
    agents: Option<i64>,
    label: &str,
    seed: i64,
) {
    let agents = agents
        .map(|a| format!("agents = {a}\n"))
        .unwrap_or_default();
    fs::write(
        dir.join("config.toml"),
        format!(
            "experiment = \"{experiment}\"\nlabel = \"{label}\"\nscenario = \"{scenario}\"\n\
             {agents}seed = {seed}\nepisodes = 600\n"
        ),
    )
    .unwrap();
}

fn synthetic_runs(root: &Path) {
    for seed in 0..2 {
        write_run(
            &root.join(format!("table3/simple_spread/MADDPG/seed{seed}")),
            "MADDPG",
            seed,
            600,
            600,
            -120.0,
        );
        write_run(
            &root.join(format!("deeper/still/MADDPG-3PC/seed{seed}")),
            "MADDPG-3PC",
            seed,
            if seed == 0 { 900 } else { 700 },
            900,
            -100.0,
        );
    }
    fs::create_dir_all(root.join("not_a_run")).unwrap();
    fs::write(root.join("not_a_run/config.toml"), "label = \"x\"").unwrap();
}

fn finite_numbers_in_csv(path: &Path, columns: &[&str]) -> usize {
    let mut reader = csv::Reader::from_path(path).unwrap();
    let headers = reader.headers().unwrap().clone();
    let mut rows = 0;
    for record in reader.records() {
        let record = record.unwrap();
        for name in columns {
            let i = headers.iter().position(|h| h == *name).unwrap_or_else(|| {
                panic!("{}: no column {name}", path.display());
            });
            let v: f64 = record[i].parse().unwrap_or_else(|_| {
                panic!(
                    "{}: `{}` in {name} is not a number",
                    path.display(),
                    &record[i]
                );
            });
            assert!(v.is_finite(), "{}: {name} = {v}", path.display());
        }
        rows += 1;
    }
    rows
}

fn check_json_finite(value: &serde_json::Value, path: &str) {
    match value {
        serde_json::Value::Null => panic!("null (a non-finite number) at {path}"),
        serde_json::Value::Number(n) => assert!(n.as_f64().unwrap().is_finite(), "{path}"),
        serde_json::Value::Array(items) => {
            for (i, v) in items.iter().enumerate() {
                check_json_finite(v, &format!("{path}[{i}]"));
            }
        }
        serde_json::Value::Object(map) => {
            for (k, v) in map {
                // Optional fields: absent agents, rates of the baseline.
                if v.is_null()
                    && [
                        "agents",
                        "increase_rate",
                        "reduction_rate",
                        "reduction_rate_all",
                    ]
                    .contains(&k.as_str())
                {
                    continue;
                }
                check_json_finite(v, &format!("{path}.{k}"));
            }
        }
        _ => {}
    }
}

fn check_png(path: &Path) {
    let file = BufReader::new(fs::File::open(path).unwrap());
    let mut reader = png::Decoder::new(file).read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert!(
        info.width >= 400 && info.height >= 300,
        "{}",
        path.display()
    );
    let bytes = &buf[..info.buffer_size()];
    assert!(
        bytes.iter().any(|&b| b != bytes[0]),
        "{} is a blank image",
        path.display()
    );
}

#[test]
fn end_to_end_report() {
    let root = scratch("e2e");
    let runs = root.join("runs");
    let out = root.join("out");
    synthetic_runs(&runs);
    let summary = build(&runs, &out).unwrap();
    assert_eq!(summary.runs, 4);
    assert_eq!(summary.unfinished_runs, 1);
    assert_eq!(summary.configurations, 2);
    assert!(summary.to_string().contains("4 runs (1 unfinished)"));

    let names = [
        "metrics_runs.csv",
        "metrics_configs.csv",
        "metrics_configs.json",
        "claims.csv",
        "table3.md",
        "table3.csv",
        "fig_curves_table3_simple_spread.png",
        "fig_curves_table3_simple_spread.svg",
        "fig_indicators_table3_simple_spread.png",
        "fig_indicators_table3_simple_spread.svg",
        "windows.csv",
        "stats.md",
        "stats.csv",
        "indicators.md",
        "indicators.csv",
        "fig_stats_table3.png",
        "fig_stats_table3.svg",
    ];
    for name in names {
        let path = out.join(name);
        assert!(path.is_file(), "{name} missing");
        assert!(summary.files.contains(&path), "{name} not in the summary");
        assert!(fs::metadata(&path).unwrap().len() > 0, "{name} empty");
    }
    assert_eq!(summary.files.len(), names.len());

    let runs_rows = finite_numbers_in_csv(
        &out.join("metrics_runs.csv"),
        &[
            "seed",
            "episodes_done",
            "windows",
            "max",
            "mean",
            "std",
            "std_all",
        ],
    );
    assert_eq!(runs_rows, 4);
    let text = fs::read_to_string(out.join("metrics_runs.csv")).unwrap();
    assert!(text.contains("last third (episodes >= 400 of 600)"));
    assert!(text.contains("last third (episodes >= 467 of 700)"));
    assert!(text.contains(",false,"));

    let config_rows = finite_numbers_in_csv(
        &out.join("metrics_configs.csv"),
        &[
            "n_seeds", "max", "max_lo", "max_hi", "mean", "mean_lo", "mean_hi", "std", "std_all",
        ],
    );
    assert_eq!(config_rows, 2);
    let mut reader = csv::Reader::from_path(out.join("metrics_configs.csv")).unwrap();
    let headers = reader.headers().unwrap().clone();
    let rate = headers.iter().position(|h| h == "increase_rate").unwrap();
    let rows: Vec<csv::StringRecord> = reader.records().map(Result::unwrap).collect();
    assert_eq!(&rows[0][3], "MADDPG");
    assert_eq!(&rows[0][rate], "");
    let inc: f64 = rows[1][rate].parse().unwrap();
    assert!(inc.is_finite() && inc > 0.0);

    let json: serde_json::Value =
        serde_json::from_str(&fs::read_to_string(out.join("metrics_configs.json")).unwrap())
            .unwrap();
    assert_eq!(json["quantity"], "all-agent summed return");
    assert_eq!(json["configurations"].as_array().unwrap().len(), 2);
    check_json_finite(&json["configurations"], "configurations");

    finite_numbers_in_csv(&out.join("claims.csv"), &["value", "lo", "hi"]);
    let table_csv = out.join("table3.csv");
    let rows = finite_numbers_in_csv(
        &table_csv,
        &[
            "MADDPG-3PC mean",
            "MADDPG-3PC lo",
            "MADDPG-3PC hi",
            "MADDPG-3PC seeds",
        ],
    );
    assert_eq!(rows, 5);

    let md = fs::read_to_string(out.join("table3.md")).unwrap();
    assert!(md.starts_with("# Table 3"));
    assert!(md.contains("all-agent summed return"));
    assert!(
        md.contains("| MADDPG (ours) | MADDPG (paper) | MADDPG-3PC (ours) | MADDPG-3PC (paper) |")
    );
    assert!(md.contains("n/a"));
    assert!(md.contains("(a) MADDPG-3PC has lower STD than MADDPG: "));
    assert!(md.contains("(b) MADDPG-3PC has higher mean than MADDPG: "));
    let mean_row = md.lines().find(|l| l.contains("| mean reward |")).unwrap();
    assert!(
        !mean_row.contains("NaN") && !mean_row.contains("inf"),
        "{mean_row}"
    );

    for stem in [
        "fig_curves_table3_simple_spread",
        "fig_indicators_table3_simple_spread",
    ] {
        check_png(&out.join(format!("{stem}.png")));
        let svg = fs::read_to_string(out.join(format!("{stem}.svg"))).unwrap();
        assert!(svg.contains("<svg"), "{stem}.svg");
        assert!(svg.contains("MADDPG-3PC"), "{stem}.svg has no legend");
        assert!(!svg.contains("NaN"), "{stem}.svg");
    }
    let indicators =
        fs::read_to_string(out.join("fig_indicators_table3_simple_spread.svg")).unwrap();
    assert!(indicators.contains("collisions") && indicators.contains("min_dist"));
    assert!(
        !indicators.contains("captures"),
        "an all-zero indicator was drawn"
    );

    let stats = fs::read_to_string(out.join("stats.md")).unwrap();
    assert!(
        stats.contains("| simple_spread |  | MADDPG-3PC | 2 | "),
        "{stats}"
    );
    assert_eq!(
        finite_numbers_in_csv(&out.join("stats.csv"), &["runs", "iqm", "iqm_lo", "iqm_hi"]),
        2
    );
    check_png(&out.join("fig_stats_table3.png"));
    let ind = fs::read_to_string(out.join("indicators.md")).unwrap();
    assert!(
        ind.contains("| table3 | simple_spread |  | MADDPG-3PC | collisions (lower is claimed) |"),
        "{ind}"
    );
    assert!(!ind.contains("| captures ("), "{ind}");
    assert!(fs::read_to_string(out.join("fig_stats_table3.svg"))
        .unwrap()
        .contains("probability of improvement"));

    // Reproducible: a second build gives byte-identical tables.
    let again = root.join("again");
    build(&runs, &again).unwrap();
    for name in ["metrics_configs.csv", "table3.md", "claims.csv"] {
        assert_eq!(
            fs::read(out.join(name)).unwrap(),
            fs::read(again.join(name)).unwrap(),
            "{name} differs between builds"
        );
    }
}

#[test]
fn published_numbers_appear_beside_ours() {
    let root = scratch("paper");
    let runs = root.join("runs");
    synthetic_runs(&runs);
    let paper = root.join("paper.toml");
    fs::write(
        &paper,
        "[[table3]]\nscenario = \"simple_spread\"\nlabel = \"MADDPG\"\nmean = -123.45\n\
         [[table3]]\nscenario = \"simple_spread\"\nlabel = \"MADDPG-3PC\"\nincrease_rate = 0.25\n",
    )
    .unwrap();
    let options = Options {
        paper: Some(report::load_paper_results(&paper).unwrap()),
        resamples: 500,
        ..Options::default()
    };
    build_with(&runs, &root.join("out"), &options).unwrap();
    let md = fs::read_to_string(root.join("out/table3.md")).unwrap();
    assert!(md.contains("| -123.45 ✓ |") || md.contains("| -123.45 ✗ |"));
    assert!(md.contains("| +25.0% ✓ |") || md.contains("| +25.0% ✗ |"));
    assert!(!md.contains("were not available"));
    let csv = fs::read_to_string(root.join("out/table3.csv")).unwrap();
    assert!(csv.contains(",-123.45,inside,") || csv.contains(",-123.45,outside,"));

    let shipped =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../experiments/paper_results.toml");
    let options = Options {
        paper: Some(report::load_paper_results(&shipped).unwrap()),
        resamples: 500,
        ..Options::default()
    };
    build_with(&runs, &root.join("shipped"), &options).unwrap();
    let md = fs::read_to_string(root.join("shipped/table3.md")).unwrap();
    assert!(md.contains("| -431.13 ✗ |"), "{md}");
    assert!(md.contains("Published values: Y. Sun"));
}

#[test]
fn one_seed_intervals_are_degenerate_not_nan() {
    let root = scratch("one-seed");
    let runs = root.join("runs");
    write_run(&runs.join("a"), "MADDPG", 0, 200, 200, -50.0);
    write_run(&runs.join("b"), "MADDPG-2PC", 0, 200, 200, -40.0);
    let out = root.join("out");
    build_with(
        &runs,
        &out,
        &Options {
            resamples: 200,
            ..Options::default()
        },
    )
    .unwrap();
    let md = fs::read_to_string(out.join("table3.md")).unwrap();
    assert!(md.contains("(1 seed)"));
    assert!(!md.contains("NaN"));
    assert!(md.contains(": inconclusive;"));
    finite_numbers_in_csv(
        &out.join("metrics_configs.csv"),
        &["mean", "mean_lo", "mean_hi"],
    );
    let mut reader = csv::Reader::from_path(out.join("metrics_configs.csv")).unwrap();
    let headers = reader.headers().unwrap().clone();
    let col = |name: &str| headers.iter().position(|h| h == name).unwrap();
    let rows: Vec<csv::StringRecord> = reader.records().map(Result::unwrap).collect();
    let rate = &rows[1];
    assert_eq!(&rate[col("label")], "MADDPG-2PC");
    let value: f64 = rate[col("increase_rate")].parse().unwrap();
    assert!(value.is_finite());
    assert_eq!(&rate[col("increase_rate_lo")], &rate[col("increase_rate")]);
    assert_eq!(&rate[col("increase_rate_hi")], &rate[col("increase_rate")]);
}

#[test]
fn bad_input_is_reported_with_its_place() {
    let root = scratch("bad");

    let empty = root.join("empty");
    fs::create_dir_all(&empty).unwrap();
    let err = build(&empty, &root.join("out")).unwrap_err();
    assert!(matches!(err, ReportError::NoRuns { .. }));
    assert!(err.to_string().contains("no runs found"), "{err}");

    let missing = root.join("does-not-exist");
    let err = build(&missing, &root.join("out")).unwrap_err();
    assert!(err.to_string().contains("does-not-exist"), "{err}");

    let bad_csv = root.join("bad_csv");
    write_run(&bad_csv.join("r"), "MADDPG", 0, 10, 10, 0.0);
    let path = bad_csv.join("r/episodes.csv");
    let mut text = fs::read_to_string(&path).unwrap();
    text.push_str("10,oops,1,1,1,1,1,0,1\n");
    fs::write(&path, text).unwrap();
    let err = build(&bad_csv, &root.join("out")).unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.contains("episodes.csv") && msg.contains("line 12") && msg.contains("oops"),
        "{msg}"
    );

    let no_scenario = root.join("no_scenario");
    write_run(&no_scenario.join("r"), "MADDPG", 0, 10, 10, 0.0);
    fs::write(
        no_scenario.join("r/config.toml"),
        "label = \"MADDPG\"\nseed = 1\n",
    )
    .unwrap();
    let msg = build(&no_scenario, &root.join("out"))
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("config.toml") && msg.contains("`scenario`"),
        "{msg}"
    );

    let no_label = root.join("no_label");
    write_run(&no_label.join("r"), "MADDPG", 0, 10, 10, 0.0);
    fs::write(
        no_label.join("r/config.toml"),
        "scenario = \"simple_tag\"\n",
    )
    .unwrap();
    let msg = build(&no_label, &root.join("out")).unwrap_err().to_string();
    assert!(msg.contains("`label`"), "{msg}");

    let bad_paper = root.join("paper.toml");
    fs::write(&bad_paper, "[[table3]]\nscenario = 1\n").unwrap();
    let msg = report::load_paper_results(&bad_paper)
        .unwrap_err()
        .to_string();
    assert!(msg.contains("paper.toml"), "{msg}");
}

#[test]
fn runs_without_episodes_still_build() {
    let root = scratch("no-episodes");
    let runs = root.join("runs");
    write_run(&runs.join("a"), "MADDPG", 0, 150, 60_000, -50.0);
    write_run(&runs.join("b"), "MADDPG", 1, 0, 60_000, -50.0);
    let out = root.join("out");
    let summary = build_with(
        &runs,
        &out,
        &Options {
            resamples: 100,
            ..Options::default()
        },
    )
    .unwrap();
    assert_eq!(
        (
            summary.runs,
            summary.unfinished_runs,
            summary.configurations
        ),
        (2, 2, 1)
    );
    let text = fs::read_to_string(out.join("metrics_runs.csv")).unwrap();
    assert_eq!(text.lines().count(), 3);
}

#[test]
fn table4_and_table5_layouts() {
    let root = scratch("t45");
    let runs = root.join("runs");
    let mut n = 0;
    for seed in 0..2 {
        for agents in [2, 4] {
            for (label, level) in [("MADDPG", -60.0), ("MADDPG-3PC", -50.0)] {
                let dir = runs.join(format!("t4/{agents}/{label}/{seed}"));
                write_run(&dir, label, seed, 600, 600, level * agents as f64);
                write_config(&dir, "table4", "simple_tag", Some(agents), label, seed);
                n += 1;
            }
        }
        for (label, level) in [
            ("MADDPG", -60.0),
            ("MADDPG-3PC wo/ps", -55.0),
            ("MADDPG-3PC", -50.0),
        ] {
            let dir = runs.join(format!("t5/{label}/{seed}").replace('/', "_"));
            write_run(&dir, label, seed + 10, 600, 600, level);
            write_config(&dir, "table5", "simple_adversary", None, label, seed);
            n += 1;
        }
    }
    let out = root.join("out");
    let summary = build_with(
        &runs,
        &out,
        &Options {
            resamples: 1000,
            ..Options::default()
        },
    )
    .unwrap();
    assert_eq!(summary.runs, n);
    assert_eq!(summary.configurations, 7);
    for name in [
        "table4.md",
        "table4.csv",
        "table5.md",
        "table5.csv",
        "fig_curves_table4_simple_tag_agents2.png",
        "fig_curves_table4_simple_tag_agents4.svg",
        "fig_indicators_table4_simple_tag_agents4.png",
        "fig_curves_table5_simple_adversary.png",
        "fig_indicators_table5_simple_adversary.svg",
    ] {
        assert!(out.join(name).is_file(), "{name} missing");
    }
    let t4 = fs::read_to_string(out.join("table4.md")).unwrap();
    assert!(t4.contains("| Scenario | Agents | Metric (all-agent summed return) |"));
    assert!(t4.contains("| simple_tag | 4 | increase rate of the mean |"));
    assert!(t4.contains("### simple_tag, 2 agents"));
    let t4csv = out.join("table4.csv");
    assert_eq!(
        finite_numbers_in_csv(&t4csv, &["agents", "MADDPG-3PC mean"]),
        10
    );

    let t5 = fs::read_to_string(out.join("table5.md")).unwrap();
    assert!(t5.contains(
        "| MADDPG (ours) | MADDPG (paper) | MADDPG-3PC wo/ps (ours) | MADDPG-3PC wo/ps (paper) | \
         MADDPG-3PC (ours) | MADDPG-3PC (paper) |"
    ));
    for metric in ["mean reward", "reward STD", "reward STD, all episodes"] {
        assert!(
            t5.contains(&format!("| simple_adversary | {metric} |")),
            "{metric}"
        );
    }
    assert!(t5.contains(
        "(d) policy smoothing lowers the STD over all windows (MADDPG-3PC vs MADDPG-3PC wo/ps): "
    ));
    let t5csv = out.join("table5.csv");
    assert_eq!(
        finite_numbers_in_csv(
            &t5csv,
            &["MADDPG mean", "MADDPG-3PC wo/ps lo", "MADDPG-3PC hi"]
        ),
        3
    );
}

/// The report of a previous report directory: from its windows.csv the same files, from its
/// metrics_runs.csv the same files but for the windows and the curve and indicator figures.
#[test]
fn a_report_rebuilds_from_its_own_windows_and_run_metrics() {
    let root = scratch("rebuild");
    let runs = root.join("runs");
    synthetic_runs(&runs);
    // A run that never reaches a window boundary at its region start, and one with no episodes.
    write_run(&runs.join("odd"), "MADDPG-2PC", 0, 357, 400, -110.0);
    write_run(&runs.join("empty"), "MADDPG-2PC", 1, 0, 400, -110.0);
    let options = Options {
        resamples: 500,
        paper: Some(
            report::load_paper_results(
                &Path::new(env!("CARGO_MANIFEST_DIR")).join("../../experiments/paper_results.toml"),
            )
            .unwrap(),
        ),
        ..Options::default()
    };
    let first = root.join("first");
    let a = build_with(&runs, &first, &options).unwrap();
    assert_eq!(a.input, report::Input::RunDirs);
    let second = root.join("second");
    let b = build_with(&first, &second, &options).unwrap();
    assert_eq!(b.input, report::Input::Windows);
    assert!(b.to_string().contains("from windows.csv"), "{b}");
    assert_eq!(
        (a.runs, a.unfinished_runs, a.configurations),
        (b.runs, b.unfinished_runs, b.configurations)
    );
    assert_eq!(a.verdicts, b.verdicts);
    let name = |p: &PathBuf| p.file_name().unwrap().to_owned();
    assert_eq!(
        a.files.iter().map(name).collect::<Vec<_>>(),
        b.files.iter().map(name).collect::<Vec<_>>()
    );
    for file in &a.files {
        let n = file.file_name().unwrap();
        if n.to_string_lossy().ends_with(".png") {
            continue;
        }
        assert!(
            fs::read(file).unwrap() == fs::read(second.join(n)).unwrap(),
            "{} differs when rebuilt from windows.csv",
            n.to_string_lossy()
        );
    }

    // From metrics_runs.csv alone: no windows, no curves, the rest the same.
    let only = root.join("only_runs");
    fs::create_dir_all(&only).unwrap();
    fs::copy(
        first.join("metrics_runs.csv"),
        only.join("metrics_runs.csv"),
    )
    .unwrap();
    let third = root.join("third");
    let c = build_with(&only, &third, &options).unwrap();
    assert_eq!(c.input, report::Input::RunMetrics);
    for n in [
        "metrics_runs.csv",
        "metrics_configs.csv",
        "metrics_configs.json",
        "claims.csv",
        "table3.csv",
        "stats.md",
        "stats.csv",
        "fig_stats_table3.svg",
    ] {
        assert!(
            fs::read(first.join(n)).unwrap() == fs::read(third.join(n)).unwrap(),
            "{n} differs when rebuilt from metrics_runs.csv"
        );
    }
    // The tables differ only by the links to the figures that need windows.
    let without_window_figures = |dir: &Path| -> Vec<String> {
        fs::read_to_string(dir.join("table3.md"))
            .unwrap()
            .lines()
            .filter(|l| {
                !l.is_empty() && !l.contains("fig_curves_") && !l.contains("fig_indicators_")
            })
            .map(String::from)
            .collect()
    };
    assert_eq!(
        without_window_figures(&first),
        without_window_figures(&third)
    );
    let md = fs::read_to_string(first.join("table3.md")).unwrap();
    assert!(md.contains(
        "![fig_indicators_table3_simple_spread.png](fig_indicators_table3_simple_spread.png)"
    ));
    assert!(md.contains("![fig_stats_table3.png](fig_stats_table3.png)"));
    assert!(!third.join("windows.csv").exists());
    assert!(!third.join("fig_curves_table3_simple_spread.png").exists());

    // A window file cut for other parameters is refused.
    let other = Options {
        params: report::MetricsParams {
            window: 50,
            ..Default::default()
        },
        ..options.clone()
    };
    let msg = build_with(&first, &root.join("bad"), &other)
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("windows.csv") && msg.contains("windows of 100"),
        "{msg}"
    );
}

/// New seeds beside a kept windows.csv: the report is the one of all the seeds' run
/// directories; a run in both is taken from its directory.
#[test]
fn new_seeds_join_a_kept_windows_csv() {
    let root = scratch("join");
    let options = Options {
        resamples: 500,
        ..Options::default()
    };
    let run = |dir: &Path, label: &str, seed: i64, level: f64| {
        write_run(
            &dir.join(format!("{label}-seed{seed}")),
            label,
            seed,
            600,
            600,
            level,
        )
    };
    let all = root.join("all");
    for seed in 0..3 {
        run(&all, "MADDPG", seed, -120.0);
        run(&all, "MADDPG-3PC", seed, -100.0);
    }
    let full = root.join("full");
    build_with(&all, &full, &options).unwrap();

    // Seed 0 reported and its run directories gone, then seeds 1 and 2 trained beside its
    // windows.csv, and seed 0 of MADDPG trained again (with other returns: it must win).
    let first = root.join("first");
    for label in ["MADDPG", "MADDPG-3PC"] {
        run(
            &first,
            label,
            0,
            if label == "MADDPG" { -500.0 } else { -100.0 },
        );
    }
    let kept = root.join("kept");
    build_with(&first, &kept, &options).unwrap();
    let joined = root.join("joined");
    fs::create_dir_all(&joined).unwrap();
    fs::copy(kept.join("windows.csv"), joined.join("windows.csv")).unwrap();
    run(&joined, "MADDPG", 0, -120.0);
    for seed in 1..3 {
        run(&joined, "MADDPG", seed, -120.0);
        run(&joined, "MADDPG-3PC", seed, -100.0);
    }
    let out = root.join("out");
    let s = build_with(&joined, &out, &options).unwrap();
    assert_eq!(s.input, report::Input::RunDirsAndWindows);
    assert_eq!(s.runs, 6, "{s}");
    for f in [
        "metrics_configs.csv",
        "stats.csv",
        "claims.csv",
        "table3.md",
    ] {
        assert!(
            fs::read(full.join(f)).unwrap() == fs::read(out.join(f)).unwrap(),
            "{f} differs from the report of all the run directories"
        );
    }
}

/// The text `pcmarl` prints for an error: its message and each cause (anyhow's `{:#}`).
fn chain(e: &dyn std::error::Error) -> String {
    let mut text = e.to_string();
    let mut cause = e.source();
    while let Some(c) = cause {
        text.push_str(&format!(": {c}"));
        cause = c.source();
    }
    text
}

/// The message of a report of `runs` that must be refused; nothing is written.
fn refusal(runs: &Path) -> String {
    let out = runs.with_file_name("out");
    let e = build(runs, &out).expect_err("the report must be refused");
    assert!(!out.exists(), "a refused report wrote {}", out.display());
    chain(&e)
}

/// Rewrites column `return_all` of a run's episodes.csv: `value(episode)`.
fn set_returns(run: &Path, value: impl Fn(usize) -> f64) {
    let path = run.join("episodes.csv");
    let text = fs::read_to_string(&path).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    for (e, line) in lines.iter_mut().skip(1).enumerate() {
        let mut cells: Vec<String> = line.split(',').map(String::from).collect();
        cells[1] = format!("{:e}", value(e));
        *line = cells.join(",");
    }
    fs::write(&path, lines.join("\n") + "\n").unwrap();
}

#[test]
fn a_copied_run_directory_is_refused_not_counted_as_a_seed() {
    let runs = scratch("copy").join("runs");
    for name in ["run", "run.bak"] {
        write_run(&runs.join(name), "MADDPG-3PC", 1, 50, 50, -10.0);
    }
    let msg = refusal(&runs);
    for part in [
        format!(
            "runs {} and {}",
            runs.join("run").display(),
            runs.join("run.bak").display()
        ),
        "same configuration (table3 / simple_spread / MADDPG-3PC) and seed 1".into(),
        format!("move it out of {}", runs.display()),
    ] {
        assert!(msg.contains(&part), "{part:?} not in {msg}");
    }
}

#[test]
fn runs_of_different_budgets_are_not_pooled_as_seeds() {
    let runs = scratch("budgets").join("runs");
    write_run(&runs.join("long"), "MADDPG", 1, 150, 150, -10.0);
    write_run(&runs.join("short"), "MADDPG", 2, 30, 30, -10.0);
    let msg = refusal(&runs);
    for part in [
        runs.join("long").display().to_string(),
        runs.join("short").display().to_string(),
        "different budgets (150 and 30 episodes planned)".into(),
    ] {
        assert!(msg.contains(&part), "{part:?} not in {msg}");
    }
}

#[test]
fn more_episodes_than_planned_are_refused() {
    let runs = scratch("extra").join("runs");
    write_run(&runs.join("r"), "MADDPG", 1, 40, 20, -10.0);
    let msg = refusal(&runs);
    assert!(
        msg.starts_with(&format!(
            "run {}: 40 episodes are logged",
            runs.join("r").display()
        )) && msg.contains("plans 20"),
        "{msg}"
    );
}

#[test]
fn returns_that_overflow_when_added_up_are_refused_with_the_run_and_column() {
    let root = scratch("overflow");
    // 1e308 in every row: a window's sum is inf.
    let big = root.join("big");
    write_run(&big.join("r"), "MADDPG", 1, 20, 20, 0.0);
    set_returns(&big.join("r"), |_| 1e308);
    let msg = refusal(&big);
    assert!(
        msg.starts_with(&format!(
            "run {}: the mean of column `return_all`",
            big.join("r").display()
        )) && msg.contains("is inf, not a finite number"),
        "{msg}"
    );
    // Finite window means ±1.5e306 whose squares overflow: the STD over all windows is inf.
    let wide = root.join("wide");
    write_run(&wide.join("r"), "MADDPG", 1, 200, 200, 0.0);
    set_returns(
        &wide.join("r"),
        |e| if e < 100 { 1.5e306 } else { -1.5e306 },
    );
    let msg = refusal(&wide);
    assert!(
        msg.contains(&wide.join("r").display().to_string())
            && msg.contains("`std_all` of the window means of column `return_all` is inf"),
        "{msg}"
    );
    // Each run's mean is finite (one episode each), their across-seed mean is not.
    let seeds = root.join("seeds");
    for seed in 1..=2 {
        let run = seeds.join(format!("s{seed}"));
        write_run(&run, "MADDPG", seed, 1, 1, 0.0);
        set_returns(&run, |_| 1.7e308);
    }
    let msg = refusal(&seeds);
    assert!(
        msg.starts_with("configuration table3 / simple_spread / MADDPG: the across-seed `max`"),
        "{msg}"
    );
}

#[test]
fn a_gap_in_the_episode_numbers_is_refused_with_its_line() {
    let runs = scratch("gap").join("runs");
    write_run(&runs.join("r"), "MADDPG", 1, 20, 20, 0.0);
    let path = runs.join("r/episodes.csv");
    let text = fs::read_to_string(&path).unwrap();
    let without_7: Vec<&str> = text.lines().filter(|l| !l.starts_with("7,")).collect();
    fs::write(&path, without_7.join("\n") + "\n").unwrap();
    let msg = refusal(&runs);
    assert!(
        msg.contains("episodes.csv, line 9: episode 8 does not follow episode 6"),
        "{msg}"
    );
    // A log whose first rows are gone.
    let tail: Vec<&str> = text.lines().filter(|l| !l.starts_with("0,")).collect();
    fs::write(&path, tail.join("\n") + "\n").unwrap();
    let msg = refusal(&runs);
    assert!(
        msg.contains("line 2: the first episode is 1, not 0"),
        "{msg}"
    );
}

/// Every output goes through a temporary and a rename: a link in place of an output is
/// replaced, the file it points to is left alone, and no temporary is left behind.
#[test]
fn every_output_replaces_its_file_and_never_writes_into_it() {
    let root = scratch("atomic");
    let runs = root.join("runs");
    synthetic_runs(&runs);
    let options = Options {
        resamples: 200,
        ..Options::default()
    };
    let out = root.join("out");
    let first = build_with(&runs, &out, &options).unwrap();
    let precious = root.join("precious");
    fs::create_dir_all(&precious).unwrap();
    let mut before = Vec::new();
    for file in &first.files {
        before.push(fs::read(file).unwrap());
        let target = precious.join(file.file_name().unwrap());
        fs::write(&target, "precious").unwrap();
        fs::remove_file(file).unwrap();
        std::os::unix::fs::symlink(&target, file).unwrap();
    }
    let again = build_with(&runs, &out, &options).unwrap();
    assert_eq!(again.files, first.files);
    for (file, bytes) in first.files.iter().zip(before) {
        let name = file.file_name().unwrap();
        assert_eq!(
            fs::read(precious.join(name)).unwrap(),
            b"precious",
            "{name:?} written through"
        );
        assert!(fs::symlink_metadata(file).unwrap().is_file(), "{name:?}");
        assert!(fs::read(file).unwrap() == bytes, "{name:?} differs");
    }
    let mut names: Vec<_> = fs::read_dir(&out)
        .unwrap()
        .map(|e| out.join(e.unwrap().file_name()))
        .collect();
    names.sort();
    let mut files = first.files.clone();
    files.sort();
    assert_eq!(names, files, "files left beside the outputs");
}

/// A write that fails says which file and why, once, in words: for a table and for a figure.
#[test]
fn an_output_that_cannot_be_written_is_one_readable_error() {
    let root = scratch("unwritable");
    let runs = root.join("runs");
    write_run(&runs.join("a"), "MADDPG", 0, 150, 150, -50.0);
    for name in [
        "fig_curves_table3_simple_spread.png",
        "fig_curves_table3_simple_spread.svg",
        "metrics_runs.csv",
    ] {
        let out = root.join(format!("out-{name}"));
        let blocked = out.join(name);
        // A directory where the file goes: creating or renaming over it fails.
        fs::create_dir_all(&blocked).unwrap();
        let options = Options {
            resamples: 100,
            ..Options::default()
        };
        let msg = chain(&build_with(&runs, &out, &options).unwrap_err());
        assert_eq!(
            msg,
            format!(
                "cannot write {}: Is a directory (os error 21)",
                blocked.display()
            )
        );
        assert!(!out.join(format!(".{name}.tmp")).exists());
    }
}

/// A previous report's windows.csv cut short (a full disk, a killed copy) is refused, not
/// rebuilt from as a report of fewer runs or of cut numbers.
#[test]
fn a_cut_windows_csv_is_refused_not_rebuilt_from() {
    let root = scratch("cut");
    let runs = root.join("runs");
    synthetic_runs(&runs);
    let options = Options {
        resamples: 100,
        ..Options::default()
    };
    let first = root.join("first");
    build_with(&runs, &first, &options).unwrap();
    let text = fs::read_to_string(first.join("windows.csv")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let line_cut = |n: usize| lines[..n].join("\n") + "\n";
    let cuts = [
        ("half of the lines", line_cut(lines.len() / 2)),
        ("all but the last line", line_cut(lines.len() - 1)),
        ("inside the last field", text[..text.len() - 4].to_string()),
        (
            "without the last newline",
            text[..text.len() - 1].to_string(),
        ),
    ];
    for with_runs_csv in [true, false] {
        for (what, cut) in &cuts {
            let dir = root.join(format!("case-{with_runs_csv}-{}", what.replace(' ', "-")));
            fs::create_dir_all(&dir).unwrap();
            fs::write(dir.join("windows.csv"), cut).unwrap();
            if with_runs_csv {
                fs::copy(first.join("metrics_runs.csv"), dir.join("metrics_runs.csv")).unwrap();
            }
            let out = dir.join("out");
            let e = build_with(&dir, &out, &options).expect_err(what);
            let msg = chain(&e);
            assert!(
                msg.starts_with(&dir.join("windows.csv").display().to_string())
                    && msg.contains("rebuild the report from the run directories"),
                "{what}: {msg}"
            );
            assert!(!out.exists());
        }
    }
}

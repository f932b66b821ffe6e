//! `pcmarl eval` and `pcmarl render`: a trained checkpoint played again.

use std::io::Write;
use std::process::ExitCode;

use super::say;
use crate::args::{EvalArgs, RenderArgs};
use crate::evaluate;
use crate::run::{csv_log, files};

/// Plays evaluation episodes and writes `eval.csv` and `eval.json` (before printing, so a
/// closed output pipe loses nothing).
pub fn eval(args: &EvalArgs, out: &mut dyn Write) -> anyhow::Result<ExitCode> {
    let mut policy = evaluate::load_policy(&args.run)?;
    let eps = policy.play(args.episodes, args.deterministic, args.seed, |_| {})?;
    let names = policy.env.agents().to_vec();
    let dir = args.out.clone().unwrap_or_else(|| {
        if args.run.is_dir() {
            args.run.clone()
        } else {
            args.run
                .parent()
                .map(|p| p.to_path_buf())
                .unwrap_or_default()
        }
    });
    std::fs::create_dir_all(&dir)
        .map_err(|e| anyhow::anyhow!("cannot create {}: {e}", dir.display()))?;
    let mut csv = String::from("episode,return_all");
    for n in &names {
        csv.push_str(&format!(",return_{}", csv_log::column_safe(n)));
    }
    csv.push_str(",collisions,occupied_landmarks,captures,min_dist\n");
    for (k, e) in eps.iter().enumerate() {
        csv.push_str(&format!("{k},{}", e.return_all));
        for r in &e.returns {
            csv.push_str(&format!(",{r}"));
        }
        csv.push_str(&format!(
            ",{},{},{},{}\n",
            e.indicators.collisions,
            e.indicators.occupied_mean(),
            e.indicators.captures,
            e.indicators.min_dist_mean()
        ));
    }
    let col = |f: &dyn Fn(&evaluate::EvalEpisode) -> f64| {
        evaluate::mean_std(&eps.iter().map(f).collect::<Vec<_>>())
    };
    let stats = [
        ("return_all (all-agent summed)", col(&|e| e.return_all)),
        (
            "collisions (per episode)",
            col(&|e| e.indicators.collisions as f64),
        ),
        (
            "occupied_landmarks (mean per step)",
            col(&|e| e.indicators.occupied_mean()),
        ),
        (
            "captures (per episode)",
            col(&|e| e.indicators.captures as f64),
        ),
        (
            "min_dist (mean per step)",
            col(&|e| e.indicators.min_dist_mean()),
        ),
    ];
    let mut json = serde_json::Map::new();
    for (name, (m, s)) in &stats {
        json.insert(
            name.split(' ').next().unwrap_or(name).to_string(),
            serde_json::json!({"mean": m, "std": s}),
        );
    }
    json.insert("episodes".into(), serde_json::json!(args.episodes));
    json.insert(
        "deterministic".into(),
        serde_json::json!(args.deterministic),
    );
    json.insert(
        "trained_episodes".into(),
        serde_json::json!(policy.episodes_trained),
    );
    files::write_atomic(&dir.join("eval.csv"), csv.as_bytes())?;
    files::write_atomic(
        &dir.join("eval.json"),
        serde_json::to_string_pretty(&json)?.as_bytes(),
    )?;

    let mode = if args.deterministic {
        "deterministic softmax(logits)"
    } else {
        "Gumbel-softmax samples"
    };
    say!(
        out,
        "{} after {} training episodes: {} evaluation episodes, {mode}",
        policy.config.resolved_label(),
        policy.episodes_trained,
        args.episodes
    );
    for (name, (m, s)) in &stats {
        say!(out, "  {name:<36} mean {m:>10.4}  std {s:>9.4}");
    }
    say!(
        out,
        "wrote {} and {}",
        dir.join("eval.csv").display(),
        dir.join("eval.json").display()
    );
    Ok(ExitCode::SUCCESS)
}

/// Plays one episode and writes it as an animated GIF.
pub fn render(args: &RenderArgs, out: &mut dyn Write) -> anyhow::Result<ExitCode> {
    let mut policy = evaluate::load_policy(&args.run)?;
    let opts = mpe::render::RenderOptions {
        width: args.size,
        height: args.size,
        ..Default::default()
    };
    let mut frames = Vec::new();
    let eps = policy.play(1, args.deterministic, args.seed, |env| {
        frames.push(env.render(&opts))
    })?;
    mpe::render::save_gif(&frames, &args.out, args.fps)?;
    say!(
        out,
        "wrote {} frames to {} (all-agent return {:.3})",
        frames.len(),
        args.out.display(),
        eps[0].return_all
    );
    Ok(ExitCode::SUCCESS)
}

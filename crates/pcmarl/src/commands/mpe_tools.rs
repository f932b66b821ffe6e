//! `pcmarl mpe verify | info | render`.

use std::io::Write;
use std::path::Path;
use std::process::ExitCode;

use super::say;
use crate::args::{random_episode_frames, EnvArgs, MpeCommand};

/// Replays every fixture `dir/index.json` lists; a listed fixture that is missing, cannot be
/// read or checks nothing counts as a failure, and so does a case file the index does not list.
pub fn verify(dir: &Path, out: &mut dyn Write) -> anyhow::Result<ExitCode> {
    let reports = mpe::conformance::replay_dir(dir).map_err(anyhow::Error::msg)?;
    let mut failed = 0;
    for r in &reports {
        match &r.mismatch {
            None => say!(out, "ok    {} ({} steps)", r.case_id, r.steps),
            Some(m) => {
                failed += 1;
                let name = r.path.file_name().unwrap_or_default().to_string_lossy();
                say!(out, "FAIL  {} ({name}): {m}", r.case_id);
            }
        }
    }
    say!(out, "{} passed, {} failed", reports.len() - failed, failed);
    Ok(if failed == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

/// Prints a scenario's agents and spaces.
pub fn info(env: &EnvArgs, out: &mut dyn Write) -> anyhow::Result<ExitCode> {
    let e = mpe::Env::new(env.config()?)?;
    say!(out, "{} ({})", e.config().scenario, e.config().flavour);
    for i in 0..e.num_agents() {
        say!(
            out,
            "  {:<18} obs {:>3}  action {}",
            e.agents()[i],
            e.obs_dim(i),
            e.action_space(i)
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// A random-action episode as a GIF (and PNG frames).
pub fn render(command: MpeCommand, out: &mut dyn Write) -> anyhow::Result<ExitCode> {
    let MpeCommand::Render {
        env,
        out: gif,
        png_dir,
        seed,
        steps,
        size,
        fps,
    } = command
    else {
        unreachable!("dispatched on MpeCommand::Render")
    };
    let frames = random_episode_frames(&env.config()?, seed, steps, size)?;
    mpe::render::save_gif(&frames, &gif, fps)?;
    if let Some(dir) = png_dir {
        std::fs::create_dir_all(&dir)
            .map_err(|e| anyhow::anyhow!("cannot create {}: {e}", dir.display()))?;
        for (k, f) in frames.iter().enumerate() {
            f.save_png(&dir.join(format!("frame_{k:03}.png")))?;
        }
    }
    say!(out, "wrote {} frames to {}", frames.len(), gif.display());
    Ok(ExitCode::SUCCESS)
}

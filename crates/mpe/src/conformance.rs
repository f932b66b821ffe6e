//! Replays recorded fixture files (`format: "mpe-fixture/1"`, from mpe2 or the original code)
//! and reports the first mismatch of each case. A fixture directory's `index.json` lists its
//! cases; [`replay_dir`] replays exactly those and fails the ones it cannot check.
//!
//! The contract: reset states (mpe2: drawn from the seed; openai: injected), every state after
//! every step and every observation bit for bit; rewards within `1e-12·max(1, |r|)` (numpy's
//! vectorised `exp` differs from libm by an ulp now and then; docs/environment.md, section 9).

use std::path::{Path, PathBuf};

use serde_json::Value;

use crate::scenarios::Goals;
use crate::{Action, Env, EnvConfig, Flavour};

/// Relative tolerance for rewards.
pub const REWARD_TOLERANCE: f64 = 1e-12;

/// The outcome of replaying one case file.
#[derive(Clone, Debug, PartialEq)]
pub struct CaseReport {
    /// The file replayed.
    pub path: PathBuf,
    /// Its `case_id`.
    pub case_id: String,
    /// Steps replayed (over all episodes).
    pub steps: usize,
    /// The first mismatch, or `None` if everything matched.
    pub mismatch: Option<String>,
}

impl CaseReport {
    /// Whether the case reproduced exactly.
    pub fn passed(&self) -> bool {
        self.mismatch.is_none()
    }
}

type Check = Result<(), String>;

fn field<'a>(v: &'a Value, key: &str) -> Result<&'a Value, String> {
    v.get(key).ok_or_else(|| format!("missing field `{key}`"))
}

fn f64_of(v: &Value) -> Result<f64, String> {
    v.as_f64()
        .ok_or_else(|| format!("expected a number, got {v}"))
}

fn vec_of(v: &Value) -> Result<Vec<f64>, String> {
    v.as_array()
        .ok_or_else(|| format!("expected a list, got {v}"))?
        .iter()
        .map(f64_of)
        .collect()
}

fn rows_of(v: &Value) -> Result<Vec<Vec<f64>>, String> {
    v.as_array()
        .ok_or_else(|| format!("expected a list of lists, got {v}"))?
        .iter()
        .map(vec_of)
        .collect()
}

fn pairs_of(v: &Value) -> Result<Vec<[f64; 2]>, String> {
    rows_of(v)?
        .into_iter()
        .map(|r| match r.as_slice() {
            &[x, y] => Ok([x, y]),
            _ => Err(format!("expected [x, y], got {r:?}")),
        })
        .collect()
}

fn same_bits(what: &str, got: &[f64], want: &[f64]) -> Check {
    if got.len() != want.len() {
        return Err(format!(
            "{what}: length {} vs expected {}",
            got.len(),
            want.len()
        ));
    }
    for (k, (g, w)) in got.iter().zip(want).enumerate() {
        if g.to_bits() != w.to_bits() {
            return Err(format!(
                "{what}[{k}] = {g:?}, expected {w:?} (differs by {:e})",
                g - w
            ));
        }
    }
    Ok(())
}

fn same_pairs(what: &str, got: &[[f64; 2]], want: &[[f64; 2]]) -> Check {
    if got.len() != want.len() {
        return Err(format!(
            "{what}: {} entries vs expected {}",
            got.len(),
            want.len()
        ));
    }
    for (k, (g, w)) in got.iter().zip(want).enumerate() {
        same_bits(&format!("{what}[{k}]"), g, w)?;
    }
    Ok(())
}

/// Builds the environment a case describes.
pub fn env_for_case(case: &Value) -> Result<Env, String> {
    let scenario = field(case, "scenario")?
        .as_str()
        .ok_or("`scenario` is not a string")?;
    let flavour = match case.get("flavour").and_then(Value::as_str) {
        Some(f) => f.parse::<Flavour>().map_err(|e| e.to_string())?,
        None => Flavour::Mpe2,
    };
    let mut config = EnvConfig::new(
        scenario.parse().map_err(|e: crate::Error| e.to_string())?,
        flavour,
    );
    if let Some(kwargs) = case.get("kwargs").and_then(Value::as_object) {
        for (k, v) in kwargs {
            let text = match v {
                Value::String(s) => s.clone(),
                other => other.to_string(),
            };
            config.set(k, &text).map_err(|e| e.to_string())?;
        }
    }
    Env::new(config).map_err(|e| e.to_string())
}

/// The hidden state a fixture records (`reset.scenario`, and `steps[i].scenario` where it changes
/// while stepping): not the respawn generator of collect_treasure or simple_line's direction.
fn goals_of(scenario: &Value) -> Goals {
    let idx = |k: &str| scenario.get(k).and_then(Value::as_u64).map(|x| x as usize);
    let list = |k: &str| {
        scenario
            .get(k)
            .and_then(Value::as_array)
            .cloned()
            .unwrap_or_default()
    };
    let mut goals = Goals {
        goal_landmark: idx("goal_landmark"),
        key_landmark: idx("key_landmark"),
        treasure_types: list("treasure_types")
            .iter()
            .filter_map(Value::as_u64)
            .map(|x| x as usize)
            .collect(),
        treasure_alive: list("treasure_alive")
            .iter()
            .filter_map(Value::as_bool)
            .collect(),
        holding: list("holding")
            .iter()
            .map(|h| h.as_u64().map(|x| x as usize))
            .collect(),
        ..Default::default()
    };
    match scenario.get("goal_b") {
        Some(Value::Array(b)) => {
            goals.goal_b = b
                .iter()
                .filter_map(Value::as_u64)
                .map(|x| x as usize)
                .collect()
        }
        Some(v) => goals.goal_landmark = v.as_u64().map(|x| x as usize),
        None => {}
    }
    goals
}

/// The recorded hidden state (if any) against the environment's.
fn check_goals(env: &Env, scenario: &Value, what: &str) -> Check {
    let want = goals_of(scenario);
    let got = Goals {
        respawn_rng: None,
        line_direction: None,
        ..env.get_state().goals
    };
    if want != Goals::default() && got != want {
        return Err(format!("{what}: goals {got:?}, expected {want:?}"));
    }
    Ok(())
}

fn check_obs(env: &Env, want: &Value, f64_obs: bool, what: &str) -> Check {
    let want = rows_of(want)?;
    let got = env.observations_f64();
    let mut off = 0;
    for (i, w) in want.iter().enumerate() {
        let d = env.obs_dim(i);
        let g = &got[off..off + d];
        off += d;
        let name = format!("{what} obs of {}", env.agents()[i]);
        if f64_obs {
            same_bits(&name, g, w)?;
        } else {
            let g32: Vec<f64> = g.iter().map(|&x| x as f32 as f64).collect();
            let w32: Vec<f64> = w.iter().map(|&x| x as f32 as f64).collect();
            same_bits(&name, &g32, &w32)?;
        }
    }
    if want.len() != env.num_agents() {
        return Err(format!(
            "{what}: {} observations for {} agents",
            want.len(),
            env.num_agents()
        ));
    }
    Ok(())
}

/// Positions, velocities and comm states: of every entity, or of the agents only where the
/// fixture lists only them (landmarks that never move).
fn check_state(env: &Env, state: &Value, what: &str) -> Check {
    let world = env.world();
    let pos = pairs_of(field(state, "p_pos")?)?;
    let n = if pos.len() == world.n_agents {
        world.n_agents
    } else {
        world.entities.len()
    };
    same_pairs(&format!("{what} p_pos"), &world.pos[..n], &pos)?;
    same_pairs(
        &format!("{what} p_vel"),
        &world.vel[..n],
        &pairs_of(field(state, "p_vel")?)?,
    )?;
    let comm = rows_of(field(state, "c")?)?;
    for (i, c) in comm.iter().enumerate() {
        same_bits(
            &format!("{what} c of {}", env.agents()[i]),
            world.comm_of(i),
            c,
        )?;
    }
    Ok(())
}

fn check_colors(env: &Env, scenario: &Value, what: &str) -> Check {
    if let Some(colors) = scenario.get("colors") {
        let colors = rows_of(colors)?;
        for (e, c) in env.world().entities.iter().zip(&colors) {
            same_bits(&format!("{what} colour of {}", e.name), &e.color, c)?;
        }
    }
    Ok(())
}

fn actions_of(env: &Env, v: &Value) -> Result<Vec<Action>, String> {
    v.as_array()
        .ok_or("`actions` is not a list")?
        .iter()
        .map(|a| match a {
            Value::Array(_) => Ok(Action::Continuous(
                vec_of(a)?.into_iter().map(|x| x as f32).collect(),
            )),
            other => other
                .as_u64()
                .map(|k| Action::Discrete(k as usize))
                .ok_or_else(|| format!("bad action {other}")),
        })
        .collect::<Result<Vec<_>, _>>()
        .and_then(|acts| {
            if acts.len() == env.num_agents() {
                Ok(acts)
            } else {
                Err(format!(
                    "{} actions for {} agents",
                    acts.len(),
                    env.num_agents()
                ))
            }
        })
}

fn bools_of(v: &Value) -> Result<Vec<bool>, String> {
    v.as_array()
        .ok_or("expected a list of booleans")?
        .iter()
        .map(|b| {
            b.as_bool()
                .ok_or_else(|| format!("expected a boolean, got {b}"))
        })
        .collect()
}

/// Replays one parsed case; returns the number of steps and the first mismatch. A case of
/// another format than [`FORMAT`], or one without episodes, is a mismatch.
pub fn replay_case(case: &Value) -> (usize, Check) {
    let mut steps = 0;
    let result = (|| -> Check {
        check_format(case)?;
        let mut env = env_for_case(case)?;
        let openai = env.config().flavour == Flavour::OpenAi;
        let names: Vec<String> = field(case, "agents")?
            .as_array()
            .ok_or("`agents` is not a list")?
            .iter()
            .map(|v| v.as_str().unwrap_or_default().to_string())
            .collect();
        if names != env.agents() {
            return Err(format!(
                "agent names {:?}, expected {names:?}",
                env.agents()
            ));
        }
        let f64_obs = case.get("obs_dtype").and_then(Value::as_str) == Some("float64");
        let episodes = field(case, "episodes")?
            .as_array()
            .ok_or("`episodes` is not a list")?;
        if episodes.is_empty() {
            return Err("`episodes` is empty: the case checks nothing".to_string());
        }
        for (ep, episode) in episodes.iter().enumerate() {
            let reset = field(episode, "reset")?;
            let scen = field(reset, "scenario")?;
            let what = format!("episode {ep} reset");
            if openai {
                // The original drew from numpy's legacy global generator: inject the recorded state.
                let state = field(reset, "state")?;
                let mut s = env.get_state();
                s.pos = pairs_of(field(state, "p_pos")?)?;
                s.vel = pairs_of(field(state, "p_vel")?)?;
                s.comm = rows_of(field(state, "c")?)?;
                s.goals = goals_of(scen);
                s.steps = 0;
                s.ended = false;
                env.set_state(&s).map_err(|e| format!("{what}: {e}"))?;
            } else {
                let seed = field(episode, "reset_seed")?.as_u64();
                env.reset(seed);
                check_goals(&env, scen, &what)?;
            }
            check_state(&env, field(reset, "state")?, &what)?;
            check_colors(&env, scen, &what)?;
            check_obs(&env, field(reset, "obs")?, f64_obs, &what)?;
            for step in field(episode, "steps")?
                .as_array()
                .ok_or("`steps` is not a list")?
            {
                let t = field(step, "t")?.as_u64().unwrap_or(0);
                let what = format!("episode {ep} step {t}");
                let actions = actions_of(&env, field(step, "actions")?)?;
                let out = env.step(&actions).map_err(|e| format!("{what}: {e}"))?;
                steps += 1;
                check_state(&env, field(step, "state")?, &what)?;
                if let Some(scen) = step.get("scenario") {
                    check_colors(&env, scen, &what)?;
                    check_goals(&env, scen, &what)?;
                }
                if let Some(obs) = step.get("obs").filter(|o| !o.is_null()) {
                    check_obs(&env, obs, f64_obs, &what)?;
                }
                let want = vec_of(field(step, "rewards")?)?;
                for (i, (g, w)) in out.rewards.iter().zip(&want).enumerate() {
                    if (g - w).abs() > REWARD_TOLERANCE * w.abs().max(1.0) {
                        return Err(format!(
                            "{what}: reward of {} = {g:?}, expected {w:?}",
                            env.agents()[i]
                        ));
                    }
                }
                if out.truncations != bools_of(field(step, "truncations")?)? {
                    return Err(format!("{what}: truncations {:?}", out.truncations));
                }
                if out.terminations != bools_of(field(step, "terminations")?)? {
                    return Err(format!("{what}: terminations {:?}", out.terminations));
                }
            }
        }
        Ok(())
    })();
    (steps, result)
}

/// The case-file format this replay reads.
pub const FORMAT: &str = "mpe-fixture/1";

/// The file of a fixture directory that lists its cases.
pub const INDEX: &str = "index.json";

fn read_json(path: &Path) -> Result<Value, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| format!("{} is not valid JSON: {e}", path.display()))
}

fn check_format(v: &Value) -> Check {
    match v.get("format").and_then(Value::as_str) {
        Some(FORMAT) => Ok(()),
        Some(other) => Err(format!(
            "unknown format `{other}`; this version reads `{FORMAT}`"
        )),
        None => Err(format!("no `format` field; expected `{FORMAT}`")),
    }
}

/// Replays one fixture file on its own (no index to compare with).
pub fn replay_file(path: &Path) -> CaseReport {
    let (case_id, steps, mismatch) = match read_json(path) {
        Ok(case) => {
            let id = case
                .get("case_id")
                .and_then(Value::as_str)
                .unwrap_or_default()
                .to_string();
            let (steps, r) = replay_case(&case);
            (id, steps, r.err())
        }
        Err(e) => (String::new(), 0, Some(e)),
    };
    CaseReport {
        path: path.to_path_buf(),
        case_id,
        steps,
        mismatch,
    }
}

/// What `index.json` says of one case: its file, id and size.
struct Listed {
    file: String,
    case_id: String,
    episodes: u64,
    steps_per_episode: u64,
}

/// The steps an episode of a case file records, and whether its last step terminated every agent.
fn episode_length(episode: &Value) -> (usize, bool) {
    let steps = episode.get("steps").and_then(Value::as_array);
    let terminated = steps
        .and_then(|s| s.last())
        .and_then(|s| s.get("terminations"))
        .and_then(Value::as_array)
        .is_some_and(|t| !t.is_empty() && t.iter().all(|x| x.as_bool() == Some(true)));
    (steps.map_or(0, Vec::len), terminated)
}

impl Listed {
    fn parse(entry: &Value) -> Result<Listed, String> {
        let text = |key: &str| {
            field(entry, key)?
                .as_str()
                .map(str::to_string)
                .ok_or_else(|| format!("`{key}` is not a string"))
        };
        let count = |key: &str| {
            field(entry, key)?
                .as_u64()
                .ok_or_else(|| format!("`{key}` is not a count"))
        };
        let file = text("file")?;
        if Path::new(&file).file_name().and_then(|f| f.to_str()) != Some(file.as_str())
            || file == INDEX
        {
            return Err(format!(
                "`file` must name a case file in the directory, got `{file}`"
            ));
        }
        Ok(Listed {
            file,
            case_id: text("case_id")?,
            episodes: count("episodes")?,
            steps_per_episode: count("steps_per_episode")?,
        })
    }

    /// Whether a case file holds what the index lists: the same id, episodes and steps.
    fn check(&self, case: &Value) -> Check {
        let id = case.get("case_id").and_then(Value::as_str).unwrap_or("");
        if id != self.case_id {
            return Err(format!(
                "the file's case_id is `{id}` but {INDEX} lists `{}`",
                self.case_id
            ));
        }
        // (steps, whether the last one terminated every agent) of each episode.
        let steps: Vec<(usize, bool)> = case
            .get("episodes")
            .and_then(Value::as_array)
            .map(|eps| eps.iter().map(episode_length).collect())
            .unwrap_or_default();
        let (episodes, per) = (self.episodes, self.steps_per_episode);
        // An episode that terminated (`terminate_on_success`) may end before the listed steps.
        let whole =
            |&(s, terminated): &(usize, bool)| s as u64 == per || terminated && (s as u64) < per;
        if steps.len() as u64 != episodes || !steps.iter().all(whole) {
            let steps: Vec<usize> = steps.iter().map(|&(s, _)| s).collect();
            return Err(format!(
                "the file has {} episode(s) of {steps:?} steps; {INDEX} lists {episodes} of {per} steps",
                steps.len()
            ));
        }
        Ok(())
    }

    /// Checks a case file against its entry, then replays it.
    fn replay(&self, case: &Value) -> (usize, Check) {
        match self.check(case) {
            Ok(()) => replay_case(case),
            Err(e) => (0, Err(e)),
        }
    }
}

/// Replays every case `index.json` lists, in its order. A listed case whose file is missing,
/// unreadable, of another format, empty or unlike its entry is a failed case; so is a case file
/// in the directory that the index does not list. The index itself must be readable.
pub fn replay_dir(dir: &Path) -> Result<Vec<CaseReport>, String> {
    let entries = std::fs::read_dir(dir)
        .map_err(|e| format!("cannot read directory {}: {e}", dir.display()))?;
    let index_path = dir.join(INDEX);
    let index = read_json(&index_path)
        .map_err(|e| format!("{e} (a fixture directory lists its cases in {INDEX})"))?;
    check_format(&index).map_err(|e| format!("{}: {e}", index_path.display()))?;
    let listed = field(&index, "cases")
        .and_then(|c| {
            c.as_array()
                .ok_or_else(|| "`cases` is not a list".to_string())
        })
        .map_err(|e| format!("{}: {e}", index_path.display()))?;
    if listed.is_empty() {
        return Err(format!("{} lists no cases", index_path.display()));
    }
    let mut files = std::collections::BTreeSet::new();
    let mut reports = Vec::with_capacity(listed.len());
    for (k, entry) in listed.iter().enumerate() {
        let report = match Listed::parse(entry) {
            Err(e) => CaseReport {
                path: index_path.clone(),
                case_id: entry
                    .get("case_id")
                    .and_then(Value::as_str)
                    .map_or_else(|| format!("{INDEX} entry {k}"), str::to_string),
                steps: 0,
                mismatch: Some(format!("{INDEX} entry {k}: {e}")),
            },
            Ok(listed) => {
                let path = dir.join(&listed.file);
                let (steps, result) = if !files.insert(listed.file.clone()) {
                    (0, Err(format!("{INDEX} lists {} twice", listed.file)))
                } else {
                    match read_json(&path) {
                        Ok(case) => listed.replay(&case),
                        Err(e) => (0, Err(format!("listed in {INDEX}, but {e}"))),
                    }
                };
                CaseReport {
                    path,
                    case_id: listed.case_id,
                    steps,
                    mismatch: result.err(),
                }
            }
        };
        reports.push(report);
    }
    let mut unlisted: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "json"))
        .filter(|p| {
            let name = p.file_name().and_then(|f| f.to_str()).unwrap_or_default();
            name != INDEX && !files.contains(name)
        })
        .collect();
    unlisted.sort();
    for path in unlisted {
        // A JSON file with a case id is a case the index forgot; other JSON (the RNG vectors of
        // rng_numpy_pcg64.json) is not a case.
        if let Some(id) = read_json(&path)
            .ok()
            .and_then(|v| v.get("case_id").and_then(Value::as_str).map(str::to_string))
        {
            reports.push(CaseReport {
                path,
                case_id: id,
                steps: 0,
                mismatch: Some(format!(
                    "a case file that {INDEX} does not list; add it to the index or remove it"
                )),
            });
        }
    }
    Ok(reports)
}

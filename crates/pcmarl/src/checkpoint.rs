//! Checkpoints: every network, target and optimiser tensor, the replay buffer, every random
//! state and counter, and metadata, in one safetensors file (a format that cannot run code on
//! load), written atomically (temporary file, fsync, rename), with a BLAKE3 digest of every
//! tensor and of the metadata that each load verifies.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context};
use learners::{Learner, LearnerState, Replay, ReplayArrays, ReplayColumns};
use safetensors::tensor::{Dtype, Metadata, SafeTensors, TensorInfo, TensorView};
use serde::{Deserialize, Serialize};

use crate::config::TrainConfig;

use crate::unbuffered::SequentialFile;

/// Format tag stored in every checkpoint.
pub const FORMAT: &str = "pcmarl-checkpoint/2";
/// Name of the 32-byte tensor that holds the digest (a tensor, not a metadata entry: the
/// metadata map is written in no fixed order, and a checkpoint must be the same bytes every time).
const DIGEST_TENSOR: &str = "digest.blake3";
/// The file name of a run's checkpoint.
pub const FILE: &str = "checkpoint.safetensors";

/// The environment's dynamic state, in a serialisable form.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EnvState {
    /// Entity positions.
    pub pos: Vec<[f64; 2]>,
    /// Entity velocities.
    pub vel: Vec<[f64; 2]>,
    /// Agents' comm states.
    pub comm: Vec<Vec<f64>>,
    /// Goal landmark index, if the scenario has one.
    pub goal_landmark: Option<usize>,
    /// Key landmark index (simple_crypto).
    pub key_landmark: Option<usize>,
    /// Per-agent goals (simple_reference).
    pub goal_b: Vec<usize>,
    /// Each treasure's type (collect_treasure; absent for the other scenarios).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub treasure_types: Vec<usize>,
    /// Whether each treasure is on the field (collect_treasure).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub treasure_alive: Vec<bool>,
    /// The treasure type each collector holds (collect_treasure).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub holding: Vec<Option<usize>>,
    /// The generator treasures respawn from (collect_treasure).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub respawn_rng: Option<RngState>,
    /// The direction of the line of targets (simple_line).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub line_direction: Option<[f64; 2]>,
    /// Steps of the episode in progress.
    pub steps: usize,
    /// Whether that episode ended.
    pub ended: bool,
    /// PCG64 state, hexadecimal.
    pub rng_state: String,
    /// PCG64 increment, hexadecimal.
    pub rng_inc: String,
    /// The buffered 32-bit half of the last output, if any.
    pub rng_buffered: Option<u32>,
}

/// A generator's state in a serialisable form (PCG64 state and increment in hexadecimal, the
/// buffered 32-bit half of the last output).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RngState {
    /// PCG64 state, hexadecimal.
    pub state: String,
    /// PCG64 increment, hexadecimal.
    pub inc: String,
    /// The buffered 32-bit half of the last output, if any.
    pub buffered: Option<u32>,
}

impl RngState {
    fn of(rng: &mpe::rng::Rng) -> Self {
        let (state, inc, buffered) = rng.to_raw();
        RngState {
            state: format!("{state:032x}"),
            inc: format!("{inc:032x}"),
            buffered,
        }
    }

    fn rng(&self) -> anyhow::Result<mpe::rng::Rng> {
        let hex = |s: &str| {
            u128::from_str_radix(s, 16).with_context(|| format!("bad generator state {s:?}"))
        };
        Ok(mpe::rng::Rng::from_raw(
            hex(&self.state)?,
            hex(&self.inc)?,
            self.buffered,
        ))
    }
}

impl EnvState {
    /// Captures an environment's state.
    pub fn of(env: &mpe::Env) -> Self {
        let s = env.get_state();
        let rng = RngState::of(&s.rng);
        EnvState {
            pos: s.pos,
            vel: s.vel,
            comm: s.comm,
            goal_landmark: s.goals.goal_landmark,
            key_landmark: s.goals.key_landmark,
            goal_b: s.goals.goal_b,
            treasure_types: s.goals.treasure_types,
            treasure_alive: s.goals.treasure_alive,
            holding: s.goals.holding,
            respawn_rng: s.goals.respawn_rng.as_ref().map(RngState::of),
            line_direction: s.goals.line_direction,
            steps: s.steps,
            ended: s.ended,
            rng_state: rng.state,
            rng_inc: rng.inc,
            rng_buffered: rng.buffered,
        }
    }

    /// Restores it into an environment of the same scenario and sizes.
    pub fn restore(&self, env: &mut mpe::Env) -> anyhow::Result<()> {
        let rng = RngState {
            state: self.rng_state.clone(),
            inc: self.rng_inc.clone(),
            buffered: self.rng_buffered,
        };
        let state = mpe::WorldState {
            pos: self.pos.clone(),
            vel: self.vel.clone(),
            comm: self.comm.clone(),
            goals: mpe::Goals {
                goal_landmark: self.goal_landmark,
                key_landmark: self.key_landmark,
                goal_b: self.goal_b.clone(),
                treasure_types: self.treasure_types.clone(),
                treasure_alive: self.treasure_alive.clone(),
                holding: self.holding.clone(),
                respawn_rng: self.respawn_rng.as_ref().map(RngState::rng).transpose()?,
                line_direction: self.line_direction,
            },
            steps: self.steps,
            ended: self.ended,
            rng: rng.rng()?,
        };
        env.set_state(&state)?;
        Ok(())
    }
}

/// What a checkpoint keeps of an own environment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExternalEnv {
    /// Its random state between episodes, as it describes itself (for a PettingZoo
    /// environment, the state of its `np_random` generator, as JSON); `None` where it keeps
    /// none that can be read, and a resumed run reseeds it.
    pub state: Option<String>,
    /// Each agent's observation and action spaces, as JSON: what a policy loaded without the
    /// environment needs to map the actors' outputs to actions.
    pub spaces: String,
}

/// Everything in a checkpoint except the tensors.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Meta {
    /// [`FORMAT`].
    pub format: String,
    /// Version of the program that wrote it.
    pub version: String,
    /// The run's resolved config.
    pub config: TrainConfig,
    /// Agent names.
    pub agents: Vec<String>,
    /// Team of each agent.
    pub adversary: Vec<bool>,
    /// Observation sizes.
    pub obs_dims: Vec<usize>,
    /// Action sizes.
    pub action_dims: Vec<usize>,
    /// Episodes finished (and rows in episodes.csv).
    pub episodes_done: usize,
    /// Environment steps taken.
    pub global_step: u64,
    /// The learner's random state and counters.
    pub learner_rng: [u64; 4],
    /// Critic updates per agent.
    pub critic_updates: Vec<u64>,
    /// Adam step counts per agent (actor, then critics).
    pub adam_steps: Vec<Vec<u64>>,
    /// The particle environment (absent for a run on an own environment).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub env: Option<EnvState>,
    /// An own environment (a run of `pcmarl.Trainer`; absent for the particle environments).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub external: Option<ExternalEnv>,
    /// Stored transitions.
    pub replay_len: usize,
    /// Next replay row to write.
    pub replay_pos: usize,
    /// Replay capacity.
    pub replay_capacity: usize,
}

impl Meta {
    /// Refuses metadata that no run with `config` could have written (read from `path`): the
    /// digest proves only that the bytes are what was written, so the counters are checked
    /// against each other before they decide how a run continues.
    pub fn check_consistent(&self, config: &TrainConfig, path: &Path) -> anyhow::Result<()> {
        let bad = |why: String| {
            anyhow::anyhow!(
                "{} is not a usable checkpoint: {why}; resume from a copy, or delete the run directory to train again",
                path.display()
            )
        };
        let most = (self.episodes_done as u128) * config.episode_len as u128;
        // An own environment may end episodes early; a particle environment runs every one
        // for `episode_len` steps.
        let least = match self.external {
            Some(_) => self.episodes_done as u128,
            None => most,
        };
        let steps = u128::from(self.global_step);
        if self.episodes_done > config.episodes || steps < least || steps > most {
            return Err(bad(format!(
                "it records {} episodes and {} environment steps, which a run of {} episodes of {} steps cannot reach",
                self.episodes_done, self.global_step, config.episodes, config.episode_len
            )));
        }
        let capacity = config.buffer as u128;
        let expect_len = steps.min(capacity);
        let expect_pos = if capacity == 0 { 0 } else { steps % capacity };
        if self.replay_capacity as u128 != capacity
            || self.replay_len as u128 != expect_len
            || self.replay_pos as u128 != expect_pos
        {
            return Err(bad(format!(
                "its replay buffer counters (length {}, position {}, capacity {}) do not follow from its {} steps and `buffer` = {}",
                self.replay_len, self.replay_pos, self.replay_capacity, self.global_step, config.buffer
            )));
        }
        if self.learner_rng == [0; 4] {
            return Err(bad(
                "its learner generator state is all zero, which xoshiro256 never reaches".into(),
            ));
        }
        Ok(())
    }

    /// The learner state stored in this checkpoint.
    pub fn learner_state(&self) -> LearnerState {
        LearnerState {
            rng: self.learner_rng,
            critic_updates: self.critic_updates.clone(),
            adam_steps: self.adam_steps.clone(),
        }
    }
}

/// A loaded checkpoint.
pub struct Checkpoint {
    /// Metadata.
    pub meta: Meta,
    /// Learner tensors by name.
    pub tensors: HashMap<String, Vec<f32>>,
    /// Replay rows `[0, replay_len)`: observations, actions, rewards, next observations.
    pub replay_f32: HashMap<String, Vec<f32>>,
    /// Replay done flags.
    pub replay_dones: Vec<u8>,
}

fn f32_bytes(v: &[f32]) -> &[u8] {
    bytemuck::cast_slice(v)
}

/// Writes a checkpoint to `dir/checkpoint.safetensors` atomically.
pub fn save(
    dir: &Path,
    meta: &Meta,
    learner: &Learner<f32>,
    replay: &Replay,
) -> anyhow::Result<PathBuf> {
    Snapshot::of(meta, learner, replay).save(dir)
}

/// Everything a checkpoint file holds, copied out of the learner and the replay buffer (so
/// that the file can be written on another thread while training goes on).
pub struct Snapshot {
    meta: Meta,
    learner: Vec<(String, Vec<f32>)>,
    /// The widths of an observation row, an action row and a reward row.
    widths: [usize; 3],
    replay: ReplayColumns,
    /// [`Replay::pushes`] when `replay` was copied.
    pushes: u64,
}

impl Snapshot {
    /// The state to checkpoint, as it is now (the replay rows copied out field by field).
    pub fn of(meta: &Meta, learner: &Learner<f32>, replay: &Replay) -> Snapshot {
        Snapshot {
            meta: meta.clone(),
            learner: Self::tensors(learner),
            widths: Self::widths(replay),
            replay: replay.columns(),
            pushes: replay.pushes(),
        }
    }

    /// Makes this snapshot what [`Snapshot::of`] would give now, in its own memory: of the
    /// replay only the rows pushed since it was taken are copied ([`Replay::refresh_columns`]),
    /// so a run's later checkpoints cost the main thread a fraction of the first one's copy
    /// (the networks, a few megabytes, are copied afresh).
    pub fn refresh(&mut self, meta: &Meta, learner: &Learner<f32>, replay: &Replay) {
        self.meta = meta.clone();
        self.learner = Self::tensors(learner);
        self.widths = Self::widths(replay);
        replay.refresh_columns(&mut self.replay, self.pushes);
        self.pushes = replay.pushes();
    }

    fn tensors(learner: &Learner<f32>) -> Vec<(String, Vec<f32>)> {
        let mut tensors = Vec::new();
        learner.visit_tensors(|name, t| tensors.push((format!("learner.{name}"), t.to_vec())));
        tensors
    }

    fn widths(replay: &Replay) -> [usize; 3] {
        [
            replay.obs(0).len(),
            replay.actions(0).len(),
            replay.agents(),
        ]
    }

    /// Writes it to `dir/checkpoint.safetensors` atomically (temporary file, fsync, rename);
    /// on failure the previous checkpoint is kept.
    pub fn save(&self, dir: &Path) -> anyhow::Result<PathBuf> {
        let [ow, aw, n] = self.widths;
        let rows = self.replay.len;
        let mut views: Vec<(String, TensorView<'_>)> = Vec::new();
        for (name, t) in &self.learner {
            views.push((
                name.clone(),
                TensorView::new(Dtype::F32, vec![t.len()], f32_bytes(t))?,
            ));
        }
        let ReplayColumns {
            obs,
            actions,
            rewards,
            next_obs,
            dones,
            ..
        } = &self.replay;
        let replay_parts: [(&str, &[f32], usize); 4] = [
            ("replay.obs", obs, ow),
            ("replay.actions", actions, aw),
            ("replay.rewards", rewards, n),
            ("replay.next_obs", next_obs, ow),
        ];
        for (name, data, w) in replay_parts {
            views.push((
                name.to_string(),
                TensorView::new(Dtype::F32, vec![rows, w], f32_bytes(data))?,
            ));
        }
        views.push((
            "replay.dones".to_string(),
            TensorView::new(Dtype::U8, vec![rows, n], dones)?,
        ));
        let meta_json = serde_json::to_string(&self.meta)?;
        let hash = digest(
            &meta_json,
            views
                .iter()
                .map(|(n, v)| (n.as_str(), v.dtype(), v.shape(), v.data())),
        );
        views.push((
            DIGEST_TENSOR.to_string(),
            TensorView::new(Dtype::U8, vec![hash.len()], &hash)?,
        ));
        let mut info = HashMap::new();
        info.insert("pcmarl".to_string(), meta_json);
        let path = dir.join(FILE);
        let tmp = durable::temporary(&path);
        let written = (|| -> anyhow::Result<()> {
            let (head, tensors) = safetensors_layout(views, info)?;
            let mut file = SequentialFile::create(&tmp)?;
            file.write_all(&head)?;
            for t in &tensors {
                file.write_all(t.data())?;
            }
            file.finish()?;
            Ok(())
        })();
        if let Err(e) = written {
            let _ = std::fs::remove_file(&tmp);
            bail!(
                "cannot write checkpoint {}: {e:#}; the previous checkpoint (if any) is kept",
                tmp.display()
            );
        }
        durable::rename(&tmp, &path)?;
        Ok(path)
    }
}

/// What `safetensors::serialize` writes for these tensors, in two parts: the bytes before
/// the data (the header's length as a little-endian u64, then the JSON header padded with
/// spaces to a multiple of 8) and the tensors in the order their data follows (descending
/// alignment of their type, then name). Written out one after the other, they are the file
/// the crate would write, byte for byte (the test `layout_is_the_bytes_of_safetensors`), so
/// that the checkpoint can go to disk in large direct writes ([`SequentialFile`]).
fn safetensors_layout<'a>(
    views: Vec<(String, TensorView<'a>)>,
    info: HashMap<String, String>,
) -> anyhow::Result<(Vec<u8>, Vec<TensorView<'a>>)> {
    let mut views = views;
    views.sort_by(|(a, l), (b, r)| r.dtype().cmp(&l.dtype()).then(a.cmp(b)));
    let mut offset = 0;
    let mut entries = Vec::with_capacity(views.len());
    for (name, v) in &views {
        let n = v.data().len();
        entries.push((
            name.clone(),
            TensorInfo {
                dtype: v.dtype(),
                shape: v.shape().to_vec(),
                data_offsets: (offset, offset + n),
            },
        ));
        offset += n;
    }
    let metadata = Metadata::new(Some(info), entries).map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut json = serde_json::to_string(&metadata)?.into_bytes();
    json.resize(json.len().next_multiple_of(8), b' ');
    let mut head = (json.len() as u64).to_le_bytes().to_vec();
    head.extend(json);
    Ok((head, views.into_iter().map(|(_, v)| v).collect()))
}

/// The digest of a checkpoint: its metadata text and every other tensor (name, type, shape,
/// bytes), in name order, as BLAKE3.
fn digest<'a>(
    meta_json: &str,
    tensors: impl Iterator<Item = (&'a str, Dtype, &'a [usize], &'a [u8])>,
) -> [u8; 32] {
    let mut tensors: Vec<_> = tensors.filter(|t| t.0 != DIGEST_TENSOR).collect();
    tensors.sort_by(|a, b| a.0.cmp(b.0));
    let mut h = blake3::Hasher::new();
    h.update(&(meta_json.len() as u64).to_le_bytes());
    h.update(meta_json.as_bytes());
    for (name, dtype, shape, data) in tensors {
        h.update(&(name.len() as u64).to_le_bytes());
        h.update(name.as_bytes());
        h.update(format!("{dtype:?}").as_bytes());
        for d in shape {
            h.update(&(*d as u64).to_le_bytes());
        }
        h.update(&(data.len() as u64).to_le_bytes());
        h.update(data);
    }
    *h.finalize().as_bytes()
}

/// The checkpoint of the run directory `dir`: `None` when it has none; an error when the name
/// is there but is no regular file (a dangling link, a FIFO, a directory), named as such.
pub fn find(dir: &Path) -> anyhow::Result<Option<PathBuf>> {
    let path = dir.join(FILE);
    match std::fs::symlink_metadata(&path) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => bail!("cannot read checkpoint {}: {e}", path.display()),
        Ok(_) => {
            regular_file(&path)?;
            Ok(Some(path))
        }
    }
}

/// Refuses a checkpoint path that is not a regular file (reading a FIFO would block for ever).
fn regular_file(path: &Path) -> anyhow::Result<()> {
    match std::fs::metadata(path) {
        Ok(m) if m.is_file() => Ok(()),
        Ok(_) => bail!(
            "{} is not a regular file (a FIFO, device or directory); a checkpoint is a file pcmarl wrote",
            path.display()
        ),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => match std::fs::read_link(path) {
            Ok(target) => bail!(
                "{} is a link to {} that leads nowhere; restore the checkpoint it pointed to, or delete the run directory to train again",
                path.display(),
                target.display()
            ),
            Err(_) => bail!("cannot read checkpoint {}: {e}", path.display()),
        },
        Err(e) => bail!("cannot read checkpoint {}: {e}", path.display()),
    }
}

/// Reads a checkpoint file; a file that is not a pcmarl checkpoint is refused with the reason.
pub fn load(path: &Path) -> anyhow::Result<Checkpoint> {
    regular_file(path)?;
    let bytes = std::fs::read(path)
        .with_context(|| format!("cannot read checkpoint {}", path.display()))?;
    let bad = |why: String| anyhow::anyhow!("{} is not a usable checkpoint: {why}", path.display());
    let (_, header) =
        SafeTensors::read_metadata(&bytes).map_err(|e| bad(format!("corrupt file ({e})")))?;
    let json = header
        .metadata()
        .as_ref()
        .and_then(|m| m.get("pcmarl"))
        .ok_or_else(|| bad("no pcmarl metadata".into()))?;
    let st = SafeTensors::deserialize(&bytes).map_err(|e| bad(format!("corrupt file ({e})")))?;
    let views = st.tensors();
    let stored = views
        .iter()
        .find(|(n, _)| n == DIGEST_TENSOR)
        .map(|(_, v)| v.data().to_vec())
        .ok_or_else(|| bad("no digest: written by an older pcmarl, or not by pcmarl".into()))?;
    let computed = digest(
        json,
        views
            .iter()
            .map(|(n, v)| (n.as_str(), v.dtype(), v.shape(), v.data())),
    );
    if computed[..] != stored[..] {
        bail!(bad(
            "its contents do not match its digest (the file is corrupt or was changed); resume from a copy, or delete the run directory to train again".into()
        ));
    }
    let meta: Meta =
        serde_json::from_str(json).map_err(|e| bad(format!("unreadable metadata ({e})")))?;
    if meta.format != FORMAT {
        bail!(bad(format!(
            "format {:?}, expected {FORMAT:?}",
            meta.format
        )));
    }
    let mut tensors = HashMap::new();
    let mut replay_f32 = HashMap::new();
    let mut replay_dones = Vec::new();
    for (name, view) in views {
        match view.dtype() {
            Dtype::F32 => {
                let v: Vec<f32> = view
                    .data()
                    .chunks_exact(4)
                    .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                    .collect();
                match name.strip_prefix("learner.") {
                    Some(n) => {
                        tensors.insert(n.to_string(), v);
                    }
                    None => {
                        replay_f32.insert(name, v);
                    }
                }
            }
            Dtype::U8 if name == "replay.dones" => replay_dones = view.data().to_vec(),
            Dtype::U8 if name == DIGEST_TENSOR => {}
            other => bail!(bad(format!("unexpected tensor {name} of type {other:?}"))),
        }
    }
    if let Some(d) = replay_dones.iter().find(|&&d| d > 1) {
        bail!(bad(format!("a replay done flag is {d}; flags are 0 or 1")));
    }
    Ok(Checkpoint {
        meta,
        tensors,
        replay_f32,
        replay_dones,
    })
}

impl Checkpoint {
    /// Copies the tensors into a learner built from the same config; a shape mismatch is refused
    /// with the tensor's name and both sizes.
    pub fn restore_learner(&self, learner: &mut Learner<f32>) -> anyhow::Result<()> {
        let mut problem = None;
        let mut seen = 0;
        learner.visit_tensors_mut(|name, t| {
            if problem.is_some() {
                return;
            }
            match self.tensors.get(name) {
                Some(v) if v.len() == t.len() => {
                    t.copy_from_slice(v);
                    seen += 1;
                }
                Some(v) => {
                    problem = Some(format!(
                        "tensor {name} has {} values in the checkpoint but {} in this learner (observation/action sizes or network widths differ)",
                        v.len(),
                        t.len()
                    ))
                }
                None => problem = Some(format!("tensor {name} is missing (different algorithm or number of critics?)")),
            }
        });
        if let Some(p) = problem {
            bail!("checkpoint does not fit: {p}");
        }
        if seen != self.tensors.len() {
            bail!(
                "checkpoint does not fit: it holds {} learner tensors, this learner has {seen}",
                self.tensors.len()
            );
        }
        learner
            .set_state(&self.meta.learner_state())
            .map_err(|e| anyhow::anyhow!("checkpoint does not fit: {e}"))?;
        Ok(())
    }

    /// Refills a replay buffer of the same capacity and sizes.
    pub fn restore_replay(&self, replay: &mut Replay) -> anyhow::Result<()> {
        let m = &self.meta;
        if m.replay_capacity != replay.capacity() {
            bail!(
                "checkpoint does not fit: replay capacity {} in the checkpoint, {} in the config",
                m.replay_capacity,
                replay.capacity()
            );
        }
        let field = |name: &str, width: usize| -> anyhow::Result<&[f32]> {
            let rows = self
                .replay_f32
                .get(name)
                .ok_or_else(|| anyhow::anyhow!("checkpoint does not fit: no {name}"))?;
            if rows.len() != m.replay_len * width {
                bail!(
                    "checkpoint does not fit: {name} has {} values, expected {}",
                    rows.len(),
                    m.replay_len * width
                );
            }
            Ok(rows)
        };
        let (ow, aw) = (replay.obs(0).len(), replay.actions(0).len());
        let (obs, actions, rewards, next_obs) = (
            field("replay.obs", ow)?,
            field("replay.actions", aw)?,
            field("replay.rewards", replay.agents())?,
            field("replay.next_obs", ow)?,
        );
        if self.replay_dones.len() != m.replay_len * replay.agents() {
            bail!(
                "checkpoint does not fit: replay.dones has {} values",
                self.replay_dones.len()
            );
        }
        replay
            .restore(ReplayArrays {
                len: m.replay_len,
                pos: m.replay_pos,
                obs,
                actions,
                rewards,
                next_obs,
                dones: &self.replay_dones,
            })
            .map_err(|e| anyhow::anyhow!("checkpoint does not fit: {e}"))?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_is_the_bytes_of_safetensors() {
        let floats: Vec<f32> = (0..37).map(|i| i as f32 * 0.5 - 3.0).collect();
        let more: Vec<f32> = vec![1.5; 6];
        let bytes: Vec<u8> = (0..11).collect();
        let views = || {
            vec![
                (
                    "b.floats".to_string(),
                    TensorView::new(Dtype::F32, vec![37], f32_bytes(&floats)).unwrap(),
                ),
                (
                    "a.bytes".to_string(),
                    TensorView::new(Dtype::U8, vec![11], &bytes).unwrap(),
                ),
                (
                    "a.more".to_string(),
                    TensorView::new(Dtype::F32, vec![2, 3], f32_bytes(&more)).unwrap(),
                ),
            ]
        };
        let info = HashMap::from([("pcmarl".to_string(), "{\"x\": 1}".to_string())]);
        let (mut file, tensors) = safetensors_layout(views(), info.clone()).unwrap();
        for t in &tensors {
            file.extend_from_slice(t.data());
        }
        assert_eq!(file, safetensors::serialize(views(), Some(info)).unwrap());
    }

    /// Hidden state changed while stepping (collect_treasure) or drawn at reset (simple_line)
    /// survives the metadata's JSON, and scenarios without it write no such keys.
    #[test]
    fn env_state_keeps_every_scenarios_hidden_state() {
        for (name, keys) in [
            ("collect_treasure", &["treasure_types", "respawn_rng"][..]),
            ("simple_line", &["line_direction"][..]),
            ("simple_spread", &[][..]),
        ] {
            let args = [("continuous_actions", "true")];
            let mut env = mpe::Env::from_args(name, mpe::Flavour::Mpe2, &args).unwrap();
            let mut copy = env.clone();
            env.reset(Some(2));
            let act = |k: usize, env: &mpe::Env| -> Vec<mpe::Action> {
                (0..env.num_agents())
                    .map(|i| {
                        let v = (0..5).map(|j| ((k + i + j) % 4) as f32 / 3.0).collect();
                        mpe::Action::Continuous(v)
                    })
                    .collect()
            };
            for k in 0..10 {
                env.step(&act(k, &env)).unwrap();
            }
            let json = serde_json::to_string(&EnvState::of(&env)).unwrap();
            for key in ["treasure_types", "respawn_rng", "line_direction"] {
                assert_eq!(json.contains(key), keys.contains(&key), "{name}: {json}");
            }
            let state: EnvState = serde_json::from_str(&json).unwrap();
            state.restore(&mut copy).unwrap();
            for k in 10..25 {
                assert_eq!(
                    env.step(&act(k, &env)).unwrap(),
                    copy.step(&act(k, &copy)).unwrap()
                );
            }
        }
    }
}

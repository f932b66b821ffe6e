//! The random draws an agent's update makes before its passes, laid out on the learner's one
//! random stream ([`DrawPlan`]), and made either in order or in chunks side by side
//! ([`Draws::make`]). A chunk starts from the stream's state at its first value, reached by a
//! [`Jump`] instead of by the calls before it, so every value is the one the stream drawn in
//! order puts there: the same numbers, in the same places, for any number of chunks.

use std::ops::Range;
use std::sync::Mutex;

use smallvec::SmallVec;

use crate::gumbel;
use crate::kernels::par;
use crate::noise;
use crate::real::Real;
use crate::replay::Replay;
use crate::rng::{Jump, Rng};

/// The draws of an agent's update before its passes (`Learner::draw_plan`), in this order:
/// its B minibatch indices, uniform with replacement; (only with `on_replay_actions`) the
/// normals of the noise on each replay action it sees; for each agent seen, the uniforms of
/// its target action's soft sample (a simplex agent's only: a
/// [`Box`](crate::ActionKind::Box) agent's target action `tanh(μ′(o′))` draws none), then its
/// smoothing normals.
#[derive(Clone, Debug)]
pub(crate) struct DrawPlan {
    /// Minibatch rows B.
    pub batch: usize,
    /// For each agent the critic sees, its `B × A_k` region of the noise buffers.
    pub regions: SmallVec<[Range<usize>; 8]>,
    /// For each region, whether its target action is a soft sample whose uniforms are drawn.
    pub sampled: SmallVec<[bool; 8]>,
    /// Target policy smoothing.
    pub smoothing: bool,
    /// The same noise on the replay actions (`on_replay_actions`).
    pub replay_smoothing: bool,
}

/// Where the values of one segment of the stream go.
#[derive(Clone, Debug)]
enum Dest {
    /// The minibatch indices.
    Indices,
    /// The uniforms of target actions' soft samples: this range of the target uniforms.
    Uniforms(Range<usize>),
    /// Normals, by Box–Muller from the segment's uniforms (kept in the scratch buffer from
    /// `scratch` on): this range of the replay actions' noise, or of the target actions'.
    Normals {
        range: Range<usize>,
        scratch: usize,
        replay: bool,
    },
}

/// A run of consecutive values of the stream: `len` of them from value `start` on (counted
/// from the draws' first value).
#[derive(Clone, Debug)]
struct Segment {
    start: usize,
    len: usize,
    into: Dest,
}

/// Inline room for eight agents seen, with both kinds of noise.
type Segments = SmallVec<[Segment; 32]>;

impl DrawPlan {
    /// The segments of the stream in the order of the draws, and the number of values in all.
    /// Normals take an even number of uniforms (pairs; an odd last entry uses one of a pair).
    fn layout(&self) -> (Segments, usize) {
        assert_eq!(
            self.sampled.len(),
            self.regions.len(),
            "one flag per region"
        );
        let mut segments = Segments::new();
        let (mut at, mut scratch) = (0, 0);
        let mut push = |into: Dest, len: usize| {
            segments.push(Segment {
                start: at,
                len,
                into,
            });
            at += len;
        };
        push(Dest::Indices, self.batch);
        let pairs = |r: &Range<usize>| 2 * r.len().div_ceil(2);
        if self.replay_smoothing {
            for r in &self.regions {
                let range = r.clone();
                push(
                    Dest::Normals {
                        range,
                        scratch,
                        replay: true,
                    },
                    pairs(r),
                );
                scratch += pairs(r);
            }
        }
        for (r, &sampled) in self.regions.iter().zip(&self.sampled) {
            if sampled {
                push(Dest::Uniforms(r.clone()), r.len());
            }
            if self.smoothing {
                let range = r.clone();
                push(
                    Dest::Normals {
                        range,
                        scratch,
                        replay: false,
                    },
                    pairs(r),
                );
                scratch += pairs(r);
            }
        }
        (segments, at)
    }
}

/// The buffers the draws fill (each chunk writes its own values of them).
pub(crate) struct Outputs<'a, T> {
    /// B minibatch indices.
    pub indices: &'a mut [usize],
    /// The target actions' uniforms, all agents' regions.
    pub uniforms: &'a mut [T],
    /// The target actions' smoothing normals, the same regions.
    pub target_noise: &'a mut [f32],
    /// The replay actions' normals, the same regions.
    pub replay_noise: &'a mut [f32],
    /// The uniforms behind the normals: twice the regions' total plus two per region.
    pub scratch: &'a mut [f32],
}

/// The parts of the draws' parallel call, one per chunk: for each buffer of [`Outputs`], the
/// places of the chunk's values in it, in the order of the segments.
type Places<'w, T> = (
    par::Ranges<'w, usize>,
    par::Ranges<'w, T>,
    par::Ranges<'w, f32>,
    par::Ranges<'w, f32>,
    par::Ranges<'w, f32>,
);

impl Dest {
    /// Where values `v` of the segment (counted from its start) go in the target uniforms.
    fn uniforms(&self, v: Range<usize>) -> Option<Range<usize>> {
        match self {
            Dest::Uniforms(r) => Some(r.start + v.start..r.start + v.end),
            _ => None,
        }
    }

    /// Where the normals from the uniforms `v` go in the replay actions' noise (`replay`) or
    /// the target actions' (an odd last entry takes one of a pair).
    fn normals(&self, replay: bool, v: Range<usize>) -> Option<Range<usize>> {
        match self {
            Dest::Normals {
                range, replay: r, ..
            } if *r == replay => Some(range.start + v.start..range.start + v.end.min(range.len())),
            _ => None,
        }
    }

    /// Where the uniforms `v` behind normals go in the scratch buffer.
    fn scratch(&self, v: Range<usize>) -> Option<Range<usize>> {
        match self {
            Dest::Normals { scratch, .. } => Some(scratch + v.start..scratch + v.end),
            _ => None,
        }
    }
}

/// For each chunk `c` (the values `bounds[c]..bounds[c + 1]` of the stream) and each segment
/// it meets, in order: `(c, segment, the segment's values in the chunk, from its start)`.
fn meetings<'a>(
    segments: &'a [Segment],
    bounds: &'a [usize],
) -> impl Iterator<Item = (usize, &'a Segment, Range<usize>)> + 'a {
    (0..bounds.len() - 1).flat_map(move |c| {
        segments.iter().filter_map(move |s| {
            let (a, b) = (bounds[c].max(s.start), bounds[c + 1].min(s.start + s.len));
            (a < b).then(|| (c, s, a - s.start..b - s.start))
        })
    })
}

/// At most this many chunks (more would gain little, and the bounds stay inline).
const MAX_CHUNKS: usize = 16;

/// The jumps to the chunks' first values, kept between rounds (a plan's chunks start at the
/// same values every time; making a jump takes milliseconds, using it a microsecond).
#[derive(Clone, Debug, Default)]
pub(crate) struct Draws {
    jumps: Vec<(usize, Jump)>,
}

impl Draws {
    /// Makes the draws of `plan` into `out` from `rng` (left at the value after the last),
    /// cut into `chunks` (at most 16) chunks of the stream side by side with `beside`, an independent task,
    /// in one parallel call. One chunk is the stream drawn in order; more give the same values.
    pub(crate) fn make<T: Real>(
        &mut self,
        plan: &DrawPlan,
        chunks: usize,
        rng: &mut Rng,
        replay: &Replay,
        out: Outputs<'_, T>,
        beside: impl FnOnce() + Send,
    ) {
        let (segments, total) = plan.layout();
        let bounds = cut(&segments, total, chunks.clamp(1, MAX_CHUNKS));
        let count = bounds.len() - 1;
        for &b in &bounds[1..count] {
            if !self.jumps.iter().any(|(n, _)| *n == b) {
                self.jumps.push((b, Jump::new(b as u64)));
            }
        }
        let jumps: SmallVec<[Option<&Jump>; 16]> = bounds[..count]
            .iter()
            .map(|&b| {
                (b > 0).then(|| {
                    &self
                        .jumps
                        .iter()
                        .find(|(n, _)| *n == b)
                        .expect("made above")
                        .1
                })
            })
            .collect();
        // Index 0 runs `beside`; index c + 1 makes chunk c.
        let owners = 1 + count;
        let places = |dest: fn(&Dest, Range<usize>) -> Option<Range<usize>>| {
            meetings(&segments, &bounds)
                .filter_map(move |(c, s, v)| dest(&s.into, v).map(|r| (c + 1, r)))
        };
        let parts: Places<'_, T> = (
            par::Ranges::new(
                out.indices,
                owners,
                places(|d, v| matches!(d, Dest::Indices).then_some(v)),
            ),
            par::Ranges::new(out.uniforms, owners, places(Dest::uniforms)),
            par::Ranges::new(out.target_noise, owners, places(|d, v| d.normals(false, v))),
            par::Ranges::new(out.replay_noise, owners, places(|d, v| d.normals(true, v))),
            par::Ranges::new(out.scratch, owners, places(Dest::scratch)),
        );
        let start = &*rng;
        let end = Mutex::new(None);
        let beside = Mutex::new(Some(beside));
        par::for_each(parts, |i, places| {
            if i == 0 {
                if let Some(f) = par::take_once(&beside) {
                    f();
                }
                return;
            }
            let c = i - 1;
            let mut r = match jumps[c] {
                Some(jump) => start.jumped(jump),
                None => start.clone(),
            };
            draw_part(&segments, &bounds[c..c + 2], &mut r, replay, places);
            if c + 1 == count {
                *end.lock().unwrap_or_else(|e| e.into_inner()) = Some(r);
            }
        });
        *rng = end
            .into_inner()
            .unwrap_or_else(|e| e.into_inner())
            .expect("the last chunk ran");
    }
}

/// The first value of each of `chunks` chunks of nearly equal length, and `total`: never
/// inside a pair of Box–Muller uniforms, so that each chunk transforms whole pairs.
fn cut(segments: &[Segment], total: usize, chunks: usize) -> SmallVec<[usize; 17]> {
    let mut bounds: SmallVec<[usize; 17]> = SmallVec::new();
    bounds.push(0);
    for c in 1..chunks {
        let mut b = c * total / chunks;
        if let Some(s) = segments
            .iter()
            .find(|s| s.start <= b && b < s.start + s.len)
        {
            if matches!(s.into, Dest::Normals { .. }) && (b - s.start) % 2 == 1 {
                b += 1;
            }
        }
        if b > *bounds.last().expect("0 is in") && b < total {
            bounds.push(b);
        }
    }
    bounds.push(total);
    bounds
}

/// Makes the values `bounds[0]..bounds[1]` of the stream (`rng` at its first) into their
/// `places`, segment after segment.
fn draw_part<T: Real>(
    segments: &[Segment],
    bounds: &[usize],
    rng: &mut Rng,
    replay: &Replay,
    places: par::PartOf<'_, Places<'_, T>>,
) {
    let (mut indices, mut uniforms, mut target_noise, mut replay_noise, mut scratch) = places;
    fn next<'a, X: 'a>(places: &mut impl Iterator<Item = &'a mut [X]>) -> &'a mut [X] {
        places
            .next()
            .expect("a place for each segment the chunk meets")
    }
    for (_, s, _) in meetings(segments, bounds) {
        match &s.into {
            Dest::Indices => replay.sample_indices(rng, next(&mut indices)),
            Dest::Uniforms(_) => gumbel::draw(rng, next(&mut uniforms)),
            Dest::Normals { replay: r, .. } => {
                let z = match r {
                    true => next(&mut replay_noise),
                    false => next(&mut target_noise),
                };
                noise::normals_from(rng, next(&mut scratch), z);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Chunks of every count, on a layout with odd regions (pairs cut in two if the chunks
    /// were not aligned) and both kinds of normals, give the values of the stream drawn in
    /// order by the plain draws, and leave the generator where those leave it.
    #[test]
    fn chunks_give_the_stream_drawn_in_order() {
        chunks_match_the_plain_draws([true; 3]);
    }

    /// The same with regions whose target actions draw no uniforms (Box agents').
    #[test]
    fn chunks_give_the_stream_drawn_in_order_without_some_uniforms() {
        chunks_match_the_plain_draws([false, true, false]);
        chunks_match_the_plain_draws([false; 3]);
    }

    fn chunks_match_the_plain_draws(sampled: [bool; 3]) {
        let (b, dims) = (37usize, [3usize, 5, 1]);
        let mut replay = Replay::new(500, &[2, 2, 2], &dims).unwrap();
        for t in 0..500 {
            let v = t as f32;
            replay.push(&[v; 6], &[0.5; 9], &[0.0; 3], &[v; 6], &[false; 3]);
        }
        let mut regions = SmallVec::new();
        let mut off = 0;
        for d in dims {
            regions.push(b * off..b * (off + d));
            off += d;
        }
        let plan = DrawPlan {
            batch: b,
            regions,
            sampled: sampled.into_iter().collect(),
            smoothing: true,
            replay_smoothing: true,
        };
        let n = b * off;
        // The plain draws, one after another.
        let mut rng = Rng::new(5);
        let mut indices = vec![0usize; b];
        let (mut uniforms, mut target_noise, mut replay_noise) =
            (vec![0.0f32; n], vec![0.0f32; n], vec![0.0f32; n]);
        let mut scratch = vec![0.0f32; 2 * n + 3];
        replay.sample_indices(&mut rng, &mut indices);
        for r in &plan.regions {
            noise::normals(&mut rng, &mut replay_noise[r.clone()], &mut scratch);
        }
        for (r, &sampled) in plan.regions.iter().zip(&sampled) {
            if sampled {
                gumbel::draw(&mut rng, &mut uniforms[r.clone()]);
            }
            noise::normals(&mut rng, &mut target_noise[r.clone()], &mut scratch);
        }
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let mut draws = Draws::default();
        for chunks in [1, 2, 3, 4, 7, 16] {
            let mut r = Rng::new(5);
            let mut got_indices = vec![usize::MAX; b];
            let (mut u, mut tn, mut rn) = (vec![0.0f32; n], vec![-1.0f32; n], vec![-1.0f32; n]);
            let mut s = vec![0.0f32; 2 * (n + dims.len())];
            let mut ran = false;
            draws.make(
                &plan,
                chunks,
                &mut r,
                &replay,
                Outputs {
                    indices: &mut got_indices,
                    uniforms: &mut u,
                    target_noise: &mut tn,
                    replay_noise: &mut rn,
                    scratch: &mut s,
                },
                || ran = true,
            );
            assert!(ran, "the task beside ran");
            assert_eq!(got_indices, indices, "{chunks} chunks");
            assert_eq!(bits(&u), bits(&uniforms), "{chunks} chunks");
            assert_eq!(bits(&tn), bits(&target_noise), "{chunks} chunks");
            assert_eq!(bits(&rn), bits(&replay_noise), "{chunks} chunks");
            assert_eq!(
                r, rng,
                "{chunks} chunks: the generator goes on from the same state"
            );
        }
    }
}

//! Per-run metrics of the paper (docs/metrics.md) over 100-episode windows of the all-agent
//! summed return.
//!
//! All standard deviations are population STDs (divide by the number of windows).

use std::fmt;

use serde::Serialize;

use crate::runs::EpisodeLog;
use crate::stats;

/// Window size and start of the "after" region.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MetricsParams {
    /// Episodes per window (default 100).
    pub window: usize,
    /// First 0-based episode of the "after" region (default 40 000).
    pub start_episode: u64,
}

impl Default for MetricsParams {
    fn default() -> Self {
        Self {
            window: 100,
            start_episode: 40_000,
        }
    }
}

/// Which episodes the "after" metrics cover.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Region {
    /// The rows whose 0-based episode is at least `start` (the paper's region).
    After {
        /// First 0-based episode of the region.
        start: u64,
    },
    /// A quick-look run that never reached the start episode: its last third of episodes.
    LastThird {
        /// First 0-based episode of the region.
        start: u64,
        /// Episodes logged in the run.
        of: usize,
    },
}

impl fmt::Display for Region {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Region::After { start } => write!(f, "episodes >= {start}"),
            Region::LastThird { start, of } => {
                write!(f, "last third (episodes >= {start} of {of})")
            }
        }
    }
}

/// The metrics of one run, all over window means `R_w` of the all-agent summed return.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RunMetrics {
    /// The episodes the max, mean and STD cover.
    pub region: Region,
    /// Number of windows in the region.
    pub windows: usize,
    /// `max_w R_w` over the region.
    pub max: f64,
    /// `mean_w R_w` over the region.
    pub mean: f64,
    /// Population `std_w R_w` over the region.
    pub std: f64,
    /// Population `std_w R_w` over all windows from episode 0.
    pub std_all: f64,
}

/// Means of consecutive non-overlapping windows of `window` values, in order.
///
/// A trailing incomplete window is dropped, unless there is no complete one: then all values
/// form a single (short) window, so short runs still give a number.
pub fn window_means(values: &[f64], window: usize) -> Vec<f64> {
    let window = window.max(1);
    let full: Vec<f64> = values
        .chunks_exact(window)
        .filter_map(stats::mean)
        .collect();
    if full.is_empty() {
        stats::mean(values).into_iter().collect()
    } else {
        full
    }
}

/// Index of the first row of the "after" region and the region itself; `None` for an empty log.
pub fn region(log: &EpisodeLog, start_episode: u64) -> Option<(usize, Region)> {
    let n = log.len();
    if n == 0 {
        return None;
    }
    match log.episode.iter().position(|&e| e >= start_episode) {
        Some(first) => Some((
            first,
            Region::After {
                start: start_episode,
            },
        )),
        None => {
            let first = last_third_start(n);
            Some((
                first,
                Region::LastThird {
                    start: log.episode[first],
                    of: n,
                },
            ))
        }
    }
}

/// The first row of the last third of `n > 0` rows (at least one row).
pub(crate) fn last_third_start(n: usize) -> usize {
    n - (n / 3).max(1)
}

/// The metrics of one run; `None` when it has logged no episode.
pub fn run_metrics(log: &EpisodeLog, params: &MetricsParams) -> Option<RunMetrics> {
    let (first, region) = region(log, params.start_episode)?;
    let after = window_means(&log.return_all[first..], params.window);
    let all = window_means(&log.return_all, params.window);
    Some(RunMetrics {
        region,
        windows: after.len(),
        max: stats::max(&after)?,
        mean: stats::mean(&after)?,
        std: stats::population_std(&after)?,
        std_all: stats::population_std(&all)?,
    })
}

/// Window means of `values` against episodes done at each window's end (the x axis of the
/// reward curves); complete windows only.
pub fn window_curve(episodes: &[u64], values: &[f64], window: usize) -> Vec<(f64, f64)> {
    let window = window.max(1);
    episodes
        .chunks_exact(window)
        .zip(values.chunks_exact(window))
        .filter_map(|(e, v)| Some((*e.last()? as f64 + 1.0, stats::mean(v)?)))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn log(returns: Vec<f64>) -> EpisodeLog {
        EpisodeLog {
            episode: (0..returns.len() as u64).collect(),
            return_all: returns,
            teams: Vec::new(),
            indicators: Vec::new(),
        }
    }

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() < 1e-9
    }

    #[test]
    fn windows_by_hand() {
        let v = [1.0, 3.0, 5.0, 7.0, 100.0];
        assert_eq!(window_means(&v, 2), vec![2.0, 6.0]);
        assert_eq!(window_means(&v[..1], 2), vec![1.0]);
        assert_eq!(window_means(&[], 2), Vec::<f64>::new());
    }

    #[test]
    fn after_region_metrics_by_hand() {
        // Window 2, start episode 4: windows before are (0,2) and (4,6); after are (1,3)=2,
        // (5,7)=6, (9,11)=10.
        let l = log(vec![0.0, 0.0, 4.0, 6.0, 1.0, 3.0, 5.0, 7.0, 9.0, 11.0]);
        let m = run_metrics(
            &l,
            &MetricsParams {
                window: 2,
                start_episode: 4,
            },
        )
        .unwrap();
        assert_eq!(m.region, Region::After { start: 4 });
        assert_eq!(m.windows, 3);
        assert!(close(m.max, 10.0));
        assert!(close(m.mean, 6.0));
        // Population STD of {2, 6, 10}: sqrt(32/3).
        assert!(close(m.std, (32.0f64 / 3.0).sqrt()));
        // All windows {0, 5, 2, 6, 10}: mean 4.6, population STD sqrt(59.2 / 5).
        assert!(close(m.std_all, (59.2f64 / 5.0).sqrt()));
    }

    #[test]
    fn short_run_uses_last_third() {
        // Nine episodes, never reaching episode 40 000: the last three form the region.
        let l = log(vec![0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 2.0, 6.0]);
        let p = MetricsParams {
            window: 2,
            ..MetricsParams::default()
        };
        let m = run_metrics(&l, &p).unwrap();
        assert_eq!(m.region, Region::LastThird { start: 6, of: 9 });
        assert_eq!(m.region.to_string(), "last third (episodes >= 6 of 9)");
        // One full window (1, 2) = 1.5; the trailing 6 is dropped.
        assert_eq!(m.windows, 1);
        assert!(close(m.mean, 1.5) && close(m.max, 1.5) && close(m.std, 0.0));
        // All windows {0, 0, 0, 1.5}: mean 0.375, population STD sqrt(0.421875).
        assert!(close(m.std_all, 0.421875f64.sqrt()));
    }

    #[test]
    fn tiny_and_empty_runs() {
        let m = run_metrics(&log(vec![5.0]), &MetricsParams::default()).unwrap();
        assert_eq!(m.region, Region::LastThird { start: 0, of: 1 });
        assert_eq!((m.max, m.mean, m.std, m.std_all), (5.0, 5.0, 0.0, 0.0));
        assert!(run_metrics(&log(vec![]), &MetricsParams::default()).is_none());
    }

    #[test]
    fn paper_region_is_episode_forty_thousand_on() {
        // 60 000 episodes with return = its window index: after-region windows are 400..599.
        let returns: Vec<f64> = (0..60_000).map(|e| (e / 100) as f64).collect();
        let m = run_metrics(&log(returns), &MetricsParams::default()).unwrap();
        assert_eq!(m.windows, 200);
        assert!(close(m.max, 599.0));
        assert!(close(m.mean, 499.5));
        // Population STD of 200 consecutive integers: sqrt((200² − 1) / 12).
        assert!(close(m.std, ((200.0f64 * 200.0 - 1.0) / 12.0).sqrt()));
        assert!(close(m.std_all, ((600.0f64 * 600.0 - 1.0) / 12.0).sqrt()));
    }

    #[test]
    fn curve_points_at_window_ends() {
        let c = window_curve(&[0, 1, 2, 3, 4], &[1.0, 3.0, 5.0, 7.0, 9.0], 2);
        assert_eq!(c, vec![(2.0, 2.0), (4.0, 6.0)]);
    }
}

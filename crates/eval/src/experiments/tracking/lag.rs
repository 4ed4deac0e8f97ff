//! The lag of a tracked estimate: the delay `d` for which the estimate at time `t` lies
//! closest on average to the truth at `t - d`, searched in steps of a few milliseconds with the
//! truth interpolated between frames ([`estimate_lag`]), and against a reference run instead
//! of the truth ([`agents_lag`]).

use serde::Serialize;

use super::SequenceTrack;

/// The true centre of `track` at (fractional) frame `f`, linear between stored frames;
/// `None` outside them or across a gap.
pub(super) fn truth_at(track: &SequenceTrack, f: f64) -> Option<[f32; 2]> {
    let i = track.frames.partition_point(|&x| (x as f64) <= f);
    if i == 0 {
        return None;
    }
    let (a, fa) = (i - 1, track.frames[i - 1] as f64);
    if (f - fa).abs() < 1e-9 {
        return Some(track.truth[a]);
    }
    let fb = *track.frames.get(i)? as f64;
    if fb - fa > 1.0 + 1e-9 {
        return None;
    }
    let w = ((f - fa) / (fb - fa)) as f32;
    let (p, q) = (track.truth[a], track.truth[i]);
    Some([p[0] + w * (q[0] - p[0]), p[1] + w * (q[1] - p[1])])
}

pub(super) fn distance(a: [f32; 2], b: [f32; 2]) -> f64 {
    (((a[0] - b[0]) as f64).powi(2) + ((a[1] - b[1]) as f64).powi(2)).sqrt()
}

/// The mean distance between each estimate (frames from `warmup` on) and the truth `delay_ms`
/// earlier, over all tracks; `None` when no frame counts.
pub fn mean_error_at_delay(tracks: &[SequenceTrack], warmup: u32, delay_ms: f64) -> Option<f64> {
    let (mut sum, mut n) = (0.0, 0usize);
    for t in tracks {
        let shift = delay_ms * 1e-3 * t.frame_rate_hz;
        for ((&f, e), _) in t.frames.iter().zip(&t.estimates).zip(&t.truth) {
            let (Some(e), true) = (e, f >= warmup) else { continue };
            if let Some(truth) = truth_at(t, f as f64 - shift) {
                sum += distance(*e, truth);
                n += 1;
            }
        }
    }
    (n > 0).then(|| sum / n as f64)
}

/// The lag found by [`estimate_lag`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Lag {
    /// The delay that best aligns estimate and truth, ms.
    pub lag_ms: f64,
    /// The mean error at that delay, mm (what is left when the lag is taken out).
    pub error_at_lag_mm: f64,
}

/// The delay in `0..=max_ms` (in steps of `step_ms`) at which the estimates lie closest on
/// average to the delayed truth ([`mean_error_at_delay`]); `None` when the truth moves less
/// than 1 mm over the frames counted (no delay can be told then) or no frame counts.
pub fn estimate_lag(tracks: &[SequenceTrack], warmup: u32, max_ms: f64, step_ms: f64) -> Option<Lag> {
    let moved: f64 = tracks
        .iter()
        .map(|t| {
            let from = t.frames.partition_point(|&f| f < warmup);
            t.truth.get(from..).map_or(0.0, |s| s.windows(2).map(|w| distance(w[0], w[1])).sum::<f64>())
        })
        .sum();
    if moved < 1.0 || !(step_ms > 0.0 && max_ms >= 0.0) {
        return None;
    }
    let steps = (max_ms / step_ms).floor() as usize;
    (0..=steps)
        .filter_map(|i| {
            let d = i as f64 * step_ms;
            mean_error_at_delay(tracks, warmup, d).map(|e| Lag { lag_ms: d, error_at_lag_mm: e })
        })
        .min_by(|a, b| a.error_at_lag_mm.total_cmp(&b.error_at_lag_mm))
}

/// The lag of `tracks`' estimates against `reference`'s estimates (the same sequences run
/// another way, e.g. reset every frame with many steps: the static model's answer at each
/// frame) instead of the truth. A static model's error depends on where the object lies; the
/// reference carries the same position-dependent error, so this delay is what running frame by
/// frame adds, without the bias that makes the lag against the truth uncertain at low speeds.
/// `None` when the tracks do not pair up or nothing moves.
pub fn agents_lag(tracks: &[SequenceTrack], reference: &[SequenceTrack], search: LagSearch) -> Option<Lag> {
    // Nothing to tell when the object itself does not move (the reference's noise would pass
    // for motion).
    if tracks.len() != reference.len() || estimate_lag(tracks, search.warmup_frames, 0.0, 1.0).is_none() {
        return None;
    }
    let mut paired = Vec::with_capacity(tracks.len());
    for (t, r) in tracks.iter().zip(reference) {
        if t.frames != r.frames || r.estimates.len() != r.frames.len() {
            return None;
        }
        let keep: Vec<usize> = (0..r.frames.len()).filter(|&i| r.estimates[i].is_some()).collect();
        paired.push(SequenceTrack {
            frame_rate_hz: t.frame_rate_hz,
            frames: keep.iter().map(|&i| t.frames[i]).collect(),
            truth: keep.iter().filter_map(|&i| r.estimates[i]).collect(),
            readings: Vec::new(),
            estimates: keep.iter().map(|&i| t.estimates.get(i).copied().flatten()).collect(),
        });
    }
    estimate_lag(&paired, search.warmup_frames, search.max_ms, search.step_ms)
}

/// Limits of the lag search and the warm-up, shared by [`score_tracks`] and [`tracking_table`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct LagSearch {
    /// Frames at the start of each sequence not scored (the agents settle first).
    pub warmup_frames: u32,
    /// The largest delay searched, ms.
    pub max_ms: f64,
    /// The resolution of the search, ms.
    pub step_ms: f64,
}

impl Default for LagSearch {
    /// 20 frames of warm-up (1 s at 20 Hz), delays up to 1 s in 5 ms steps.
    fn default() -> Self {
        LagSearch { warmup_frames: 20, max_ms: 1000.0, step_ms: 5.0 }
    }
}

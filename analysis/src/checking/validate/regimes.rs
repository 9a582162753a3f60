//! The operating regimes of a run (velocity reversals, low and high
//! speed, the valve's command reversals and null region, saturation,
//! steps) as sample masks, and the residual's energy in each.

use super::types::{
    COMMAND_REVERSAL, DRIVE_SATURATION, HIGH_SPEED, LOW_SPEED, NEAR_ZERO_VELOCITY, NULL_REGION,
    OTHER, PRESSURE_NEAR_SUPPLY, RegimeShare, STEP_TRANSIENT, UnlabelledRegime, VELOCITY_REVERSAL,
    ValidateOptions, ValidationInput,
};

/// Membership of each labelled regime of the input's [`RegimeSet`] (in
/// its order; `None` when not labelled) and the reasons for those not
/// labelled.
pub(crate) type Masks = Vec<(&'static str, Option<Vec<bool>>)>;

pub(crate) fn regime_masks(
    v: &ValidationInput,
    fs_hz: f64,
    o: &ValidateOptions,
) -> (Masks, Vec<UnlabelledRegime>) {
    let t = v.t;
    let r = &v.regimes;
    let mut missing = Vec::new();
    let vmax = |x: &[f64]| x.iter().fold(0.0f64, |m, y| m.max(y.abs()));
    let below = |x: &[f64], frac: f64| -> Vec<bool> {
        let m = vmax(x);
        // A signal at zero throughout is below every level.
        x.iter().map(|y| y.abs() < frac * m || m == 0.0).collect()
    };
    let speed_ref = |x: &[f64]| -> f64 {
        if r.vel_limit_deg_s > 0.0 {
            r.vel_limit_deg_s
        } else {
            vmax(x)
        }
    };
    let reversals = |x: &[f64]| -> Vec<bool> {
        let rev = reversal_times_s(t, x, o.reversal_hysteresis_frac * vmax(x));
        reversal_windows_mask(t, &rev, o)
    };
    let masks = r
        .set
        .names()
        .iter()
        .map(|&name| {
            let (signal, needs): (Option<&[f64]>, &str) = match name {
                NEAR_ZERO_VELOCITY | VELOCITY_REVERSAL | LOW_SPEED | HIGH_SPEED => {
                    (r.vel_deg_s, "vel_deg_s")
                }
                PRESSURE_NEAR_SUPPLY => (r.dp_bar, "dp_bar"),
                DRIVE_SATURATION => (r.drive_v, "drive_v"),
                STEP_TRANSIENT => (r.demand_pos_deg, "demand_pos_deg"),
                _ => (r.spool_command, "spool_command"),
            };
            let Some(x) = signal else {
                missing.push(UnlabelledRegime {
                    regime: name,
                    reason: format!("regime signal `{needs}` not given"),
                });
                return (name, None);
            };
            let m = match name {
                NEAR_ZERO_VELOCITY => below(x, o.near_zero_velocity_frac),
                // Speeds of the axis: fractions of its velocity limit.
                LOW_SPEED => {
                    let thr = o.low_speed_frac * speed_ref(x);
                    x.iter().map(|y| y.abs() < thr || thr == 0.0).collect()
                }
                HIGH_SPEED => {
                    let thr = o.high_speed_frac * speed_ref(x);
                    x.iter().map(|y| y.abs() > thr && thr > 0.0).collect()
                }
                VELOCITY_REVERSAL => reversals(x),
                // The command turns back by more than a share of its range
                // (a sticking valve's hunting is not a reversal of the
                // command the test asked for).
                COMMAND_REVERSAL => {
                    let (lo, hi) = x
                        .iter()
                        .fold((f64::MAX, f64::MIN), |(l, h), v| (l.min(*v), h.max(*v)));
                    let turns = turning_times_s(t, x, o.command_reversal_frac * (hi - lo));
                    reversal_windows_mask(t, &turns, o)
                }
                NULL_REGION => below(x, o.null_region_frac),
                PRESSURE_NEAR_SUPPLY => {
                    let thr = o.pressure_near_supply_frac * r.supply_pressure_bar;
                    x.iter().map(|y| y.abs() > thr).collect()
                }
                DRIVE_SATURATION => {
                    let thr = o.drive_saturation_frac * r.drive_limit_v;
                    x.iter().map(|y| y.abs() >= thr).collect()
                }
                _ => {
                    let jumps: Vec<f64> = x
                        .windows(2)
                        .enumerate()
                        .filter(|(_, w)| (w[1] - w[0]).abs() > o.step_min_jump_deg)
                        .map(|(i, _)| t[i + 1])
                        .collect();
                    // Half a sample before the jump so that its own sample counts.
                    windows_mask(t, &jumps, 0.5 / fs_hz, o.step_transient_s)
                }
            };
            (name, Some(m))
        })
        .collect();
    (masks, missing)
}

/// The spool command [-] of a logged drive [V]: `drive / drive_limit` with
/// the dither averaged out, so that the regimes see the command the
/// controller meant, not the dither's reversals: a centred moving average
/// over exactly one dither period (`fs_hz / dither_hz` samples, fractional,
/// on the piecewise-linear running sum), applied twice (a triangular
/// window of two periods; once leaves a ripple whose rate is as large as a
/// slow command's). Zero phase; the ends use the nearest full window.
/// Without dither (`dither_hz` ≤ 0), the drive over its limit.
pub fn spool_command(drive_v: &[f64], drive_limit_v: f64, fs_hz: f64, dither_hz: f64) -> Vec<f64> {
    let scale = if drive_limit_v > 0.0 {
        1.0 / drive_limit_v
    } else {
        1.0
    };
    let x: Vec<f64> = drive_v.iter().map(|d| d * scale).collect();
    let len = if dither_hz > 0.0 && fs_hz > 0.0 {
        fs_hz / dither_hz
    } else {
        0.0
    };
    let n = x.len();
    if len < 1.5 || n < 2 || len >= (n - 1) as f64 {
        return x;
    }
    let average = |x: &[f64]| -> Vec<f64> {
        // Running sum S(k) = Σ_{i<k} x_i, read between samples linearly.
        let mut prefix = Vec::with_capacity(n + 1);
        prefix.push(0.0);
        for v in x {
            prefix.push(prefix[prefix.len() - 1] + v);
        }
        let at = |u: f64| -> f64 {
            let u = u.clamp(0.0, n as f64);
            let k = (u.floor() as usize).min(n - 1);
            prefix[k] + (u - k as f64) * x[k]
        };
        (0..n)
            .map(|i| {
                let lo = (i as f64 + 0.5 - 0.5 * len).clamp(0.0, n as f64 - len);
                (at(lo + len) - at(lo)) / len
            })
            .collect()
    };
    average(&average(&x))
}

/// Times \[s\] of the turning points of `x` with hysteresis `h`: an
/// extreme counts once `x` has come back from it by more than `h`, placed
/// at the extreme's sample.
pub fn turning_times_s(t: &[f64], x: &[f64], h: f64) -> Vec<f64> {
    let mut out = Vec::new();
    if x.is_empty() || h.is_nan() || h <= 0.0 {
        return out;
    }
    // dir: +1 rising (tracking a maximum), −1 falling, 0 not yet known.
    let (mut dir, mut ext, mut ext_i) = (0i8, x[0], 0usize);
    let (mut lo, mut hi) = ((x[0], 0usize), (x[0], 0usize));
    for (i, &v) in x.iter().enumerate() {
        match dir {
            0 => {
                if v > hi.0 {
                    hi = (v, i);
                }
                if v < lo.0 {
                    lo = (v, i);
                }
                if hi.0 - v > h {
                    (dir, ext, ext_i) = (-1, v, i);
                    out.push(t[hi.1]);
                } else if v - lo.0 > h {
                    (dir, ext, ext_i) = (1, v, i);
                    out.push(t[lo.1]);
                }
            }
            1 => {
                if v > ext {
                    (ext, ext_i) = (v, i);
                } else if ext - v > h {
                    out.push(t[ext_i]);
                    (dir, ext, ext_i) = (-1, v, i);
                }
            }
            _ => {
                if v < ext {
                    (ext, ext_i) = (v, i);
                } else if v - ext > h {
                    out.push(t[ext_i]);
                    (dir, ext, ext_i) = (1, v, i);
                }
            }
        }
    }
    // The first turn of a run that starts moving is its start, not a reversal.
    if let Some(&first) = out.first()
        && first == t[0]
    {
        out.remove(0);
    }
    out
}

/// Times \[s\] of the velocity reversals: the sign state (+ above `h`, −
/// below `−h`) changes; each is placed at the last zero crossing before the
/// change, interpolated linearly.
pub(crate) fn reversal_times_s(t: &[f64], vel: &[f64], h: f64) -> Vec<f64> {
    let mut out = Vec::new();
    let mut state = 0i8;
    let mut last_cross_s = t[0];
    for i in 0..vel.len() {
        if i > 0 && (vel[i - 1] > 0.0) != (vel[i] > 0.0) {
            let (a, b) = (vel[i - 1], vel[i]);
            let w = if a != b { a / (a - b) } else { 0.0 };
            last_cross_s = t[i - 1] + w.clamp(0.0, 1.0) * (t[i] - t[i - 1]);
        }
        let s = if vel[i] > h {
            1
        } else if vel[i] < -h {
            -1
        } else {
            0
        };
        if s != 0 {
            if state != 0 && s != state {
                out.push(last_cross_s);
            }
            state = s;
        }
    }
    out
}

/// The samples within ±[`ValidateOptions::reversal_window_s`] of each
/// reversal (`centres`, increasing), each side cut to
/// [`ValidateOptions::reversal_window_gap_frac`] of the gap to the
/// neighbouring reversal: reversals closer than the window (a multisine's
/// velocity, a hunting valve's command) then leave part of the time between
/// them out of the regime instead of merging into all of it, where no
/// residual could sit more than the regime's time explains.
pub(crate) fn reversal_windows_mask(t: &[f64], centres: &[f64], o: &ValidateOptions) -> Vec<bool> {
    let (half_s, frac) = (o.reversal_window_s, o.reversal_window_gap_frac);
    let mut m = vec![false; t.len()];
    for (i, &c) in centres.iter().enumerate() {
        let before = i
            .checked_sub(1)
            .map_or(half_s, |j| half_s.min(frac * (c - centres[j])));
        let after = centres
            .get(i + 1)
            .map_or(half_s, |&d| half_s.min(frac * (d - c)));
        mark(&mut m, t, c - before, c + after);
    }
    m
}

/// Samples with `tc − before ≤ t ≤ tc + after` for some centre `tc`
/// (`centres` sorted).
pub(crate) fn windows_mask(t: &[f64], centres: &[f64], before_s: f64, after_s: f64) -> Vec<bool> {
    let mut m = vec![false; t.len()];
    for &c in centres {
        mark(&mut m, t, c - before_s, c + after_s);
    }
    m
}

/// Sets the samples of `t` (increasing) in `[from, to]`.
pub(crate) fn mark(m: &mut [bool], t: &[f64], from: f64, to: f64) {
    let lo = t.partition_point(|&x| x < from);
    let hi = t.partition_point(|&x| x <= to);
    for b in &mut m[lo..hi.max(lo)] {
        *b = true;
    }
}

pub(crate) fn regime_shares(
    t: &[f64],
    e: &[f64],
    energy: f64,
    half_width: f64,
    masks: &Masks,
    o: &ValidateOptions,
) -> Vec<RegimeShare> {
    let n = e.len();
    let other: Vec<bool> = (0..n)
        .map(|i| masks.iter().filter_map(|(_, m)| m.as_ref()).all(|m| !m[i]))
        .collect();
    // Evaluated regimes in the fixed order, `other` last.
    let mut regimes: Vec<(&'static str, &[bool])> = masks
        .iter()
        .filter_map(|(name, m)| m.as_deref().map(|m| (*name, m)))
        .collect();
    regimes.push((OTHER, &other));

    let mut shares: Vec<RegimeShare> = regimes
        .iter()
        .map(|&(regime, m)| {
            // fold from +0: an empty f64 sum is −0.
            let re = e
                .iter()
                .zip(m)
                .filter(|(_, b)| **b)
                .fold(0.0, |acc, (x, _)| acc + x * x);
            let count = m.iter().filter(|b| **b).count();
            RegimeShare {
                regime,
                energy_share: if energy > 0.0 { re / energy } else { 0.0 },
                time_share: count as f64 / n as f64,
                intervals: Vec::new(),
            }
        })
        .collect();

    for (i0, i1) in out_of_band_intervals(t, e, half_width, o) {
        // Label: the regime with most samples in the interval; ties in order.
        let mut best = (0usize, 0usize);
        for (j, (_, m)) in regimes.iter().enumerate() {
            let c = m[i0..=i1].iter().filter(|b| **b).count();
            if c > best.1 {
                best = (j, c);
            }
        }
        shares[best.0].intervals.push([t[i0], t[i1]]);
    }
    // Stable: ties keep the fixed order.
    shares.sort_by(|a, b| b.energy_share.total_cmp(&a.energy_share));
    shares
}

/// Index ranges `[i0, i1]` (inclusive) of the merged out-of-band runs.
pub(crate) fn out_of_band_intervals(
    t: &[f64],
    e: &[f64],
    half_width: f64,
    o: &ValidateOptions,
) -> Vec<(usize, usize)> {
    let mut runs: Vec<(usize, usize)> = Vec::new();
    for (i, x) in e.iter().enumerate() {
        if x.abs() > half_width {
            match runs.last_mut() {
                Some(last) if t[i] - t[last.1] <= o.merge_gap_s || last.1 + 1 == i => last.1 = i,
                _ => runs.push((i, i)),
            }
        }
    }
    runs.retain(|&(a, b)| t[b] - t[a] >= o.min_interval_s);
    runs
}

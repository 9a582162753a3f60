//! The stiction searches: starts, grids and polish rounds for the
//! stick-slip levels, and the scan that costs many points side by side.

use std::sync::atomic::{AtomicU64, Ordering};

use fmscope_plant::Model;

use super::catalogue::effect_faint_values;
use super::data::{RunData, Shooting, Subsystem, inverse_spread, usable_runs};
use super::predict::{
    measured_rates, normalised_residual, predict_restarted_at, subsystem_cost,
    valve_prediction_pair_while, valve_prediction_while,
};
use crate::error::{AnalysisError, Result};

/// The starts for fitting `effect` just added to `model` (by
/// [`add_effect_for_fit`](super::catalogue::add_effect_for_fit)): its catalogue values, and its faint values
/// ([`effect_faint_values`]) where it has them. The stick-slip frictions
/// also get a searched start ([`stick_slip_start`]).
pub fn effect_starts(model: &Model, effect: &str) -> Result<Vec<Model>> {
    let mut starts = vec![model.clone()];
    let faint = effect_faint_values(effect);
    if !faint.is_empty() {
        starts.push(model.with_params(faint)?);
    }
    Ok(starts)
}

/// For the two stick-slip frictions, the breakaway and sliding levels of
/// least cost of `sub` on `runs`, the other parameters held: a grid of
/// breakaway levels from 0.1× to 4× the catalogue's in 10 % steps with
/// sliding/breakaway ratios 0.25–1 (0.5–1 for the load), then scans around
/// the best point, the level in 2 % steps (±10 %) and the ratio in steps of
/// 0.025 (±0.125). `None` for the other effects. At most about 200
/// simulations of the subsystem, fewer as [`scan_least`] drops points
/// (the grid is costed from its point nearest the model's own levels),
/// each costed with `shooting` (the restarts the start is
/// then fitted with: for a valve stiction [`Shooting::STICK_SLIP`], a bowl
/// around the table's levels, or the standard ones; the load's friction
/// always with the standard restarts, where its subsystem restarts the rate
/// from the measurement and a stuck body is released by the shift).
pub fn stick_slip_start(
    model: &Model,
    effect: &str,
    sub: Subsystem,
    runs: &[RunData],
    shooting: Shooting,
) -> Result<Option<Model>> {
    let (breakaway, sliding, lo_ratio): (&str, &str, f64) = match effect {
        "valve_stiction" => (
            "effects.valve_stiction.static_frac",
            "effects.valve_stiction.coulomb_frac",
            0.25,
        ),
        "load_friction" => (
            "effects.load_friction.static_n_m",
            "effects.load_friction.coulomb_n_m",
            0.5,
        ),
        _ => return Ok(None),
    };
    let base = model.param(breakaway)?;
    let at = |level: f64, ratio: f64| -> Option<Model> {
        model
            .with_params(&[(breakaway, level), (sliding, ratio.clamp(0.0, 1.0) * level)])
            .ok()
    };
    // (cost, level, ratio); each scan as a serial `if c < best` loop. A
    // point that is the incumbent's model (a refining scan's centre, or a
    // ratio clamped back onto it) is not simulated again: its cost is the
    // incumbent's, never strictly below.
    let mut best = (f64::INFINITY, base, 0.5);
    let scan = |best: &mut (f64, f64, f64), grid: Vec<(f64, f64)>, first: Option<usize>| {
        let points: Vec<Option<Model>> = grid
            .iter()
            .map(|&(l, r)| {
                let incumbent = best.0.is_finite()
                    && (l, r.clamp(0.0, 1.0)) == (best.1, best.2.clamp(0.0, 1.0));
                if incumbent { None } else { at(l, r) }
            })
            .collect();
        if let Some((i, c)) = scan_least(&points, sub, runs, shooting, best.0, first) {
            *best = (c, grid[i].0, grid[i].1);
        }
    };
    let mut grid = Vec::new();
    let mut level = 0.1 * base;
    while level <= 4.0 * base {
        for k in 0..4 {
            grid.push((level, lo_ratio + (1.0 - lo_ratio) * k as f64 / 3.0));
        }
        level *= 1.1;
    }
    // Costed first: the grid point nearest the model's own levels, which
    // a fitted model has near the least, so the other points are dropped
    // early against it.
    let ratio_now = model.param(sliding)? / base.max(f64::MIN_POSITIVE);
    let nearest = (0..grid.len()).min_by(|&a, &b| {
        let d = |i: usize| {
            let (l, r) = grid[i];
            (l / base).ln().powi(2) + (r - ratio_now).powi(2)
        };
        d(a).total_cmp(&d(b))
    });
    scan(&mut best, grid, nearest);
    for _ in 0..2 {
        let (_, l0, r0) = best;
        scan(
            &mut best,
            (-5..=5)
                .map(|k| (l0 * (1.0 + 0.02 * k as f64), r0))
                .collect(),
            None,
        );
        let (_, l0, r0) = best;
        scan(
            &mut best,
            (-5..=5).map(|k| (l0, r0 + 0.025 * k as f64)).collect(),
            None,
        );
    }
    if !best.0.is_finite() {
        return Ok(None);
    }
    Ok(Some(model.with_params(&[
        (breakaway, best.1),
        (sliding, best.2.clamp(0.0, 1.0) * best.1),
    ])?))
}

/// A valve stiction's two levels polished on the standard restarts: the
/// breakaway level (stick band) and then the sliding/breakaway ratio
/// scanned ±1.5 % in 0.1 % steps around `model`'s, the other held, the
/// level of least [`Shooting::STANDARD`] cost kept, up to ten rounds
/// while one still gains (each moves a level at most 1.5 %: three left
/// the independent generator's hunting Kano valve with its slip jump 2.8 %
/// off and its held-out error at 3.7× its own model's, ten bring both
/// home). On the table's own stick-slip that cost is a
/// needle about 0.1 % wide (0.1 % off costs 1.3–6× the table's levels,
/// 1 % off 23–72×: `cargo run -p fmscope-tests --example needle_probe`),
/// narrower than a least-squares step can land on, while the stick-slip
/// restarts' bowl ([`Shooting::STICK_SLIP`]) puts its least within about
/// 1 % of it. About 620 simulations of the subsystem at most, 62 a round.
/// Returns the
/// polished model (the same when nothing gains) and its standard cost.
pub fn polish_stiction_levels(model: &Model, runs: &[RunData]) -> Result<(Model, f64)> {
    polish_stiction_levels_within(model, runs, 0.015)
}

/// [`polish_stiction_levels`] with the first scan of the breakaway level
/// reaching ±`reach` (a fraction) in the same 0.1 % steps: `0.2` is 401
/// simulations more, for a fit that may have ended well off the needle.
pub fn polish_stiction_levels_within(
    model: &Model,
    runs: &[RunData],
    reach: f64,
) -> Result<(Model, f64)> {
    const LEVEL: &str = "effects.valve_stiction.static_frac";
    const SLIDING: &str = "effects.valve_stiction.coulomb_frac";
    let sub = Subsystem::Valve;
    let bounds = |path: &str| {
        model
            .fit
            .free
            .iter()
            .find(|f| f.path == path)
            .map(|f| (f.min, f.max))
    };
    let (Some(lb), Some(sb)) = (bounds(LEVEL), bounds(SLIDING)) else {
        let c = subsystem_cost(model, sub, runs)?;
        return Ok((model.clone(), c));
    };
    let at = |level: f64, sliding: f64| -> Option<Model> {
        if !(lb.0..=lb.1).contains(&level) || !(sb.0..=sb.1).contains(&sliding) || sliding > level {
            return None;
        }
        model
            .with_params(&[(LEVEL, level), (SLIDING, sliding)])
            .ok()
    };
    // The level pairs of least standard cost below `best`, as a serial
    // `if c < best` scan would find them; the pair `at_best` (whose cost
    // `best` is, when finite) is not simulated again.
    let scan = |grid: &[(f64, f64)], best: f64, at_best: (f64, f64)| -> Option<(f64, f64, f64)> {
        let points: Vec<Option<Model>> = grid
            .iter()
            .map(|&p| {
                if best.is_finite() && p == at_best {
                    None
                } else {
                    at(p.0, p.1)
                }
            })
            .collect();
        scan_least(&points, sub, runs, Shooting::STANDARD, best, None)
            .map(|(i, c)| (c, grid[i].0, grid[i].1))
    };
    let (mut level, mut sliding) = (model.param(LEVEL)?, model.param(SLIDING)?);
    let mut best = at(level, sliding)
        .and_then(|m| subsystem_cost(&m, sub, runs).ok())
        .filter(|c| c.is_finite())
        .unwrap_or(f64::INFINITY);
    let wide = (reach / 0.001).round().clamp(15.0, 1000.0) as i32;
    for round in 0..10 {
        let before = best;
        let (l0, r0) = (level, sliding / level.max(f64::MIN_POSITIVE));
        let steps = if round == 0 { wide } else { 15 };
        let grid: Vec<(f64, f64)> = (-steps..=steps)
            .map(|k| {
                let l = l0 * (1.0 + 0.001 * f64::from(k));
                // The wide scan holds the sliding level (the needle lies
                // along the breakaway), the fine one the ratio.
                (l, if steps > 15 { sliding } else { r0 * l })
            })
            .collect();
        if let Some((c, l, sl)) = scan(&grid, best, (level, sliding)) {
            (best, level, sliding) = (c, l, sl);
        }
        let s0 = sliding;
        let grid: Vec<(f64, f64)> = (-15..=15)
            .map(|k| (level, s0 * (1.0 + 0.001 * f64::from(k))))
            .collect();
        if let Some((c, _, s)) = scan(&grid, best, (level, sliding)) {
            (best, sliding) = (c, s);
        }
        if best >= before {
            break;
        }
    }
    if !best.is_finite() {
        return Err(AnalysisError::Fit {
            subsystem: sub.name(),
            reason: "the stiction levels cannot be simulated near their fitted values".into(),
        });
    }
    Ok((
        model.with_params(&[(LEVEL, level), (SLIDING, sliding)])?,
        best,
    ))
}

/// A valve run's normalised residual summed as it is simulated, for a
/// scan that stops the run at the sample where the sum passes its bound
/// ([`scan_least`]; a point dropped mid-run would be dropped at its end).
pub(crate) struct ValveTally<'a> {
    measured: &'a [f64],
    scale: f64,
    root_n: f64,
    /// The squared residual of the runs before this one.
    partial: f64,
    run_sq: f64,
    finite: bool,
    r: Vec<f64>,
    over: &'a dyn Fn(f64) -> bool,
}

impl<'a> ValveTally<'a> {
    fn new(run: &'a RunData, partial: f64, over: &'a dyn Fn(f64) -> bool) -> Option<Self> {
        let measured = run.need("dp").ok()?;
        Some(Self {
            measured,
            scale: inverse_spread(measured),
            root_n: (measured.len() as f64).sqrt(),
            partial,
            run_sq: 0.0,
            finite: true,
            r: Vec::with_capacity(measured.len()),
            over,
        })
    }

    /// Sample `k` predicted at `yh` [bar]: whether to go on.
    fn keep(&mut self, k: usize, yh: f64) -> bool {
        let v = (yh - self.measured[k]) * self.scale / self.root_n;
        self.finite = v.is_finite();
        self.run_sq += v * v;
        self.r.push(v);
        self.finite && !(self.over)(self.partial + self.run_sq)
    }
}

/// The first of `points` (models of `sub`; `None`: not a valid point) of
/// least [`subsystem_cost_restarted`](super::predict::subsystem_cost_restarted) strictly below `incumbent`, with its
/// cost: what a serial `if c < best` scan started from `incumbent`
/// returns, bit for bit. The points are costed side by side; each point's
/// runs are simulated shortest first and the point is dropped as soon as
/// their partial cost exceeds the least cost found so far (a sum of
/// squares only grows; the margin of 1e-9 covers the rounding of a sum in
/// another order), so a dropped point cannot be the least: for the valve
/// at the very sample where it does ([`simulate_valve_while`](fmscope_plant::subsystem::simulate_valve_while)), for the
/// load at the end of a run. A point that is not dropped is costed in the
/// runs' own order, as the cost is. The measured rate each run needs is
/// filtered once for all points. The point `first` (a caller's guess at
/// the least) is costed alone first, then every eighth point, then the
/// others nearest the least of those: the order decides only how soon
/// points are dropped.
pub fn scan_least(
    points: &[Option<Model>],
    sub: Subsystem,
    runs: &[RunData],
    shooting: Shooting,
    incumbent: f64,
    first: Option<usize>,
) -> Option<(usize, f64)> {
    use rayon::prelude::*;
    let usable = usable_runs(sub, runs);
    let mut shortest_first: Vec<usize> = (0..usable.len()).collect();
    shortest_first.sort_by_key(|&i| usable[i].t.len());
    let Ok(rates) = measured_rates(sub, &usable) else {
        return None;
    };
    let scan = Scan {
        sub,
        shooting,
        usable,
        shortest_first,
        rates,
        // Costs are ≥ 0, whose bit patterns order as their values.
        bound: AtomicU64::new(incumbent.max(0.0).to_bits()),
    };
    // The order of costing decides only how soon points are dropped, never
    // which is least. In the grid's own order a cost that falls towards its
    // least makes nearly every point before the least beat those before it
    // and be costed in full. The caller's `first`, then every `COARSE`-th
    // point, then the others nearest the least of those: the bound is near
    // the least early.
    // (On the stick-slip start's grid, whose ratio varies fastest, the
    // coarse points are all at its first ratio, and index distance is not
    // distance on that grid: a speed choice only.)
    const COARSE: usize = 8;
    let costed = |idx: &[usize]| -> Vec<(usize, Option<f64>)> {
        idx.par_chunks(2)
            .with_max_len(1)
            .flat_map_iter(|pair| match *pair {
                [a, b] => {
                    let [ca, cb] = scan.cost_two(&points[a], &points[b]);
                    vec![(a, ca), (b, cb)]
                }
                _ => pair
                    .iter()
                    .map(|&i| (i, scan.cost_of(&points[i])))
                    .collect(),
            })
            .collect()
    };
    let mut costs: Vec<Option<f64>> = vec![None; points.len()];
    let first = first.filter(|&f| f < points.len());
    if let Some(f) = first {
        costs[f] = scan.cost_of(&points[f]);
    }
    let (coarse, mut rest): (Vec<usize>, Vec<usize>) = (0..points.len())
        .filter(|&i| Some(i) != first)
        .partition(|i| i % COARSE == 0);
    for (i, c) in costed(&coarse) {
        costs[i] = c;
    }
    let centre = (0..points.len())
        .filter_map(|i| costs[i].map(|c| (i, c)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .map_or(0, |(i, _)| i);
    rest.sort_by_key(|&i| i.abs_diff(centre));
    for (i, c) in costed(&rest) {
        costs[i] = c;
    }
    let mut best: Option<(usize, f64)> = None;
    for (i, c) in costs.iter().enumerate() {
        if let Some(c) = *c
            && c < best.map_or(incumbent, |b| b.1)
        {
            best = Some((i, c));
        }
    }
    best
}

/// What [`scan_least`] costs its points with: the usable runs (simulated
/// shortest first), their measured rates filtered once, and the least cost
/// found so far, shared by the points costed side by side.
struct Scan<'a> {
    sub: Subsystem,
    shooting: Shooting,
    usable: Vec<&'a RunData>,
    shortest_first: Vec<usize>,
    rates: Vec<Option<Vec<f64>>>,
    bound: AtomicU64,
}

impl Scan<'_> {
    /// Whether a partial sum of squares already exceeds the least cost.
    fn over(&self, sq: f64) -> bool {
        0.5 * sq > f64::from_bits(self.bound.load(Ordering::Relaxed)) * (1.0 + 1e-9)
    }

    /// One run's squared residual of `m` (its residual in `r`), `None` when
    /// the point is dropped in it; `partial`: the runs' before.
    fn run_sq_of(&self, m: &Model, i: usize, partial: f64, r: &mut Vec<f64>) -> Option<f64> {
        let run = self.usable[i];
        if self.sub == Subsystem::Valve {
            let over = |sq: f64| self.over(sq);
            let mut t = ValveTally::new(run, partial, &over)?;
            let rate = self.rates[i].as_deref()?;
            let stopped =
                valve_prediction_while(m, run, rate, self.shooting, &mut |k, yh| t.keep(k, yh))
                    .ok()?
                    .is_none();
            *r = t.r;
            (!stopped && t.finite).then_some(t.run_sq)
        } else {
            let mut run_sq = 0.0;
            let rate = self.rates[i].as_deref();
            for p in predict_restarted_at(m, self.sub, run, rate, self.shooting).ok()? {
                r.extend(normalised_residual(&p));
            }
            for v in r.iter() {
                if !v.is_finite() {
                    return None;
                }
                run_sq += v * v;
            }
            Some(run_sq)
        }
    }

    /// `cost` of the runs' residuals in their order, without joining them
    /// first; the bound lowered to it.
    fn costed_in_full(&self, residuals: &[Vec<f64>]) -> f64 {
        let c = 0.5 * residuals.iter().flatten().map(|v| v * v).sum::<f64>();
        self.bound.fetch_min(c.to_bits(), Ordering::Relaxed);
        c
    }

    fn cost_of(&self, m: &Option<Model>) -> Option<f64> {
        let m = m.as_ref()?;
        let mut residuals: Vec<Vec<f64>> = vec![Vec::new(); self.usable.len()];
        let mut partial = 0.0;
        for &i in &self.shortest_first {
            partial += self.run_sq_of(m, i, partial, &mut residuals[i])?;
            if self.over(partial) {
                return None;
            }
        }
        Some(self.costed_in_full(&residuals))
    }

    /// Two points of the valve: each run simulated for both side by side
    /// ([`valve_prediction_pair_while`]) while neither is dropped, each
    /// point's cost what `cost_of` gives it.
    fn cost_two(&self, a: &Option<Model>, b: &Option<Model>) -> [Option<f64>; 2] {
        let (Some(ma), Some(mb), Subsystem::Valve) = (a, b, self.sub) else {
            return [self.cost_of(a), self.cost_of(b)];
        };
        let over = |sq: f64| self.over(sq);
        let mut residuals: [Vec<Vec<f64>>; 2] =
            std::array::from_fn(|_| vec![Vec::new(); self.usable.len()]);
        let mut partial = [0.0; 2];
        let mut alive = [true; 2];
        for &i in &self.shortest_first {
            let sq: [Option<f64>; 2] = match alive {
                [true, true] => {
                    let run = self.usable[i];
                    let (Some(rate), Some(mut ta), Some(mut tb)) = (
                        self.rates[i].as_deref(),
                        ValveTally::new(run, partial[0], &over),
                        ValveTally::new(run, partial[1], &over),
                    ) else {
                        return [None, None];
                    };
                    let ends = valve_prediction_pair_while(
                        [ma, mb],
                        run,
                        rate,
                        self.shooting,
                        [&mut |k, yh| ta.keep(k, yh), &mut |k, yh| tb.keep(k, yh)],
                    );
                    let mut sq = [None; 2];
                    for (l, (end, t)) in ends.into_iter().zip([ta, tb]).enumerate() {
                        if matches!(end, Ok(Some(_))) && t.finite {
                            sq[l] = Some(t.run_sq);
                            residuals[l][i] = t.r;
                        }
                    }
                    sq
                }
                [true, false] => [
                    self.run_sq_of(ma, i, partial[0], &mut residuals[0][i]),
                    None,
                ],
                [false, true] => [
                    None,
                    self.run_sq_of(mb, i, partial[1], &mut residuals[1][i]),
                ],
                [false, false] => break,
            };
            for l in 0..2 {
                match sq[l] {
                    Some(v) if alive[l] => {
                        partial[l] += v;
                        alive[l] = !self.over(partial[l]);
                    }
                    _ => alive[l] = false,
                }
            }
        }
        [0, 1].map(|l| alive[l].then(|| self.costed_in_full(&residuals[l])))
    }
}

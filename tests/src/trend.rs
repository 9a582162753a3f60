//! A year of routine test runs of one simulated table whose servo valve
//! clogs: for the stiction trend (`fmscope trend`, `analysis::trend`).
//!
//! Each run is one test of a rotating mix (sine dwells of several
//! amplitudes, the seed's 0.25° stiction dwell, a multisine, a chirp, the
//! inner-loop test, a step), with the seed's 350 Hz dither on in most runs
//! (0.15–0.25 V) and off in one in five, and with the routine variation of
//! a real table: load inertia and viscous friction ±25 %, the oil's bulk
//! modulus ±8 % (temperature, air), sensor noise 0.5–2 × the default, each
//! run its own noise seed. The valve's breakaway level (Karnopp, sliding
//! at half of it) is a function of the day given by the caller.

use fmscope_analysis::checking::fit::RunData;
use fmscope_plant::Model;

use crate::{model, run, run_data};

/// One simulated run of the year.
#[derive(Debug, Clone)]
pub struct YearRun {
    pub data: RunData,
    /// RFC 3339.
    pub started_at: String,
    /// Day of the year the run was made (0 = 2026-01-05).
    pub day: f64,
    /// The table's true breakaway level [fraction of the spool span].
    pub true_stiction: f64,
    /// The run's dither amplitude [V].
    pub dither_v: f64,
}

/// The tests of the rotation, with their length [s] at `duration_s`.
pub const YEAR_TESTS: [&str; 7] = [
    "sine 1 5",
    "multisine 1 60 1.5 DUR",
    "sine 0.5 2",
    "inner-stiction 2 0.3",
    "sine 1 0.25",
    "chirp 0.5 20 2 DUR",
    "step 10",
];

/// A uniform number in [0, 1) from `(seed, k, salt)` (SplitMix64).
pub fn unit(seed: u64, k: u64, salt: u64) -> f64 {
    let mut z = seed
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(k.wrapping_mul(0xBF58_476D_1CE4_E5B9))
        .wrapping_add(salt.wrapping_mul(0x94D0_49BB_1331_11EB));
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

/// The reference model of the estimates: the nominal table (the default
/// `pressure_rate` axis with the orifice law), what a test engineer's model
/// of the table is before any run.
pub fn year_reference() -> Model {
    model("pressure_rate", &["orifice_nonlinearity"])
}

/// Stiction that grows from none: 0 until day `onset`, then linear to
/// `end_level` at day 364.
pub fn growing(onset: f64, end_level: f64) -> impl Fn(f64) -> f64 {
    move |d: f64| {
        if d <= onset {
            0.0
        } else {
            end_level * (d - onset) / (364.0 - onset)
        }
    }
}

/// `runs` runs `every_days` apart from 2026-01-05 09:00 UTC (each at a time
/// of day of its own), `duration_s` each, the stiction of day `d` given by
/// `stiction(d)`, the variation drawn from `seed`.
pub fn simulate_year(
    runs: usize,
    every_days: f64,
    duration_s: f64,
    seed: u64,
    stiction: &dyn Fn(f64) -> f64,
) -> Vec<YearRun> {
    let t0 = chrono_like_start();
    (0..runs)
        .map(|k| {
            let k64 = k as u64;
            let day = every_days * k as f64;
            let s = stiction(day);
            let test = YEAR_TESTS[(k + seed as usize) % YEAR_TESTS.len()]
                .replace("DUR", &format!("{duration_s}"));
            let mut m = year_reference();
            m.add_effect("valve_stiction").expect("catalogue effect");
            let dither_v = if unit(seed, k64, 1) < 0.2 {
                0.0
            } else {
                0.15 + 0.1 * unit(seed, k64, 2)
            };
            m.controller.dither_amp_v = dither_v;
            m.controller.dither_phase_rad = std::f64::consts::TAU * unit(seed, k64, 3);
            let var = |salt: u64, span: f64| 1.0 + span * (2.0 * unit(seed, k64, salt) - 1.0);
            m.sensors.seed = 1000 * seed + k64;
            m.sensors.dp_noise_bar *= 0.5 + 1.5 * unit(seed, k64, 4);
            m.sensors.pos_noise_deg *= 0.5 + 1.5 * unit(seed, k64, 5);
            let p = |path: &str| m.param(path).expect("path");
            let m = m
                .with_params(&[
                    ("load.inertia_kg_m2", p("load.inertia_kg_m2") * var(6, 0.25)),
                    (
                        "load.viscous_n_m_s_per_rad",
                        p("load.viscous_n_m_s_per_rad") * var(7, 0.25),
                    ),
                    (
                        "actuator.bulk_modulus_pa",
                        p("actuator.bulk_modulus_pa") * var(8, 0.08),
                    ),
                    ("effects.valve_stiction.static_frac", s),
                    ("effects.valve_stiction.coulomb_frac", 0.5 * s),
                ])
                .expect("valid variation");
            // Seconds after the first run: whole days plus a time of day.
            let secs = (day * 86_400.0) as i64 + (unit(seed, k64, 9) * 8.0 * 3600.0) as i64;
            let started_at = rfc3339(t0 + secs);
            let mut m = m;
            m.run.started_at = started_at.clone();
            m.run.table = "fms-2".into();
            let mut data = run_data(&format!("run{k:02}.mcap"), &run(&m, &test, duration_s));
            data.test = test;
            YearRun {
                data,
                started_at,
                day,
                true_stiction: s,
                dither_v,
            }
        })
        .collect()
}

/// 2026-01-05T09:00:00Z in seconds since 1970.
fn chrono_like_start() -> i64 {
    days_from_civil(2026, 1, 5) * 86_400 + 9 * 3600
}

/// Days since 1970-01-01 of a civil date (H. Hinnant's algorithm).
fn days_from_civil(y: i64, m: i64, d: i64) -> i64 {
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let doy = (153 * (m + if m > 2 { -3 } else { 9 }) + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// Seconds since 1970 as RFC 3339 UTC (Hinnant's inverse).
fn rfc3339(secs: i64) -> String {
    let days = secs.div_euclid(86_400);
    let rem = secs.rem_euclid(86_400);
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + if m <= 2 { 1 } else { 0 };
    format!(
        "{y:04}-{m:02}-{d:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

/// Spearman's rank correlation (ties get their mean rank).
pub fn spearman(a: &[f64], b: &[f64]) -> f64 {
    fn ranks(x: &[f64]) -> Vec<f64> {
        let mut idx: Vec<usize> = (0..x.len()).collect();
        idx.sort_by(|&i, &j| x[i].total_cmp(&x[j]));
        let mut r = vec![0.0; x.len()];
        let mut i = 0;
        while i < idx.len() {
            let mut j = i;
            while j + 1 < idx.len() && x[idx[j + 1]] == x[idx[i]] {
                j += 1;
            }
            let mean = 0.5 * (i + j) as f64 + 1.0;
            for &k in &idx[i..=j] {
                r[k] = mean;
            }
            i = j + 1;
        }
        r
    }
    crate::correlation(&ranks(a), &ranks(b))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rfc3339_round_trips_civil_dates() {
        assert_eq!(rfc3339(0), "1970-01-01T00:00:00Z");
        assert_eq!(rfc3339(chrono_like_start()), "2026-01-05T09:00:00Z");
        assert_eq!(
            rfc3339(chrono_like_start() + 365 * 86_400 + 61),
            "2027-01-05T09:01:01Z"
        );
        assert_eq!(
            rfc3339(days_from_civil(2028, 2, 29) * 86_400),
            "2028-02-29T00:00:00Z"
        );
    }
}

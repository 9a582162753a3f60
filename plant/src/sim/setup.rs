//! What a run is built from besides the plant: the checks of the test and
//! the options against the model, the run's length, the inner-loop
//! excitation, the initial state, the metadata and the noise stream.

use std::f64::consts::PI;

use super::RunOptions;
use super::state::{BAR, DEG, N, P_MEAS, PL, State, W_M, W_T};
use crate::PlantError;
use crate::friction::StickSlip;
use crate::model::Model;
use crate::procedure::{Generator, Procedure};

/// A demand above half the controller rate `fs_hz` cannot be sampled.
pub(super) fn check_sampled(test: &Procedure, fs_hz: f64) -> Result<(), PlantError> {
    let top_hz = match test {
        Procedure::Sine { freq_hz, .. } | Procedure::InnerStiction { freq_hz, .. } => *freq_hz,
        Procedure::Chirp { f1_hz, .. } | Procedure::Multisine { f1_hz, .. } => *f1_hz,
        _ => 0.0,
    };
    if top_hz >= 0.5 * fs_hz {
        return Err(PlantError::Test {
            arg: test_label(test),
            reason: format!(
                "its highest frequency {top_hz} Hz is not below half the controller rate ({} Hz)",
                0.5 * fs_hz
            ),
            grammar: crate::procedure::GRAMMAR,
        });
    }
    Ok(())
}

/// The run's length [s]: the options', else the replayed samples' span,
/// else the test's own; at most a day.
pub(super) fn duration_s(
    test: &Procedure,
    opts: &RunOptions,
    generator: &Generator,
) -> Result<f64, PlantError> {
    let duration_s = opts
        .duration_s
        .or_else(|| generator.sampled_span_s())
        .unwrap_or_else(|| test.default_duration_s());
    if !(duration_s.is_finite() && duration_s > 0.0 && duration_s <= 86_400.0) {
        return Err(PlantError::Range {
            key: if opts.duration_s.is_some() {
                "--duration".into()
            } else {
                format!("the duration of `{}`", test_label(test))
            },
            value: duration_s,
            expected: "a duration in (0, 86400] s".into(),
        });
    }
    Ok(duration_s)
}

/// The inner-loop stiction test's sine on the pressure demand, as
/// (angular frequency [rad/s], amplitude [bar]); `None` for the other
/// tests. Refused where the structure has no pressure loop.
pub(super) fn inner_excitation(
    model: &Model,
    test: &Procedure,
) -> Result<Option<(f64, f64)>, PlantError> {
    let Procedure::InnerStiction { freq_hz, amp_v } = test else {
        return Ok(None);
    };
    if !model.controller.structure.has_pressure_loop() {
        return Err(PlantError::Test {
            arg: "inner-stiction".into(),
            reason: format!(
                "the `{}` structure has no pressure loop to excite; use displacement_pressure, pressure_rate or pressure_rate_ff",
                model.controller.structure.name()
            ),
            grammar: crate::procedure::GRAMMAR,
        });
    }
    Ok(Some((
        2.0 * PI * freq_hz,
        amp_v * model.controller.pressure_scale_bar_per_v,
    )))
}

/// The options' numbers are finite.
pub(super) fn check_options(opts: &RunOptions) -> Result<(), PlantError> {
    for (key, v) in [
        ("open_loop_drive_v", opts.open_loop_drive_v.unwrap_or(0.0)),
        ("initial_rate_deg_s", opts.initial_rate_deg_s),
        ("initial_dp_bar", opts.initial_dp_bar),
    ] {
        if !v.is_finite() {
            return Err(PlantError::Range {
                key: key.into(),
                value: v,
                expected: "a finite value".into(),
            });
        }
    }
    if let Some(i) = opts
        .open_loop_drive_profile_v
        .as_ref()
        .and_then(|p| p.iter().position(|v| !v.is_finite()))
    {
        return Err(PlantError::Range {
            key: format!("open_loop_drive_profile_v[{i}]"),
            value: f64::NAN,
            expected: "a finite drive [V]".into(),
        });
    }
    Ok(())
}

/// The state the run starts from (the options' rate and pressure, else
/// at rest) and the load's stick-slip state to go with it.
pub(super) fn initial_state(opts: &RunOptions) -> (State, StickSlip) {
    let mut state = [0.0; N];
    state[W_M] = opts.initial_rate_deg_s * DEG;
    state[W_T] = state[W_M];
    state[PL] = opts.initial_dp_bar * BAR;
    state[P_MEAS] = state[PL];
    let mut load_slip = StickSlip::at_rest();
    if state[W_M] != 0.0 {
        load_slip = StickSlip {
            stuck: false,
            dir: state[W_M].signum(),
        };
    }
    (state, load_slip)
}

/// The run's metadata: log-format.md's keys, then the structure, effects,
/// seed and controller rate.
pub(super) fn metadata(model: &Model, test: &Procedure, fs_hz: f64) -> Vec<(String, String)> {
    let effects: Vec<&str> = model.effects.iter().map(|e| e.name()).collect();
    vec![
        ("table".into(), model.run.table.clone()),
        ("axis".into(), model.run.axis.clone()),
        ("started_at".into(), model.run.started_at.clone()),
        ("test".into(), test_label(test)),
        (
            "structure".into(),
            model.controller.structure.name().to_string(),
        ),
        (
            "notes".into(),
            format!(
                "simulated by fmscope-plant {}; effects: {}; seed {}",
                env!("CARGO_PKG_VERSION"),
                if effects.is_empty() {
                    "none".to_string()
                } else {
                    effects.join(",")
                },
                model.sensors.seed
            ),
        ),
        ("effects".into(), effects.join(",")),
        ("seed".into(), model.sensors.seed.to_string()),
        ("controller_rate_hz".into(), fs_hz.to_string()),
    ]
}

/// The noise stream of one run: the model's seed mixed with the test's
/// label (FNV-1a, then SplitMix64's finaliser), so the runs of one seed
/// (the fit's and the held-out ones) draw independent noise, and one seed
/// and test give the same stream on every machine and Rust version.
pub(super) fn noise_stream(seed: u64, test_label: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in test_label.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    let mut z = seed ^ h;
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

pub(super) fn test_label(p: &Procedure) -> String {
    match p {
        Procedure::Step { amp_deg } => format!("step {amp_deg} deg"),
        Procedure::Sine { freq_hz, amp_deg } => format!("sine {freq_hz} Hz {amp_deg} deg"),
        Procedure::Chirp {
            f0_hz,
            f1_hz,
            amp_deg,
            duration_s,
        } => format!("chirp {f0_hz}-{f1_hz} Hz {amp_deg} deg {duration_s} s"),
        Procedure::Multisine {
            f0_hz,
            f1_hz,
            amp_deg,
            duration_s,
        } => format!("multisine {f0_hz}-{f1_hz} Hz {amp_deg} deg {duration_s} s"),
        Procedure::PeakRate => "peak-rate (90 deg step, limiter off)".into(),
        Procedure::InnerStiction { freq_hz, amp_v } => {
            format!("inner-stiction {freq_hz} Hz {amp_v} V (outer loops open)")
        }
        Procedure::Replay { path } => format!("replay {path}"),
    }
}

//! The plant's load mechanics against MuJoCo's, driven by the same
//! actuator-torque history: the noise-free load pressure of a closed-loop
//! run of the plant (`true_dp`, at 4 kHz), interpolated linearly between
//! samples as `plant::subsystem::simulate_load` does. The plant integrates
//! it with RK4 (Karnopp stick-slip); MuJoCo with `implicitfast` at the same
//! 125 µs step, torque held at the step's midpoint value (the same impulse
//! as the linear ramp), dry friction as its soft `frictionloss`.
//!
//! What the tolerances allow for (each case's numbers are printed):
//! - MuJoCo's integrator is first order (semi-implicit Euler with implicit
//!   damping): the rate lags RK4's by O(h·ω̇), ~1e-3 of the rate's scale at
//!   the torque's fastest changes;
//! - the soft friction constraint: at rest the load creeps (< 1e-6 rad/s
//!   here), and the slip starts within a step of the plant's;
//! - position integrates any rate difference in a free run, so its
//!   tolerance is relative to the travel.

use fmscope_mujoco::engine::MujocoLoad;
use fmscope_mujoco::mjcf::MjcfOptions;
use fmscope_plant::subsystem::{LoadRun, simulate_load};
use fmscope_plant::{LoadMechanics, LoadState, Model, Procedure, RunOptions, Simulation, Trace};

const BAR: f64 = 1e5;
const DEG: f64 = std::f64::consts::PI / 180.0;

fn closed_loop(model: &Model, test: &str, duration_s: f64) -> Trace {
    Simulation::new(
        model,
        &Procedure::parse(test).unwrap(),
        RunOptions {
            duration_s: Some(duration_s),
            ..Default::default()
        },
    )
    .unwrap()
    .run()
    .unwrap()
}

/// MuJoCo driven by `dp_bar` at the sample times `t_s`, with `substeps`
/// MuJoCo steps per plant step: table position [deg] and rate [deg/s] at
/// the samples, and MuJoCo's own table angle [deg], half a step ahead
/// (engine.rs).
fn mujoco_driven(
    model: &Model,
    t_s: &[f64],
    dp_bar: &[f64],
    substeps: usize,
) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut load = MujocoLoad::from_model(model, &MjcfOptions::default())
        .unwrap()
        .with_substeps(substeps);
    load.reset(LoadState::default()).unwrap();
    let period = t_s[1] - t_s[0];
    let h = load.axis().timestep_s;
    let steps = (period / h).round() as usize;
    assert!((steps as f64 * h - period).abs() < 1e-12 * period);
    let dm = model.actuator.dm_m3_per_rad;
    let n = t_s.len();
    let (mut pos, mut rate) = (Vec::with_capacity(n), Vec::with_capacity(n));
    let mut raw = Vec::with_capacity(n);
    let mut s = LoadState::default();
    for k in 0..n {
        pos.push(s.table_angle_rad / DEG);
        raw.push(load.raw_state().table_angle_rad / DEG);
        rate.push(s.table_rate_rad_s / DEG);
        if k + 1 == n {
            break;
        }
        for j in 0..steps {
            let a = (j as f64 + 0.5) / steps as f64;
            let pl = (dp_bar[k] + a * (dp_bar[k + 1] - dp_bar[k])) * BAR;
            s = load.step(dm * pl, h).unwrap();
        }
    }
    (pos, rate, raw)
}

/// Both mechanics driven by the closed loop's load pressure; returns
/// (max |Δpos| [deg], travel [deg], max |Δrate| [deg/s], peak rate [deg/s]).
fn compare(model: &Model, test: &str, duration_s: f64) -> (f64, f64, f64, f64) {
    compare_substeps(model, test, duration_s, 1)
}

/// [`compare`] with `substeps` MuJoCo steps per plant step.
fn compare_substeps(
    model: &Model,
    test: &str,
    duration_s: f64,
    substeps: usize,
) -> (f64, f64, f64, f64) {
    let tr = closed_loop(model, test, duration_s);
    let (t, dp) = (tr.column("t").unwrap(), tr.column("true_dp").unwrap());
    let plant = simulate_load(
        model,
        &LoadRun {
            t_s: t,
            dp_bar: dp,
            initial_pos_deg: 0.0,
            initial_rate_deg_s: 0.0,
            rate_restart: None,
        },
    )
    .unwrap();
    let (pos, rate, raw) = mujoco_driven(model, t, dp, substeps);
    let max_abs_diff = |a: &[f64], b: &[f64]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).abs())
            .fold(0.0, f64::max)
    };
    let span = |a: &[f64]| {
        a.iter().copied().fold(f64::NEG_INFINITY, f64::max)
            - a.iter().copied().fold(f64::INFINITY, f64::min)
    };
    let peak = |a: &[f64]| a.iter().map(|v| v.abs()).fold(0.0, f64::max);
    let r = (
        max_abs_diff(&plant.pos_deg, &pos),
        span(&plant.pos_deg),
        max_abs_diff(&plant.rate_deg_s, &rate),
        peak(&plant.rate_deg_s),
    );
    let raw_dp = max_abs_diff(&plant.pos_deg, &raw);
    eprintln!(
        "val_mujoco {test:<22} ×{substeps} max |Δpos| {:.3e} deg ({:.3} h·peak; MuJoCo's own angle {:.3e}, {:.3} h·peak) of {:.3} deg travel ({:.2e}), max |Δrate| {:.3e} deg/s of {:.3} deg/s peak ({:.2e})",
        r.0,
        r.0 / (H_S * r.3),
        raw_dp,
        raw_dp / (H_S * r.3),
        r.1,
        r.0 / r.1,
        r.2,
        r.3,
        r.2 / r.3
    );
    r
}

fn model(effects: &[&str]) -> Model {
    Model::default_with("pressure_rate", effects).unwrap()
}

/// MuJoCo's semi-implicit Euler advances the angle with the step's end
/// rate, RK4 with its mean: MuJoCo's own angle leads by about h/2 times the
/// rate. `MujocoLoad` books that lead and reports the angle at the rates'
/// instant (engine.rs); what is left integrates MuJoCo's first-order rate
/// error (its implicit damping and soft friction), so the position
/// tolerance is one step's travel at the peak rate, h·max|ω|.
const H_S: f64 = 125e-6;

/// Steps of 10° on the rigid load with Coulomb + Stribeck + viscous
/// friction. Rate within 0.5 % of its peak: MuJoCo's first-order rate
/// error O(h·ω̇) at the step's torque transients; position within h·peak
/// (what each reaches, and MuJoCo's own angle: docs/measurements.md).
#[test]
fn val_mujoco_step() {
    let m = model(&["orifice_nonlinearity", "load_friction"]);
    let (dp, _, dr, peak) = compare(&m, "step 10", 0.5);
    assert!(dp < H_S * peak, "{dp} deg against h·peak = {}", H_S * peak);
    assert!(dr < 5e-3 * peak, "{dr} of {peak}");
}

/// A 2 Hz 5° sine through velocity reversals (the friction's sign changes
/// at each): the same tolerances (MuJoCo's own angle does better here:
/// viscous and dry friction dominate this motion, and the first-order lag
/// of MuJoCo's implicit damping, presumably, is what the raw angle's lead
/// partly cancelled; not separated here).
#[test]
fn val_mujoco_sine() {
    let m = model(&["orifice_nonlinearity", "load_friction"]);
    let (dp, _, dr, peak) = compare(&m, "sine 2 5", 1.0);
    assert!(dp < H_S * peak, "{dp} deg against h·peak = {}", H_S * peak);
    assert!(dr < 5e-3 * peak, "{dr} of {peak}");
}

/// A chirp 5 → 250 Hz through the two-inertia resonance (table side
/// 120 Hz with the actuator held, 190 Hz free): the twist rings in both.
/// No dry friction, so the motion is inertia and spring: the angle's
/// half-step lead is all MuJoCo's position error had (read raw), and with
/// it booked the position agrees to a tenth of h·peak; rate 0.5 %
/// (docs/measurements.md).
#[test]
fn val_mujoco_chirp_through_the_resonance() {
    let m = model(&["orifice_nonlinearity", "structural_resonance"]);
    let (dp, _, dr, peak) = compare(&m, "chirp 5 250 0.5 2", 2.0);
    assert!(
        dp < 0.1 * H_S * peak,
        "{dp} deg against h·peak/10 = {}",
        0.1 * H_S * peak
    );
    assert!(dr < 5e-3 * peak, "{dr} of {peak}");
}

/// Four MuJoCo steps per plant step (`MujocoLoad::with_substeps`) shrink
/// MuJoCo's first-order rate error on the chirp through the resonance by
/// more than half (first order: about four times; the plant's RK4 error is
/// far smaller, O(h⁴)).
#[test]
fn inv_mujoco_substeps_shrink_the_rate_error() {
    let m = model(&["orifice_nonlinearity", "structural_resonance"]);
    let (_, _, dr1, _) = compare_substeps(&m, "chirp 5 250 0.5 2", 2.0, 1);
    let (_, _, dr4, _) = compare_substeps(&m, "chirp 5 250 0.5 2", 2.0, 4);
    assert!(dr4 < 0.5 * dr1, "×4 {dr4} against ×1 {dr1} deg/s");
}

/// A 0.2 Hz 0.05° sine: peak demanded rate 0.063 °/s, so dry friction
/// (Ts = 30 N·m) dominates and the load sticks and slips. The soft
/// constraint's slip starts within a step of Karnopp's and its rate is
/// sharp, so the rate's tolerance is 1 % of its peak; position within
/// 0.2 % of the travel (nothing moves while stuck, so no lead
/// accumulates; docs/measurements.md).
#[test]
fn val_mujoco_low_rate_dry_friction() {
    let m = model(&["orifice_nonlinearity", "load_friction"]);
    let (dp, travel, dr, peak) = compare(&m, "sine 0.2 0.05", 5.0);
    assert!(dp < 2e-3 * travel, "{dp} of {travel}");
    assert!(dr < 1e-2 * peak, "{dr} of {peak}");
}

/// MuJoCo's dry friction is a soft constraint: under a torque below the
/// breakaway level the load creeps. With the MJCF's settings (time constant
/// two steps, impedance 0.9999) a torque of 2/3 Ts held for 1 s leaves a
/// creep far below the rate noise of the axis' own rate estimate
/// (the `vel` signal of a closed-loop run at rest: 250 Hz filter on the
/// differenced, 1e-5° noisy, 2e-5° quantised position, after a settled
/// 1° step): under 1 %.
#[test]
fn val_mujoco_dry_friction_creep_is_below_the_rate_noise() {
    let m = model(&["load_friction"]);
    let mut load = MujocoLoad::from_model(&m, &MjcfOptions::default()).unwrap();
    load.reset(LoadState::default()).unwrap();
    let mut s = LoadState::default();
    for _ in 0..8000 {
        s = load.step(20.0, H_S).unwrap();
    }
    let creep_deg_s = s.table_rate_rad_s.abs() / DEG;
    // The last 0.5 s of a 1° step, settled.
    let tr = closed_loop(&m, "step 1", 1.0);
    let vel = &tr.column("vel").unwrap()[2000..];
    let mean = vel.iter().sum::<f64>() / vel.len() as f64;
    let noise = (vel.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / vel.len() as f64).sqrt();
    eprintln!(
        "val_mujoco creep {creep_deg_s:.3e} deg/s after 1 s at 20 N·m (Ts 30), moved {:.3e} deg; rate noise 1σ {noise:.3e} deg/s",
        s.table_angle_rad / DEG
    );
    assert!(
        noise > 0.0 && creep_deg_s < 1e-2 * noise,
        "{creep_deg_s} vs {noise}"
    );
}

/// The travel stops: full hydraulic torque (Dm·Ps = 2100 N·m) into the
/// +180° stop from 170°: the soft limit (time constant two steps) holds the
/// load within 0.1° beyond it, at rest.
#[test]
fn val_mujoco_travel_stop_holds_the_load() {
    let m = model(&[]);
    let mut load = MujocoLoad::from_model(&m, &MjcfOptions::default()).unwrap();
    load.reset(LoadState {
        actuator_angle_rad: 170.0 * DEG,
        table_angle_rad: 170.0 * DEG,
        ..Default::default()
    })
    .unwrap();
    let mut peak = f64::NEG_INFINITY;
    let mut s = LoadState::default();
    for _ in 0..8000 {
        s = load.step(2100.0, H_S).unwrap();
        peak = peak.max(s.table_angle_rad / DEG);
    }
    eprintln!(
        "val_mujoco stop: peak {peak:.4} deg, final {:.4} deg, rate {:.2e} deg/s",
        s.table_angle_rad / DEG,
        s.table_rate_rad_s / DEG
    );
    assert!(peak > 180.0 && peak < 180.1, "{peak}");
    assert!((s.table_rate_rad_s / DEG).abs() < 1e-3);
}

/// The two-inertia resonance rings at the linearised model's eigenvalue:
/// after a 0.25 ms torque pulse, MuJoCo's twist θt − θm oscillates at the
/// damped frequency and decays at the rate of the complex eigenvalue pair
/// of the 4-state linear model (Jm, Jt, k, c and the bearing's B on the
/// actuator side; the plant's RK4 rings at it to 1e-4, see
/// fmscope-tests), read from the twist by Prony's method (see [`ring`]).
/// MuJoCo's `implicitfast` step is first order: at the plant's 125 µs step
/// (ω·h = 0.15 for the 190 Hz free-free mode) it rings and decays
/// slightly slow (tolerances 1 % and 3 %; docs/measurements.md), less at
/// a quarter of the step; a step four times shorter must cut both errors
/// at least three-fold.
#[test]
fn val_mujoco_resonance_matches_the_linearised_model() {
    use nalgebra::Matrix4;
    let m = model(&["structural_resonance"]);
    let l = fmscope_plant::load_of(&m);
    let r = l.resonance.unwrap();
    let (jm, jt, k, c, b) = (l.jm, r.jt, r.k, r.c, l.b);
    #[rustfmt::skip]
    let a = Matrix4::new(
        0.0, 1.0, 0.0, 0.0,
        -k / jm, -(b + c) / jm, k / jm, c / jm,
        0.0, 0.0, 0.0, 1.0,
        k / jt, c / jt, -k / jt, -c / jt,
    );
    let eig = a
        .complex_eigenvalues()
        .iter()
        .copied()
        .max_by(|x, y| x.im.partial_cmp(&y.im).unwrap())
        .unwrap();
    let (wd, sigma) = (eig.im, -eig.re);
    let ring_down = |h: f64| -> (f64, f64) {
        // The twist θt − θm [rad] at every step after a 1000 N·m·0.25 ms pulse.
        let mut load = MujocoLoad::from_model(&m, &MjcfOptions::default()).unwrap();
        load.reset(LoadState::default()).unwrap();
        let n = (0.1 / h).round() as usize;
        let pulse_steps = (0.25e-3 / h).round() as usize;
        let twist: Vec<f64> = (0..n)
            .map(|k| {
                let s = load
                    .step(if k < pulse_steps { 1000.0 } else { 0.0 }, h)
                    .unwrap();
                s.table_angle_rad - s.actuator_angle_rad
            })
            .collect();
        ring(&twist[pulse_steps + 2..], h)
    };
    let zeta = |w: f64, s: f64| s / (s * s + w * w).sqrt();
    let hz = |w: f64| w / (2.0 * std::f64::consts::PI);
    let mut errors = Vec::new();
    for h in [H_S, H_S / 4.0] {
        let (wd_mj, sigma_mj) = ring_down(h);
        eprintln!(
            "val_mujoco resonance, step {:.2} µs: eigenvalue {:.3} Hz damped, decay {:.2} 1/s (ζ {:.4}); MuJoCo {:.3} Hz, {:.2} 1/s (ζ {:.4})",
            h * 1e6,
            hz(wd),
            sigma,
            zeta(wd, sigma),
            hz(wd_mj),
            sigma_mj,
            zeta(wd_mj, sigma_mj),
        );
        errors.push(((wd_mj / wd - 1.0).abs(), (sigma_mj / sigma - 1.0).abs()));
    }
    assert!(errors[0].0 < 1e-2 && errors[0].1 < 3e-2, "{errors:?}");
    // First order: a quarter of the step cuts both errors at least 3-fold.
    assert!(
        errors[1].0 < errors[0].0 / 3.0 && errors[1].1 < errors[0].1 / 3.0,
        "{errors:?}"
    );
}

/// Damped frequency [rad/s] and decay rate [1/s] of the oscillating mode
/// in a signal sampled every `h` s from a linear system of order 4 (MuJoCo's
/// step is a linear map on this linear load): the recurrence
/// x[n] = Σ a_i·x[n−i] fitted by least squares (Prony's method), the roots
/// z of its characteristic polynomial, the complex pair's λ = ln z / h.
/// The slow real modes in the same signal (the rigid body's decay through
/// B) are separated exactly, where zero crossings and peaks would be
/// biased by them.
fn ring(x: &[f64], h: f64) -> (f64, f64) {
    use nalgebra::{DMatrix, DVector, Matrix4};
    let n = x.len() - 4;
    let a = DMatrix::from_fn(n, 4, |r, c| x[r + 3 - c]);
    let b = DVector::from_fn(n, |r, _| x[r + 4]);
    let coef = a.svd(true, true).solve(&b, 1e-14).expect("least squares");
    #[rustfmt::skip]
    let companion = Matrix4::new(
        coef[0], coef[1], coef[2], coef[3],
        1.0, 0.0, 0.0, 0.0,
        0.0, 1.0, 0.0, 0.0,
        0.0, 0.0, 1.0, 0.0,
    );
    let z = companion
        .complex_eigenvalues()
        .iter()
        .copied()
        .max_by(|p, q| p.im.partial_cmp(&q.im).unwrap())
        .unwrap();
    (z.arg() / h, -z.norm().ln() / h)
}

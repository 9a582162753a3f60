//! Physical invariants of the simulated axis.

use fmscope_plant::{Procedure, RunOptions, Simulation};
use fmscope_tests::*;

fn open_loop(
    m: &fmscope_plant::Model,
    drive_v: f64,
    rate_deg_s: f64,
    dp_bar: f64,
    d: f64,
) -> fmscope_plant::Trace {
    Simulation::new(
        m,
        &Procedure::parse("step 1").unwrap(),
        RunOptions {
            duration_s: Some(d),
            open_loop_drive_v: Some(drive_v),
            initial_rate_deg_s: rate_deg_s,
            initial_dp_bar: dp_bar,
            ..Default::default()
        },
    )
    .unwrap()
    .run()
    .unwrap()
}

/// Stored energy ½Jω² + (Vt/8β)·PL² [J] of a rigid axis.
fn energy(m: &fmscope_plant::Model, w_deg_s: f64, dp_bar: f64) -> f64 {
    let w = w_deg_s.to_radians();
    let pl = dp_bar * 1e5;
    0.5 * m.load.inertia_kg_m2 * w * w
        + m.actuator.volume_m3 / (8.0 * m.actuator.bulk_modulus_pa) * pl * pl
}

/// With zero drive the spool sits at null, so friction and leakage only
/// take energy out: the stored energy never rises, and the free axis comes
/// to rest.
#[test]
fn inv_zero_drive_dissipates_and_comes_to_rest() {
    for effects in [
        vec!["orifice_nonlinearity"],
        vec!["orifice_nonlinearity", "load_friction"],
        vec!["orifice_nonlinearity", "internal_leakage"],
    ] {
        let m = model("pressure_rate", &effects);
        let tr = open_loop(&m, 0.0, 100.0, 50.0, 2.0);
        let (v, p) = (col(&tr, "true_vel"), col(&tr, "true_dp"));
        let e: Vec<f64> = v.iter().zip(p).map(|(v, p)| energy(&m, *v, *p)).collect();
        // RK4 truncation per controller period is ~1e-12 relative.
        let worst_rise = e
            .windows(2)
            .map(|w| (w[1] - w[0]) / e[0])
            .fold(f64::MIN, f64::max);
        assert!(
            worst_rise < 1e-9,
            "{effects:?}: energy rose by {worst_rise:e} of E0"
        );
        let last = e[e.len() - 1] / e[0];
        eprintln!("{effects:?}: E(2 s)/E0 = {last:e}");
        assert!(last < 1e-3, "{effects:?}: {last}");
    }
    // With Coulomb friction the axis stops for good (Karnopp stick).
    let m = model("pressure_rate", &["orifice_nonlinearity", "load_friction"]);
    let tr = open_loop(&m, 0.0, 100.0, 0.0, 2.0);
    let v = col(&tr, "true_vel");
    assert_eq!(v[v.len() - 1], 0.0);
}

/// A blocked actuator's pressure rises at (4β/Vt)·Q.
#[test]
fn inv_blocked_actuator_pressure_rises_at_4beta_over_vt_times_flow() {
    let mut m = model("pressure_rate", &[]);
    m.load.inertia_kg_m2 = 1e12; // blocked
    let tr = open_loop(&m, 1.0, 0.0, 0.0, 0.05);
    let (t, p, q) = (col(&tr, "t"), col(&tr, "true_dp"), col(&tr, "flow_lpm"));
    let k = 4.0 * m.actuator.bulk_modulus_pa / m.actuator.volume_m3;
    // After the spool has settled (20 ms ≫ 1/ωv), compare the slope over one
    // period with the flow at its midpoint: RK4 at 125 µs keeps this < 1e-3.
    for i in [100, 150, 199] {
        let slope_pa_s = (p[i + 1] - p[i - 1]) * 1e5 / (t[i + 1] - t[i - 1]);
        let expect = k * q[i] / 60_000.0;
        let rel = (slope_pa_s - expect).abs() / expect.abs();
        assert!(
            rel < 1e-3,
            "t={} slope {slope_pa_s} vs {expect} ({rel})",
            t[i]
        );
    }
}

/// Same model file and seed: bit-identical output; another seed differs.
#[test]
fn regress_determinism_bit_for_bit() {
    let m = model(
        "pressure_rate",
        &["orifice_nonlinearity", "valve_stiction", "load_friction"],
    );
    let a = run(&m, "chirp 1 40 2 1", 1.0);
    let b = run(&m, "chirp 1 40 2 1", 1.0);
    for (ca, cb) in a.columns().iter().zip(b.columns()) {
        assert!(ca.iter().zip(cb).all(|(x, y)| x.to_bits() == y.to_bits()));
    }
    let mut m2 = m.clone();
    m2.sensors.seed = 2;
    let c = run(&m2, "chirp 1 40 2 1", 1.0);
    assert_ne!(a.column("pos"), c.column("pos"));
}

/// The limiter's command never leaves the envelope and is consistent:
/// command_pos is the integral of command_vel, which is that of command_acc.
#[test]
fn inv_limiter_envelope_and_consistency() {
    let m = model("pressure_rate", &["orifice_nonlinearity"]);
    let tr = run(&m, "step 90", 1.0);
    let (t, p, v, a) = (
        col(&tr, "t"),
        col(&tr, "command_pos"),
        col(&tr, "command_vel"),
        col(&tr, "command_acc"),
    );
    let dt = t[1] - t[0];
    for i in 1..t.len() {
        assert!(v[i].abs() <= m.limiter.vel_limit_deg_s * (1.0 + 1e-12));
        assert!(a[i].abs() <= m.limiter.acc_limit_deg_s2 * (1.0 + 1e-12));
        assert!((v[i] - v[i - 1] - a[i] * dt).abs() < 1e-9);
        assert!((p[i] - p[i - 1] - 0.5 * (v[i] + v[i - 1]) * dt).abs() < 1e-9);
    }
    // Arrives without overshoot (< 0.1 % of the step) and stays.
    let peak = p.iter().cloned().fold(f64::MIN, f64::max);
    assert!(peak < 90.0 * 1.001, "{peak}");
    assert!((p[p.len() - 1] - 90.0).abs() < 1e-6);
    // A sine inside the envelope is passed within 1e-3 deg.
    let tr = run(&m, "sine 1 30", 2.0);
    let worst = col(&tr, "command_pos")
        .iter()
        .zip(col(&tr, "demand_pos"))
        .skip(400)
        .map(|(c, d)| (c - d).abs())
        .fold(0.0, f64::max);
    assert!(worst < 1e-3, "{worst}");
}

/// The peak-rate test: limiter off, the 90° step saturates the valve; the
/// axis reaches the valve's no-load speed within 15 % (orifice law at
/// PL ≈ 0: Q = Kv·√Ps, ω = Q/Dm).
#[test]
fn val_peak_rate_close_to_no_load_speed() {
    let m = model("pressure_rate", &["orifice_nonlinearity"]);
    let tr = run(&m, "peak-rate", 1.0);
    let v = col(&tr, "true_vel");
    let peak = v.iter().cloned().fold(f64::MIN, f64::max);
    let kv = m.valve.rated_flow_lpm / 60_000.0 / (m.valve.rated_drop_bar * 1e5).sqrt();
    let no_load = (kv * (m.actuator.supply_pressure_bar * 1e5).sqrt() / m.actuator.dm_m3_per_rad)
        .to_degrees();
    eprintln!("peak rate {peak:.1} deg/s, no-load speed {no_load:.1} deg/s");
    assert!(
        peak < no_load * 1.001 && peak > 0.85 * no_load,
        "{peak} vs {no_load}"
    );
}

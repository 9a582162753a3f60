//! Each effect of the catalogue does what its equation says, measured on
//! the simulated axis against a value computed from its parameters.

use fmscope_plant::{Effect, Model, Procedure, RunOptions, Simulation, Trace};
use fmscope_tests::*;

fn open_loop(m: &Model, drive_v: f64, rate_deg_s: f64, duration_s: f64) -> Trace {
    Simulation::new(
        m,
        &Procedure::parse("step 1").unwrap(),
        RunOptions {
            duration_s: Some(duration_s),
            open_loop_drive_v: Some(drive_v),
            initial_rate_deg_s: rate_deg_s,
            ..Default::default()
        },
    )
    .unwrap()
    .run()
    .unwrap()
}

fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

/// valve_null_bias: a P displacement loop must hold the spool at null, so
/// the drive settles at −bias·drive_limit and the axis at
/// e = −bias·drive_limit/kp off its command.
#[test]
fn val_null_bias_gives_the_predicted_static_offset() {
    let mut m = model("displacement", &["orifice_nonlinearity", "valve_null_bias"]);
    let Some(Effect::ValveNullBias { bias_frac }) = m.effect("valve_null_bias").cloned() else {
        panic!()
    };
    m.sensors.pos_noise_deg = 0.0;
    let kp = match m.controller.structure {
        fmscope_plant::Structure::Displacement { kp_v_per_deg, .. } => kp_v_per_deg,
        _ => unreachable!(),
    };
    let tr = run(&m, "step 1", 1.5);
    let n = tr.len();
    let err = mean(&col(&tr, "pos")[n - 2000..]) - 1.0;
    let expect = bias_frac * m.controller.drive_limit_v / kp;
    eprintln!("null bias {bias_frac}: offset {err:.5} deg, predicted {expect:.5} deg");
    // Quantisation (2e-5 deg) is the only other error: 0.1 %.
    assert!(
        (err - expect).abs() < 1e-3 * expect.abs() + 2e-5,
        "{err} vs {expect}"
    );
    let drive = mean(&col(&tr, "drive")[n - 2000..]);
    assert!(
        (drive + bias_frac * m.controller.drive_limit_v).abs() < 1e-3,
        "{drive}"
    );
}

/// transport_delay of 1.3 controller periods (not a whole number of
/// samples): the spool stays at rest exactly until the delay has passed.
#[test]
fn val_transport_delay_is_exact_for_fractional_samples() {
    let mut m = model("pressure_rate", &["transport_delay"]);
    let delay_s = 1.3 / m.controller.rate_hz;
    if let Some(Effect::TransportDelay { delay_s: d }) =
        m.effects.iter_mut().find(|e| e.name() == "transport_delay")
    {
        *d = delay_s;
    }
    let tr = open_loop(&m, 1.0, 0.0, 0.01);
    let mut undelayed = m.clone();
    undelayed.effects.clear();
    let tu = open_loop(&undelayed, 1.0, 0.0, 0.01);
    let (t, x, xu) = (col(&tr, "t"), col(&tr, "spool_pos"), col(&tu, "spool_pos"));
    assert_eq!(x[1], 0.0, "moved before the delay");
    assert!(x[2] > 0.0, "not moving after the delay");
    // x(t) = x_undelayed(t − delay): compare with the undelayed run
    // interpolated at t − delay; the spool is smooth (200 Hz), so linear
    // interpolation between 4 kHz samples is good to 1e-3 of full stroke.
    for i in 2..t.len() {
        let tau = (t[i] - delay_s) * m.controller.rate_hz;
        let (j, a) = (tau.floor() as usize, tau.fract());
        let want = xu[j] + a * (xu[j + 1] - xu[j]);
        assert!((x[i] - want).abs() < 1e-3, "t={} {} vs {want}", t[i], x[i]);
    }
}

/// pressure_sensor_lag: the measured Δp lags the true one as a first-order
/// lag, phase −atan(2πfτ) at the excitation frequency.
#[test]
fn val_pressure_sensor_lag_phase_is_first_order() {
    let mut m = model(
        "pressure_rate",
        &["orifice_nonlinearity", "pressure_sensor_lag"],
    );
    m.sensors.dp_noise_bar = 0.0;
    let tau = 0.5e-3;
    let f = 20.0;
    let tr = run(&m, "sine 20 2", 1.0);
    let t = col(&tr, "t");
    let i = t.partition_point(|&x| x < 0.5);
    let p = fmscope_analysis::measures::sine::dwell_response(
        &t[i..],
        &col(&tr, "true_dp")[i..],
        &col(&tr, "dp")[i..],
        f,
    )
    .unwrap();
    let want = -(2.0 * std::f64::consts::PI * f * tau).atan().to_degrees();
    eprintln!(
        "sensor lag: phase {:.3} deg (want {want:.3}), gain {:.5}",
        p.phase_deg, p.gain
    );
    // The lag is integrated exactly by RK4; harmonics of Δp shift the fit a little.
    assert!(
        (p.phase_deg - want).abs() < 0.05,
        "{} vs {want}",
        p.phase_deg
    );
    assert!(
        (p.gain - want.to_radians().cos()).abs() < 1e-3,
        "{}",
        p.gain
    );
}

/// structural_resonance: with the actuator held by very stiff oil and the
/// table swinging, the table rings at the frequency of the linearised
/// two-inertia + oil model (eigenvalues of its state matrix), close to the
/// model's `freq_hz`.
#[test]
fn val_structural_resonance_rings_at_its_frequency() {
    let mut m = model("pressure_rate", &["structural_resonance"]);
    let Some(Effect::StructuralResonance {
        freq_hz,
        damping_ratio,
        table_inertia_frac,
    }) = m.effect("structural_resonance").cloned()
    else {
        panic!()
    };
    m.actuator.bulk_modulus_pa *= 1e4; // oil spring 1e4 times the shaft's
    m.simulation.max_step_s = 2e-6;
    m.load.viscous_n_m_s_per_rad = 0.0;
    let tr = open_loop(&m, 0.0, 10.0, 0.1);
    let (t, v) = (col(&tr, "t"), col(&tr, "true_vel"));
    let from = t.partition_point(|&x| x < 0.01);
    let crossings: Vec<f64> = (from + 1..t.len())
        .filter(|&i| v[i - 1] < 0.0 && v[i] >= 0.0)
        .map(|i| t[i - 1] + (t[i] - t[i - 1]) * (-v[i - 1]) / (v[i] - v[i - 1]))
        .collect();
    let f = (crossings.len() - 1) as f64 / (crossings[crossings.len() - 1] - crossings[0]);
    // Linearised: states θm, ωm, θt, ωt, PL [bar, for a well-scaled matrix]
    // (spool at null: flow −Kc·PL).
    let j = m.load.inertia_kg_m2;
    let (jt, jm) = (table_inertia_frac * j, (1.0 - table_inertia_frac) * j);
    let k = jt * (2.0 * std::f64::consts::PI * freq_hz).powi(2);
    let c = 2.0 * damping_ratio * (k * jt).sqrt();
    let cap = 4.0 * m.actuator.bulk_modulus_pa / m.actuator.volume_m3;
    let dm = m.actuator.dm_m3_per_rad;
    #[rustfmt::skip]
    let a = nalgebra::DMatrix::from_row_slice(5, 5, &[
        0.0, 1.0, 0.0, 0.0, 0.0,
        -k / jm, -c / jm, k / jm, c / jm, dm * 1e5 / jm,
        0.0, 0.0, 0.0, 1.0, 0.0,
        k / jt, c / jt, -k / jt, -c / jt, 0.0,
        0.0, -cap * dm / 1e5, 0.0, 0.0, -cap * m.valve.kc_m3_per_s_pa,
    ]);
    let want = a
        .complex_eigenvalues()
        .iter()
        .map(|e| e.im.abs() / (2.0 * std::f64::consts::PI))
        .filter(|&fr| fr < 10.0 * freq_hz)
        .fold(0.0, f64::max);
    eprintln!("resonance: rings at {f:.3} Hz; linearised model {want:.3} Hz; freq_hz {freq_hz}");
    // Zero crossings at 4 kHz with linear interpolation over ~11 periods:
    // 1e-4 relative; RK4 at 2 µs adds nothing visible.
    assert!((f - want).abs() < 1e-4 * want, "{f} vs {want}");
    assert!((f - freq_hz).abs() < 0.01 * freq_hz, "{f} vs {freq_hz}");
}

/// internal_leakage: a blocked actuator with the spool at null loses its
/// pressure with time constant Vt/(4β(Kc + Ctp)).
#[test]
fn val_internal_leakage_decay_time_constant() {
    let mut m = model("pressure_rate", &["internal_leakage"]);
    let Some(Effect::InternalLeakage {
        ctp_m3_per_s_pa, ..
    }) = m.effect("internal_leakage").cloned()
    else {
        panic!()
    };
    m.load.inertia_kg_m2 = 1e12;
    let tr = Simulation::new(
        &m,
        &Procedure::parse("step 1").unwrap(),
        RunOptions {
            duration_s: Some(0.05),
            open_loop_drive_v: Some(0.0),
            initial_dp_bar: 100.0,
            ..Default::default()
        },
    )
    .unwrap()
    .run()
    .unwrap();
    let (t, p) = (col(&tr, "t"), col(&tr, "true_dp"));
    let tau = m.actuator.volume_m3
        / (4.0 * m.actuator.bulk_modulus_pa * (m.valve.kc_m3_per_s_pa + ctp_m3_per_s_pa));
    let i = 100;
    let measured = -t[i] / (p[i] / p[0]).ln();
    eprintln!("leakage: tau {measured:.5} s, predicted {tau:.5} s");
    assert!((measured - tau).abs() < 1e-3 * tau, "{measured} vs {tau}");
}

/// load_friction: the Coulomb level decelerates a free axis at Tc/J once
/// past the Stribeck region (zero drive, spool at null; the oil and viscous
/// terms made negligible).
#[test]
fn val_load_friction_coulomb_deceleration() {
    let mut m = model("pressure_rate", &["load_friction"]);
    let Some(Effect::LoadFriction { coulomb_n_m, .. }) = m.effect("load_friction").cloned() else {
        panic!()
    };
    if let Some(Effect::LoadFriction {
        viscous_n_m_s_per_rad,
        ..
    }) = m.effects.iter_mut().find(|e| e.name() == "load_friction")
    {
        *viscous_n_m_s_per_rad = 0.0;
    }
    m.load.viscous_n_m_s_per_rad = 0.0;
    m.actuator.dm_m3_per_rad = 1e-9; // decouple the oil
    let tr = open_loop(&m, 0.0, 50.0, 0.02);
    let (t, v) = (col(&tr, "t"), col(&tr, "true_vel"));
    let decel = (v[0] - v[40]) / (t[40] - t[0]); // deg/s², at 50..>40 deg/s ≫ 2 deg/s Stribeck
    let want = (coulomb_n_m / m.load.inertia_kg_m2).to_degrees();
    eprintln!("friction: deceleration {decel:.2} deg/s^2, Tc/J {want:.2}");
    assert!((decel - want).abs() < 1e-3 * want, "{decel} vs {want}");
}

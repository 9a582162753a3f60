use super::*;
use crate::model::{Effect, StictionForm};
use crate::{Procedure, RunOptions, Simulation};

/// The default axis with `two_parameter` stiction (fs = 0.02, fd =
/// 0.01), a null bias, a delay of 1.2 controller periods and the
/// transducer lag; the load held by a breakaway torque it never reaches,
/// so the valve subsystem's measured rate (0) is exact.
fn held_load_model() -> Model {
    held_load_model_in(StictionForm::TwoParameter)
}

/// [`held_load_model`] with its stiction in `form` (the levels 0.02 and
/// 0.01: fs and fd, or S and J).
fn held_load_model_in(form_in: StictionForm) -> Model {
    let mut m = Model::default_with(
        "pressure_rate",
        &[
            "orifice_nonlinearity",
            "valve_stiction",
            "valve_null_bias",
            "transport_delay",
            "pressure_sensor_lag",
            "load_friction",
        ],
    )
    .unwrap();
    for e in &mut m.effects {
        match e {
            Effect::ValveStiction {
                static_frac,
                coulomb_frac,
                form,
            } => (*static_frac, *coulomb_frac, *form) = (0.02, 0.01, form_in),
            Effect::TransportDelay { delay_s } => *delay_s = 0.3e-3,
            Effect::LoadFriction { static_n_m, .. } => *static_n_m = 1e6,
            _ => {}
        }
    }
    m.sensors.dp_noise_bar = 0.0;
    m.validate().unwrap();
    m
}

/// Open-loop drive: a 2 Hz, 3 V sine plus a 37 Hz, 0.4 V one [V].
fn drive_profile(n: usize) -> Vec<f64> {
    (0..n)
        .map(|k| {
            let t = k as f64 / 4000.0;
            3.0 * (2.0 * PI * 2.0 * t).sin() + 0.4 * (2.0 * PI * 37.0 * t).sin()
        })
        .collect()
}

fn valve_alone(m: &Model, drive: &[f64]) -> ValveResponse {
    let t: Vec<f64> = (0..drive.len()).map(|k| k as f64 / 4000.0).collect();
    let rate = vec![0.0; drive.len()];
    simulate_valve(
        m,
        &ValveRun {
            t_s: &t,
            drive_v: drive,
            rate_deg_s: &rate,
            initial_dp_bar: 0.0,
            dp_restart: None,
            spool_restart: SpoolRestart::Off,
        },
    )
    .unwrap()
}

/// `simulate_valve` with a stiction form on the command
/// (`two_parameter`, `kano`, `choudhury`) reproduces the whole axis'
/// valve (same drive, open loop, load held): spool to 1e-12 and Δp
/// reading to 1e-9 bar over 0.5 s (measured: 0, bit for bit).
#[test]
fn val_simulation_command_stiction_valve_subsystem_matches_the_whole_axis() {
    let n = 2000;
    let drive = drive_profile(n);
    let opts = RunOptions {
        duration_s: Some((n - 1) as f64 / 4000.0),
        open_loop_drive_profile_v: Some(drive.clone()),
        ..Default::default()
    };
    for form in [
        StictionForm::TwoParameter,
        StictionForm::Kano,
        StictionForm::Choudhury,
    ] {
        let m = held_load_model_in(form);
        let axis = Simulation::new(&m, &Procedure::parse("step 1").unwrap(), opts.clone())
            .unwrap()
            .run()
            .unwrap();
        assert_eq!(axis.len(), n);
        assert!(axis.column("true_vel").unwrap().iter().all(|&v| v == 0.0));
        let alone = valve_alone(&m, &drive);
        let max_diff = |a: &[f64], b: &[f64]| {
            a.iter()
                .zip(b)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max)
        };
        let d_spool = max_diff(&alone.spool, axis.column("spool_pos").unwrap());
        let d_dp = max_diff(&alone.dp_bar, axis.column("dp").unwrap());
        eprintln!("{form:?} valve: subsystem vs axis: spool {d_spool:.1e}, dp {d_dp:.1e} bar");
        assert!(d_spool < 1e-12 && d_dp < 1e-9, "{form:?}: {d_spool} {d_dp}");
        // And the stiction does act, on the order of its band. He's map
        // lags the command by more than its slip lag fd = 0.01
        // somewhere, Kano's and Choudhury's by more than their moving
        // lag (S − J)/2 = 0.005. Above: He's fs plus the 37 Hz sine's
        // motion in one sample (2.3e-3), times the spool's 4.6 % step
        // overshoot at ζ = 0.7 (a margin, not a bound on its response to
        // any input): 0.0234, as before; Kano's (S + J)/2 = 0.015, the
        // most a stuck Kano valve lags (the command within S back and J
        // on of its anchor), plus both sines' motion in a sample
        // (3.3e-3), times the same: 0.0192. Choudhury's re-anchoring at
        // every turn bounds nothing; its 0.0296 (S + (S − J)/2 = 0.025
        // plus a sample's motion, times the same) checks only that it
        // stays of the band's order on this drive (measured 0.0181).
        let (lo, hi) = match form {
            StictionForm::TwoParameter => (0.01, 0.0234),
            StictionForm::Kano => (0.005, 0.0192),
            StictionForm::Choudhury => (0.005, 0.0296),
            StictionForm::Karnopp => unreachable!("a form on the command"),
        };
        let mut clean = m.clone();
        clean.effects.retain(|e| e.name() != "valve_stiction");
        let lag = max_diff(&alone.spool, &valve_alone(&clean, &drive).spool);
        eprintln!("{form:?} valve: largest spool lag behind the clean valve {lag:.4}");
        assert!(lag > lo && lag < hi, "{form:?}: {lag}");
    }
}

/// fs = fd = 0: the `two_parameter` valve subsystem is the clean one,
/// bit for bit.
#[test]
fn two_parameter_valve_subsystem_without_band_is_the_clean_valve() {
    let mut m = held_load_model();
    let clean = {
        let mut c = m.clone();
        c.effects.retain(|e| e.name() != "valve_stiction");
        c
    };
    for e in &mut m.effects {
        if let Effect::ValveStiction {
            static_frac,
            coulomb_frac,
            ..
        } = e
        {
            (*static_frac, *coulomb_frac) = (0.0, 0.0);
        }
    }
    let drive = drive_profile(1000);
    assert_eq!(valve_alone(&m, &drive), valve_alone(&clean, &drive));
}

/// A load with the constant torque `load.offset_n_m` = T0 and nothing
/// else (no Δp, no viscous friction, no load friction).
fn offset_load(t0: f64) -> Model {
    let mut m = Model::default_with("pressure_rate", &[]).unwrap();
    m.load.inertia_kg_m2 = 2.0;
    m.load.viscous_n_m_s_per_rad = 0.0;
    m.load.offset_n_m = t0;
    m.validate().unwrap();
    m
}

/// The load alone under Δp = 0 for 0.5 s at 4 kHz, from `rate0` [deg/s].
fn free_load(m: &Model, rate0: f64) -> LoadResponse {
    let n = 2001;
    let t: Vec<f64> = (0..n).map(|k| k as f64 / 4000.0).collect();
    let dp = vec![0.0; n];
    simulate_load(
        m,
        &LoadRun {
            t_s: &t,
            dp_bar: &dp,
            initial_pos_deg: 0.0,
            initial_rate_deg_s: rate0,
            rate_restart: None,
        },
    )
    .unwrap()
}

/// `J·ω̇ = −T0` with no drive: the rate falls (T0 > 0) or rises (T0 <
/// 0) linearly at T0/J, to 1e-6 relative, and the displacement is its
/// integral.
#[test]
fn inv_offset_torque_accelerates_a_free_load_at_minus_t0_over_j() {
    for t0 in [3.0, -3.0] {
        let m = offset_load(t0);
        let r = free_load(&m, 100.0);
        let acc_deg_s2 = -t0 / m.load.inertia_kg_m2 / DEG;
        let t_end = 0.5;
        let want_rate = 100.0 + acc_deg_s2 * t_end;
        let want_pos = 100.0 * t_end + 0.5 * acc_deg_s2 * t_end * t_end;
        let (rate, pos) = (r.rate_deg_s[2000], r.pos_deg[2000]);
        assert!(
            ((rate - want_rate) / want_rate).abs() < 1e-6,
            "T0 = {t0}: rate {rate}, want {want_rate}"
        );
        assert!(
            ((pos - want_pos) / want_pos).abs() < 1e-6,
            "T0 = {t0}: pos {pos}, want {want_pos}"
        );
    }
}

/// A free load coasting against pure Coulomb friction (Tc = Ts = 20
/// N·m, no viscous term, Δp = 0) stops where the sliding law says:
/// after `t* = J·ω0/Tc` (mid-step here), at `θ* = J·ω0²/(2·Tc)`, and
/// stays there. With the stop located inside the step (as the whole
/// axis locates it) RK4 is exact on the constant deceleration, so the
/// rest position holds to 1e-9 deg; an unlocated stop lets the friction
/// run on to the end of its step and ends up to `Tc/(2J)·h²` short
/// (1e-5 deg here), and at a reversal it pushes the wrong way for the
/// rest of the step (before the location, a load with friction scored
/// 0.0139 against its own simulation's 0.0018 on the two-effect case).
#[test]
fn val_coulomb_stop_of_a_coasting_load_is_located_inside_the_step() {
    let mut m = offset_load(0.0);
    m.add_effect("load_friction").unwrap();
    for e in &mut m.effects {
        if let Effect::LoadFriction {
            coulomb_n_m,
            static_n_m,
            viscous_n_m_s_per_rad,
            ..
        } = e
        {
            (*coulomb_n_m, *static_n_m, *viscous_n_m_s_per_rad) = (20.0, 20.0, 0.0);
        }
    }
    m.validate().unwrap();
    let w0 = 100.0 * DEG;
    let (j, tc) = (m.load.inertia_kg_m2, 20.0);
    let t_stop = j * w0 / tc;
    // The stop falls between samples (not on a step boundary).
    assert!((t_stop * 4000.0).fract() > 0.05, "{t_stop}");
    let r = free_load(&m, 100.0);
    let want_deg = j * w0 * w0 / (2.0 * tc) / DEG;
    let k_stop = (t_stop * 4000.0).ceil() as usize;
    for k in k_stop..r.pos_deg.len() {
        assert_eq!(r.rate_deg_s[k], 0.0, "sample {k} moves");
        assert!(
            (r.pos_deg[k] - want_deg).abs() < 1e-9,
            "sample {k}: {} deg, want {want_deg}",
            r.pos_deg[k]
        );
    }
    // Before the stop, the rate falls at Tc/J.
    let k = k_stop - 10;
    let want_rate = (w0 - tc / j * k as f64 / 4000.0) / DEG;
    assert!(
        (r.rate_deg_s[k] - want_rate).abs() < 1e-9,
        "{}",
        r.rate_deg_s[k]
    );
}

/// A body at rest stays stuck under a constant torque T0 when the
/// breakaway level is at least |T0|, in the load subsystem and in the
/// whole axis (drive 0, so Δp stays 0 while the load does not move);
/// and breaks away when it is below.
#[test]
fn inv_offset_torque_below_breakaway_leaves_a_body_at_rest() {
    let with_friction = |t0: f64, stat: f64| {
        let mut m = offset_load(t0);
        m.add_effect("load_friction").unwrap();
        for e in &mut m.effects {
            if let Effect::LoadFriction {
                coulomb_n_m,
                static_n_m,
                ..
            } = e
            {
                (*coulomb_n_m, *static_n_m) = (0.5 * stat, stat);
            }
        }
        m.validate().unwrap();
        m
    };
    for t0 in [5.0, -5.0] {
        let stuck = with_friction(t0, t0.abs());
        let r = free_load(&stuck, 0.0);
        assert!(r.rate_deg_s.iter().all(|&v| v == 0.0), "T0 = {t0}");
        assert!(r.pos_deg.iter().all(|&v| v == 0.0), "T0 = {t0}");
        let n = 2000;
        let opts = RunOptions {
            duration_s: Some((n - 1) as f64 / 4000.0),
            open_loop_drive_profile_v: Some(vec![0.0; n]),
            ..Default::default()
        };
        let axis = Simulation::new(&stuck, &Procedure::parse("step 1").unwrap(), opts.clone())
            .unwrap()
            .run()
            .unwrap();
        assert!(
            axis.column("true_vel").unwrap().iter().all(|&v| v == 0.0),
            "T0 = {t0}: the whole axis moved"
        );
        // Below |T0| it breaks away, in the direction of −T0.
        let slips = with_friction(t0, 0.8 * t0.abs());
        let r = free_load(&slips, 0.0);
        assert!(
            r.rate_deg_s[2000] * t0 < 0.0,
            "T0 = {t0}: {}",
            r.rate_deg_s[2000]
        );
        let axis = Simulation::new(&slips, &Procedure::parse("step 1").unwrap(), opts)
            .unwrap()
            .run()
            .unwrap();
        let v = axis.column("true_vel").unwrap();
        assert!(v[n - 1] * t0 < 0.0, "T0 = {t0}: whole axis {}", v[n - 1]);
    }
}

/// The spool restart inverts the flow balance: the whole axis with the
/// catalogue's Karnopp stiction on a 1 Hz, 5° sine, noise-free, its
/// true Δp and rate fed to the valve subsystem restarted every 50 ms
/// (200 samples). At each restart the subsystem's spool is the axis'
/// spool to 2e-3 of the stroke (a seventh of the stick band 0.014;
/// measured 6.4e-4: the slope of Δp fitted over ±1 ms against its
/// instant value). With the breakaway 3 % high, the free-running spool
/// misses a slip and is off by most of a jump (fs − fd = 0.007;
/// measured 6.6e-3) at some restart; restarted, it is put back within
/// the same 2e-3.
#[test]
fn val_spool_restart_puts_the_spool_where_the_flow_says() {
    let mut m =
        Model::default_with("pressure_rate", &["orifice_nonlinearity", "valve_stiction"]).unwrap();
    m.sensors.dp_noise_bar = 0.0;
    m.sensors.pos_noise_deg = 0.0;
    let p = Procedure::parse("sine 1 5").unwrap();
    let opts = RunOptions {
        duration_s: Some(1.0),
        ..Default::default()
    };
    let tr = Simulation::new(&m, &p, opts).unwrap().run().unwrap();
    let c = |name: &str| tr.column(name).unwrap();
    let worst = |model: &Model, spool_restart: SpoolRestart| -> f64 {
        let v = simulate_valve(
            model,
            &ValveRun {
                t_s: c("t"),
                drive_v: c("drive"),
                rate_deg_s: c("true_vel"),
                initial_dp_bar: c("true_dp")[0],
                dp_restart: Some((c("true_dp"), 200)),
                spool_restart,
            },
        )
        .unwrap();
        (200..v.spool.len())
            .step_by(200)
            .map(|k| (v.spool[k] - c("spool_pos")[k]).abs())
            .fold(0.0, f64::max)
    };
    let path = "effects.valve_stiction.static_frac";
    let high = m
        .with_params(&[(path, 1.03 * m.param(path).unwrap())])
        .unwrap();
    let (own, high_with, high_without) = (
        worst(&m, SpoolRestart::AtRestarts),
        worst(&high, SpoolRestart::AtRestarts),
        worst(&high, SpoolRestart::Off),
    );
    eprintln!(
        "spool at the restarts: {own:.2e}; breakaway 3 % high: {high_with:.2e} restarted, {high_without:.2e} free"
    );
    assert!(own < 2e-3, "{own}");
    assert!(high_with < 2e-3, "{high_with}");
    assert!(high_without > 5e-3, "{high_without}");
}

/// The flow law inverted: every spool position of the stroke comes
/// back from its flow to 1e-12 at several load pressures (up to within
/// 0.1 % of supply, where the orifice's drop is laminar), with and
/// without the orifice law, and a flow beyond the open valve's gives
/// the stop.
#[test]
fn inv_spool_for_flow_inverts_the_flow_law() {
    for effects in [&["orifice_nonlinearity"][..], &[]] {
        let m = Model::default_with("pressure_rate", effects).unwrap();
        spool_for_flow_inverts(&Plant::from_model(&m).valve);
    }
}

fn spool_for_flow_inverts(valve: &crate::valve::ServoValve) {
    let ps_bar = valve.ps / BAR;
    for pl_bar in [
        -0.999 * ps_bar,
        -150.0,
        -20.0,
        0.0,
        35.0,
        150.0,
        0.999 * ps_bar,
    ] {
        let pl = pl_bar * BAR;
        for i in -20..=20 {
            let x = i as f64 / 20.0;
            let back = valve.spool_for_flow(valve.flow(x, pl), pl);
            assert!((back - x).abs() < 1e-12, "x {x} at {pl_bar} bar: {back}");
        }
        assert_eq!(
            valve.spool_for_flow(2.0 * valve.flow(1.0, pl).abs() + 1.0, pl),
            1.0
        );
        assert_eq!(
            valve.spool_for_flow(-2.0 * valve.flow(-1.0, pl).abs() - 1.0, pl),
            -1.0
        );
    }
    assert_eq!(valve.spool_for_flow(f64::NAN, 0.0), 0.0);
}

/// Multiple shooting: at every restart sample the output equals the
/// measurement it restarts from (the valve's Δp without a transducer
/// lag, the load's rate), whatever the free run had drifted to; a
/// restart series of the wrong length is refused, naming it.
#[test]
fn restarts_put_the_output_back_on_the_measurement() {
    let m = Model::default_with("pressure_rate", &["orifice_nonlinearity"]).unwrap();
    let n = 400;
    let t: Vec<f64> = (0..n).map(|k| k as f64 / 4000.0).collect();
    let drive: Vec<f64> = t
        .iter()
        .map(|t| 0.5 * (2.0 * PI * 20.0 * t).sin())
        .collect();
    let zero = vec![0.0; n];
    // A "measured" Δp and rate unrelated to the drive, so a free run
    // would not follow them.
    let meas: Vec<f64> = t
        .iter()
        .map(|t| 50.0 * (2.0 * PI * 7.0 * t).cos())
        .collect();
    let v = simulate_valve(
        &m,
        &ValveRun {
            t_s: &t,
            drive_v: &drive,
            rate_deg_s: &zero,
            initial_dp_bar: 0.0,
            dp_restart: Some((&meas, 40)),
            spool_restart: SpoolRestart::Off,
        },
    )
    .unwrap();
    let l = simulate_load(
        &m,
        &LoadRun {
            t_s: &t,
            dp_bar: &zero,
            initial_pos_deg: 0.0,
            initial_rate_deg_s: 0.0,
            rate_restart: Some((&meas, 40)),
        },
    )
    .unwrap();
    for k in (40..n).step_by(40) {
        assert!(
            (v.dp_bar[k] - meas[k]).abs() < 1e-9,
            "valve {k}: {}",
            v.dp_bar[k]
        );
        assert!(
            (l.rate_deg_s[k] - meas[k]).abs() < 1e-9,
            "load {k}: {}",
            l.rate_deg_s[k]
        );
    }
    // Between restarts the free run departs from the measurement.
    assert!((v.dp_bar[39] - meas[39]).abs() > 1.0, "{}", v.dp_bar[39]);
    let err = simulate_valve(
        &m,
        &ValveRun {
            t_s: &t,
            drive_v: &drive,
            rate_deg_s: &zero,
            initial_dp_bar: 0.0,
            dp_restart: Some((&meas[..10], 40)),
            spool_restart: SpoolRestart::Off,
        },
    )
    .unwrap_err()
    .to_string();
    assert!(err.contains("restart Δp has 10 samples"), "{err}");
}

/// `simulate_valve_while` hands over every sample in order, exactly
/// what `simulate_valve` returns, and stops at the first refusal: a
/// scan that stops a model mid-run has seen its true outputs.
#[test]
fn a_valve_run_stopped_by_its_caller_hands_over_the_samples_of_the_whole_run() {
    let m =
        Model::default_with("pressure_rate", &["orifice_nonlinearity", "valve_stiction"]).unwrap();
    let n = 800;
    let t: Vec<f64> = (0..n).map(|k| k as f64 / 4000.0).collect();
    let drive: Vec<f64> = t.iter().map(|t| 0.4 * (2.0 * PI * 9.0 * t).sin()).collect();
    let rate: Vec<f64> = t.iter().map(|t| 5.0 * (2.0 * PI * 9.0 * t).cos()).collect();
    let meas: Vec<f64> = t
        .iter()
        .map(|t| 20.0 * (2.0 * PI * 9.0 * t).sin())
        .collect();
    let run = ValveRun {
        t_s: &t,
        drive_v: &drive,
        rate_deg_s: &rate,
        initial_dp_bar: 0.0,
        dp_restart: Some((&meas, 10)),
        spool_restart: SpoolRestart::AtRestarts,
    };
    let whole = simulate_valve(&m, &run).unwrap();
    let mut seen = Vec::new();
    let all = simulate_valve_while(&m, &run, &mut |k, dp| {
        assert_eq!(k, seen.len(), "samples in order");
        seen.push(dp);
        true
    })
    .unwrap()
    .expect("never stopped");
    assert_eq!(all.dp_bar, whole.dp_bar);
    assert_eq!(seen, whole.dp_bar);
    let stop_at = 333;
    let mut calls = 0;
    let stopped = simulate_valve_while(&m, &run, &mut |k, dp| {
        assert_eq!(dp.to_bits(), whole.dp_bar[k].to_bits(), "sample {k}");
        calls += 1;
        k < stop_at
    })
    .unwrap();
    assert!(stopped.is_none());
    assert_eq!(calls, stop_at + 1, "nothing is simulated past the refusal");
}

/// Two models simulated side by side give, each, what it gives alone,
/// bit for bit: the karnopp spool (events located inside steps), the
/// three forms on the command, delays that split the period
/// differently (steps paired across unlike lists), a model without
/// stiction, an invalid model (its error, the other lane unharmed),
/// both restarts; one lane stopped by its caller leaves the other to
/// run on, and is handed exactly the samples it would be alone.
#[test]
fn two_valve_runs_side_by_side_are_each_the_run_alone() {
    let karnopp = |stat: f64, coul: f64| {
        Model::default_with(
            "pressure_rate",
            &[
                "orifice_nonlinearity",
                "valve_stiction",
                "pressure_sensor_lag",
            ],
        )
        .unwrap()
        .with_params(&[
            ("effects.valve_stiction.static_frac", stat),
            ("effects.valve_stiction.coulomb_frac", coul),
        ])
        .unwrap()
    };
    let delayed = |form: StictionForm, delay_s: f64| {
        let mut m = held_load_model_in(form);
        for e in &mut m.effects {
            if let Effect::TransportDelay { delay_s: d } = e {
                *d = delay_s;
            }
        }
        m
    };
    let mut invalid = karnopp(0.01, 0.006);
    invalid.valve.natural_freq_hz = -1.0;
    assert!(invalid.validate().is_err());
    let models = [
        karnopp(0.01, 0.006),
        karnopp(0.02, 0.004),
        Model::default_with("pressure_rate", &["orifice_nonlinearity"]).unwrap(),
        delayed(StictionForm::TwoParameter, 0.3e-3),
        delayed(StictionForm::Kano, 0.8e-3),
        delayed(StictionForm::Choudhury, 0.0),
        invalid,
    ];
    let n = 1200;
    let t: Vec<f64> = (0..n).map(|k| k as f64 / 4000.0).collect();
    let drive = drive_profile(n);
    let rate: Vec<f64> = t.iter().map(|t| 5.0 * (2.0 * PI * 2.0 * t).cos()).collect();
    let meas: Vec<f64> = t
        .iter()
        .map(|t| 20.0 * (2.0 * PI * 2.0 * t).sin())
        .collect();
    for spool_restart in [SpoolRestart::Off, SpoolRestart::AtRestarts] {
        let run = ValveRun {
            t_s: &t,
            drive_v: &drive,
            rate_deg_s: &rate,
            initial_dp_bar: 0.0,
            dp_restart: Some((&meas, 20)),
            spool_restart,
        };
        let alone: Vec<_> = models.iter().map(|m| simulate_valve(m, &run)).collect();
        assert!(alone[..6].iter().all(Result::is_ok));
        for (a, ma) in models.iter().enumerate() {
            for (b, mb) in models.iter().enumerate() {
                let [ra, rb] =
                    simulate_valve_pair_while([ma, mb], &run, [&mut |_, _| true, &mut |_, _| true]);
                assert_eq!(ra.map(Option::unwrap), alone[a], "{a} beside {b}");
                assert_eq!(rb.map(Option::unwrap), alone[b], "{b} beside {a}");
            }
        }
        // Lane 0 stopped at sample 333; lane 1 runs on alone.
        let whole = [alone[0].clone().unwrap(), alone[4].clone().unwrap()];
        let (mut seen0, mut seen1) = (Vec::new(), Vec::new());
        let [r0, r1] = simulate_valve_pair_while(
            [&models[0], &models[4]],
            &run,
            [
                &mut |k, dp: f64| {
                    seen0.push((k, dp.to_bits()));
                    k < 333
                },
                &mut |k, dp: f64| {
                    seen1.push((k, dp.to_bits()));
                    true
                },
            ],
        );
        assert_eq!(r0.unwrap(), None);
        assert_eq!(r1.unwrap().as_ref(), Some(&whole[1]));
        let bits = |w: &ValveResponse, m: usize| -> Vec<(usize, u64)> {
            w.dp_bar[..m]
                .iter()
                .enumerate()
                .map(|(k, v)| (k, v.to_bits()))
                .collect()
        };
        assert_eq!(seen0, bits(&whole[0], 334));
        assert_eq!(seen1, bits(&whole[1], n));
    }
    // A motor of a hundred times the displacement takes more flow than
    // the valve passes at any drop: its load pressure runs out of the
    // envelope mid-run (no restart pulls it back), the same error as
    // alone, and the model beside it runs on to its own end.
    let mut huge = models[0].clone();
    huge.actuator.dm_m3_per_rad *= 100.0;
    let free_run = ValveRun {
        t_s: &t,
        drive_v: &drive,
        rate_deg_s: &rate,
        initial_dp_bar: 0.0,
        dp_restart: None,
        spool_restart: SpoolRestart::Off,
    };
    let err = simulate_valve(&huge, &free_run).unwrap_err();
    let PlantError::Diverged { t_s, .. } = err else {
        panic!("{err}");
    };
    assert!(t_s > 0.0 && t_s < t[n - 1], "{t_s}");
    let other = simulate_valve(&models[3], &free_run).unwrap();
    for pair in [[&huge, &models[3]], [&models[3], &huge]] {
        let both = simulate_valve_pair_while(pair, &free_run, [&mut |_, _| true, &mut |_, _| true]);
        let (e, o) = if std::ptr::eq(pair[0], &huge) {
            (&both[0], &both[1])
        } else {
            (&both[1], &both[0])
        };
        assert_eq!(e.as_ref().unwrap_err(), &err);
        assert_eq!(o.as_ref().unwrap().as_ref(), Some(&other));
    }
}

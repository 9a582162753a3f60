//! Real hydraulic data (`tests/data/hydraulic-actuator`, Sjöberg et al.
//! 1995): valve opening → oil pressure, 1024 samples. The valve, actuator
//! and load chain of the plant, driven open loop by the valve opening, is
//! fitted on the first half and scored in free run on the second, against
//! a linear ARX model fitted the same way.
//!
//! And the EMPS benchmark (module `emps`): a real positioning axis with dry
//! friction, against the published parameters and forward-simulation
//! errors.

use fmscope_analysis::checking::fit::{FitOptions, Subsystem, least_squares};
use fmscope_plant::{FreeParam, Model, Procedure, RunOptions, Simulation};
use nalgebra::{DMatrix, DVector};

const DATA: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/data/hydraulic-actuator/actuator.csv"
);
/// The file stores no sample time; the chain's parameters absorb the time
/// scale, so a nominal 1 kHz is assumed.
const FS_HZ: f64 = 1000.0;
/// Valve opening → drive [V] and oil pressure → Δp [bar]: fixed scales; the
/// free flow gain, volumes and inertia absorb them. The opening is recorded
/// with the opposite sign to the pressure it builds (correlation −0.80).
const DRIVE_PER_UNIT_V: f64 = -5.0;
const BAR_PER_UNIT: f64 = 20.0;

fn load() -> (Vec<f64>, Vec<f64>) {
    let text = std::fs::read_to_string(DATA).unwrap_or_else(|e| {
        panic!("{DATA}: {e} (the data live in the repository: tests/data/hydraulic-actuator)")
    });
    let mut u = Vec::new();
    let mut p = Vec::new();
    for line in text.lines().skip(1) {
        let f: Vec<f64> = line.split(',').map(|x| x.trim().parse().unwrap()).collect();
        u.push(f[1]);
        p.push(f[2]);
    }
    (u, p)
}

/// The chain's Δp [bar] in free run for the whole record.
fn chain(model: &Model, u: &[f64]) -> fmscope_analysis::Result<Vec<f64>> {
    let drive: Vec<f64> = u.iter().map(|x| x * DRIVE_PER_UNIT_V).collect();
    let tr = Simulation::new(
        model,
        &Procedure::parse("step 0.001").unwrap(),
        RunOptions {
            duration_s: Some((u.len() - 1) as f64 / FS_HZ),
            open_loop_drive_profile_v: Some(drive),
            ..Default::default()
        },
    )?
    .run()?;
    Ok(tr.column("true_dp").unwrap().to_vec())
}

fn rmse(a: &[f64], b: &[f64]) -> f64 {
    (a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / a.len() as f64).sqrt()
}

/// ARX(na, nb) by least squares on `0..n_fit`, then simulated in free run.
fn arx_free_run(u: &[f64], y: &[f64], n_fit: usize, na: usize, nb: usize) -> Vec<f64> {
    let k0 = na.max(nb);
    let rows: Vec<usize> = (k0..n_fit).collect();
    let x = DMatrix::from_fn(rows.len(), na + nb, |r, c| {
        let k = rows[r];
        if c < na {
            -y[k - 1 - c]
        } else {
            u[k - 1 - (c - na)]
        }
    });
    let b = DVector::from_iterator(rows.len(), rows.iter().map(|&k| y[k]));
    let theta = x.svd(true, true).solve(&b, 1e-12).unwrap();
    let mut ys = y[..k0].to_vec();
    for k in k0..y.len() {
        let mut v = 0.0;
        for i in 0..na {
            v -= theta[i] * ys[k - 1 - i];
        }
        for j in 0..nb {
            v += theta[na + j] * u[k - 1 - j];
        }
        ys.push(v);
    }
    ys
}

#[test]
fn val_hydraulic_actuator_valve_to_pressure_against_arx() {
    let (u, p) = load();
    let n = u.len();
    let half = n / 2;
    let mut start = Model::default_with("pressure_rate", &["orifice_nonlinearity"]).unwrap();
    start.controller.rate_hz = FS_HZ;
    start.sensors.dp_noise_bar = 0.0;
    start.sensors.pos_noise_deg = 0.0;
    start.limiter.enabled = false;
    start.load.viscous_n_m_s_per_rad = 300.0;
    let free = vec![
        FreeParam {
            path: "valve.rated_flow_lpm".into(),
            min: 0.5,
            max: 400.0,
        },
        FreeParam {
            path: "actuator.bulk_modulus_pa".into(),
            min: 1e7,
            max: 1e10,
        },
        FreeParam {
            path: "load.inertia_kg_m2".into(),
            min: 0.01,
            max: 100.0,
        },
        FreeParam {
            path: "load.viscous_n_m_s_per_rad".into(),
            min: 0.0,
            max: 5000.0,
        },
        FreeParam {
            path: "valve.kc_m3_per_s_pa".into(),
            min: 0.0,
            max: 1e-9,
        },
    ];
    let target: Vec<f64> = p.iter().map(|x| x * BAR_PER_UNIT).collect();
    let residual = |m: &Model| -> fmscope_analysis::Result<Vec<f64>> {
        let y = chain(m, &u)?;
        Ok(y[..half]
            .iter()
            .zip(&target[..half])
            .map(|(a, b)| (a - b) / BAR_PER_UNIT)
            .collect())
    };
    let opts = FitOptions {
        max_iterations: 40,
        ..FitOptions::default()
    };
    let (fitted, params, c0, c1, iters, _, warnings) = least_squares(
        &start,
        &free,
        Subsystem::Valve,
        &residual,
        &opts,
        &mut |_| {},
    )
    .unwrap();
    let ours: Vec<f64> = chain(&fitted, &u)
        .unwrap()
        .iter()
        .map(|x| x / BAR_PER_UNIT)
        .collect();
    let arx = arx_free_run(&u, &p, half, 4, 4);
    let (r_ours, r_arx) = (
        rmse(&ours[half..], &p[half..]),
        rmse(&arx[half..], &p[half..]),
    );
    let r_zero = rmse(&vec![0.0; n - half], &p[half..]);
    eprintln!("hydraulic actuator: cost {c0:.3} -> {c1:.3} in {iters} iterations; {warnings:?}");
    for q in &params {
        eprintln!("  {:32} {:.4e} (from {:.4e})", q.path, q.value, q.start);
    }
    eprintln!(
        "test-half free-run RMSE: fmscope chain {r_ours:.3}, ARX(4,4) {r_arx:.3}, zero model {r_zero:.3}"
    );
    // The physical chain beats the linear model in free run on data it was
    // not fitted on (the RMSEs: docs/measurements.md; the data's README
    // gives ARX ≈ 1.0).
    assert!(c1 < 0.5 * c0, "{c1} vs {c0}");
    assert!(
        r_ours < r_arx && r_ours < 0.7 * r_zero,
        "{r_ours} vs ARX {r_arx}, zero {r_zero}"
    );
    // Five parameters are more than 512 samples of one pressure can tell
    // apart: the fit must say so rather than print five confident numbers.
    assert!(
        warnings.iter().any(|w| w.contains("correlated")),
        "{warnings:?}"
    );
}

/// The EMPS benchmark (`tests/data/emps`): a real electric positioning
/// axis with dry friction, read as the load subsystem of the plant through
/// the exact rotary analogy of [`fmscope_tests::emps`].
mod emps {
    use std::sync::OnceLock;

    use fmscope_analysis::checking::diagnose::{Diagnosis, Verdict, add_and_fit};
    use fmscope_analysis::checking::fit::{
        FitOptions, FitResult, RunData, Subsystem, fit_subsystem,
    };
    use fmscope_plant::{Effect, FreeParam, Model};
    use fmscope_tests::diagnose_all;
    use fmscope_tests::emps::{
        Asymmetric, Constants, DM_M3_PER_RAD, EmpsRun, Rigid, central_diff, idim_ls,
        inverse_model_error_pct, rel_err_pct, simulate_loop,
    };

    fn free(path: &str, min: f64, max: f64) -> FreeParam {
        FreeParam {
            path: path.into(),
            min,
            max,
        }
    }

    /// Inertia + viscous friction + offset, started far from the published
    /// values (M 50, Fv 100, offset 0) with bounds a decade or more wide.
    fn start_model() -> Model {
        let mut m = Model::default_with("displacement", &[]).unwrap();
        m.actuator.dm_m3_per_rad = DM_M3_PER_RAD;
        m.load.inertia_kg_m2 = 50.0;
        m.load.viscous_n_m_s_per_rad = 100.0;
        m.fit.free = vec![
            free("load.inertia_kg_m2", 1.0, 1000.0),
            free("load.viscous_n_m_s_per_rad", 0.0, 2000.0),
            free("load.offset_n_m", -100.0, 100.0),
        ];
        m.validate().unwrap();
        m
    }

    /// The rigid EMPS parameters of a load model: Fv = B + the friction
    /// effect's own viscous term (both act on the same velocity), Fc = its
    /// Coulomb level.
    fn rigid_of(m: &Model) -> Rigid {
        let (fc, bv) = match m.effect("load_friction") {
            Some(Effect::LoadFriction {
                coulomb_n_m,
                viscous_n_m_s_per_rad,
                ..
            }) => (*coulomb_n_m, *viscous_n_m_s_per_rad),
            _ => (0.0, 0.0),
        };
        Rigid {
            m_kg: m.load.inertia_kg_m2,
            fv_n_s_per_m: m.load.viscous_n_m_s_per_rad + bv,
            fc_n: fc,
            offset_n: m.load.offset_n_m,
        }
    }

    struct Runs {
        c: Constants,
        est: EmpsRun,
        pulses: EmpsRun,
        est_log: Vec<RunData>,
        pulses_log: Vec<RunData>,
    }

    fn runs() -> &'static Runs {
        static R: OnceLock<Runs> = OnceLock::new();
        R.get_or_init(|| {
            let c = Constants::read();
            let est = EmpsRun::read("DATA_EMPS.csv");
            let pulses = EmpsRun::read("DATA_EMPS_PULSES.csv");
            Runs {
                est_log: vec![est.to_run_data(&c)],
                pulses_log: vec![pulses.to_run_data(&c)],
                c,
                est,
                pulses,
            }
        })
    }

    struct Fits {
        base: (Model, FitResult),
        diagnosis: Diagnosis,
        diagnosis_s: f64,
        catalogue: (Model, FitResult),
    }

    /// Every fit, once for all the tests: the baseline on DATA_EMPS, its
    /// diagnosis scored on PULSES (the published cross-test: estimated on
    /// DATA_EMPS, cross-tested on PULSES), and load_friction added and
    /// refitted by `add_and_fit` in the catalogue's form: Coulomb and
    /// static levels free with the Stribeck drop at its default 2 deg/s
    /// (≡ 0.035 m/s) and the effect's own viscous term at its default 10
    /// (not freed; Fv is B + that term, both act on the same speed). The
    /// static level comes out close to the Coulomb one, so the fitted law
    /// is the published Coulomb + viscous one with a negligible Stribeck
    /// hump. (Also tried: the published form exactly, the effect's viscous
    /// moved into B and the drop made negligible, vs = 1e-3 deg/s, refitted
    /// from there: no closer, and the free breakaway level ran away; the
    /// figures: docs/measurements.md.)
    fn fits() -> &'static Fits {
        static F: OnceLock<Fits> = OnceLock::new();
        F.get_or_init(|| {
            let r = runs();
            let base = fit_subsystem(
                &start_model(),
                Subsystem::Load,
                &r.est_log,
                &FitOptions::default(),
                &mut |_| {},
            )
            .unwrap();
            let t0 = std::time::Instant::now();
            let diagnosis = diagnose_all(&base.0, &r.est_log, &r.pulses_log);
            let diagnosis_s = t0.elapsed().as_secs_f64();
            let catalogue =
                add_and_fit(&base.0, "load_friction", &r.est_log, &FitOptions::default()).unwrap();
            Fits {
                base,
                diagnosis,
                diagnosis_s,
                catalogue,
            }
        })
    }

    fn print_params(label: &str, r: &FitResult) {
        eprintln!(
            "{label}: cost {:.4e} -> {:.4e}, {} iterations, {:.1} s",
            r.cost_start, r.cost_end, r.iterations, r.seconds
        );
        for p in &r.params {
            eprintln!("  {:44} {:>10.4} ± {:.4}", p.path, p.value, p.std_error);
        }
        for w in &r.warnings {
            eprintln!("  warning: {w}");
        }
    }

    fn pct(ours: f64, published: f64) -> f64 {
        100.0 * (ours - published) / published.abs()
    }

    fn print_rigid(label: &str, p: &Rigid) {
        let q = Rigid::PUBLISHED;
        eprintln!(
            "{label}: M {:.4} ({:+.2} %), Fv {:.4} ({:+.2} %), Fc {:.4} ({:+.2} %), offset {:.4} ({:+.2} %)",
            p.m_kg,
            pct(p.m_kg, q.m_kg),
            p.fv_n_s_per_m,
            pct(p.fv_n_s_per_m, q.fv_n_s_per_m),
            p.fc_n,
            pct(p.fc_n, q.fc_n),
            p.offset_n,
            pct(p.offset_n, q.offset_n)
        );
    }

    fn print_diagnosis(label: &str, d: &Diagnosis) {
        eprintln!("{label}: {:?}: {}", d.verdict, d.reason);
        for r in &d.ranking {
            eprintln!(
                "  {:22} {:6} {:.4} -> {:.4} ({:+.1} %), significant {}, BIC {:.0} -> {:.0}, regime {}",
                r.effect,
                r.subsystem,
                r.error_before,
                r.error_after,
                r.reduction_pct,
                r.significant,
                r.evidence.bic_before,
                r.evidence.bic_after,
                r.evidence.regime
            );
            for p in &r.params {
                eprintln!("      {:44} {:.4}", p.path, p.value);
            }
        }
        for s in &d.skipped {
            eprintln!("  skipped {}: {}", s.effect, s.reason);
        }
    }

    /// The diagnosis on PULSES: load_friction cuts the held-out load error
    /// most (BIC better), structural_resonance hardly (BIC worse), the six
    /// valve effects skipped for want of `drive`. The figures and times:
    /// docs/measurements.md.
    #[test]
    fn val_emps_diagnosis_ranks_coulomb_friction_first() {
        let f = fits();
        print_params("EMPS baseline (inertia + viscous + offset)", &f.base.1);
        print_diagnosis(
            "EMPS diagnosis, fitted on DATA_EMPS, scored on PULSES",
            &f.diagnosis,
        );
        eprintln!("  diagnosis took {:.1} s", f.diagnosis_s);
        assert_eq!(
            f.diagnosis.verdict,
            Verdict::MissingEffect,
            "{}",
            f.diagnosis.reason
        );
        assert_eq!(f.diagnosis.ranking[0].effect, "load_friction");
        assert!(f.diagnosis.ranking[0].reduction_pct > 40.0);
        // Every valve candidate is skipped with the reason, none scored.
        assert_eq!(f.diagnosis.skipped.len(), 6, "{:?}", f.diagnosis.skipped);
        assert!(
            f.diagnosis
                .skipped
                .iter()
                .all(|s| s.reason.contains("drive"))
        );
    }

    /// The same data through the published estimator (IDIM-LS, zero-phase
    /// low-pass at 50 Hz) gives the published values (within 3 %, asserted;
    /// the figures: docs/measurements.md): the reading of the files, the
    /// force input (gtau·vir, pulses already in vir) and the sign of the
    /// offset are right.
    ///
    /// Our fit of the load subsystem (rate simulated from the measured
    /// force, restarted from the measured rate every 50 ms:
    /// `fit::SUBSYSTEM_RESTART_S`) with load_friction added brings M, Fv,
    /// Fc and the offset within 3 % of the published values (measured in
    /// the doc of `SUBSYSTEM_RESTART_S`). In a free run it did not: the
    /// axis's friction is asymmetric (README: Fv+ 166.7, Fv− 240.4), so the
    /// symmetric parameters depend on which speeds weigh, and a free-run
    /// rate error weighs the fast samples (IDIM-LS on the samples above
    /// 0.05 m/s gives Fv low, Fc high and the offset more negative; below it
    /// the other way; the figures: docs/measurements.md). Fv + the effect's
    /// own viscous term is compared with Fv, the Coulomb level with Fc.
    #[test]
    fn val_emps_friction_parameters_against_published_idim_ls() {
        let r = runs();
        let f = fits();
        print_params("EMPS with load_friction (add_and_fit)", &f.catalogue.1);
        let ours = rigid_of(&f.catalogue.0);
        let q = Rigid::PUBLISHED;
        print_rigid("EMPS output-error fit", &ours);
        let idim = idim_ls(&r.est, &r.c, 50.0, |_| true);
        print_rigid("EMPS IDIM-LS, ours", &idim);
        let fast = idim_ls(&r.est, &r.c, 50.0, |v| v.abs() > 0.05);
        let slow = idim_ls(&r.est, &r.c, 50.0, |v| v.abs() < 0.05);
        print_rigid("EMPS IDIM-LS, |q̇| > 0.05 m/s", &fast);
        print_rigid("EMPS IDIM-LS, |q̇| < 0.05 m/s", &slow);
        for (name, a, b) in [
            ("M", idim.m_kg, q.m_kg),
            ("Fv", idim.fv_n_s_per_m, q.fv_n_s_per_m),
            ("Fc", idim.fc_n, q.fc_n),
            ("offset", idim.offset_n, q.offset_n),
        ] {
            assert!(pct(a, b).abs() < 3.0, "IDIM-LS {name}: {a} vs {b}");
        }
        for (name, a, b) in [
            ("M", ours.m_kg, q.m_kg),
            ("Fv", ours.fv_n_s_per_m, q.fv_n_s_per_m),
            ("Fc", ours.fc_n, q.fc_n),
            ("offset", ours.offset_n, q.offset_n),
        ] {
            assert!(pct(a, b).abs() < 3.0, "ours {name}: {a} vs {b}");
        }
        // The speed split that explains a free run's bias: faster samples
        // pull Fv down, Fc up and the offset more negative.
        assert!(fast.fv_n_s_per_m < idim.fv_n_s_per_m && fast.fc_n > idim.fc_n);
        assert!(fast.offset_n < idim.offset_n && slow.offset_n > idim.offset_n);
    }

    /// Published forward-simulation errors (README), position, velocity,
    /// acceleration, force [%].
    const PUBLISHED_EMPS: [f64; 4] = [0.013752, 0.22911, 8.6036, 5.848];
    const PUBLISHED_PULSES: [f64; 4] = [0.0080248, 0.47888, 19.8152, 8.9409];

    /// Position, velocity, acceleration, force errors of the known loop [%].
    fn loop_errors(run: &EmpsRun, c: &Constants, p: &Rigid) -> [f64; 4] {
        let s = simulate_loop(run, c, p, 1);
        let ts = (run.t_s[run.t_s.len() - 1] - run.t_s[0]) / (run.t_s.len() - 1) as f64;
        let (vm, vs) = (central_diff(&run.q_m, ts), central_diff(&s.q_m, ts));
        let (am, a_s) = (central_diff(&vm, ts), central_diff(&vs, ts));
        [
            rel_err_pct(&run.q_m, &s.q_m),
            rel_err_pct(&vm, &vs),
            rel_err_pct(&am, &a_s),
            rel_err_pct(&run.force_n(c), &s.force_n),
        ]
    }

    /// The fitted rigid model in the benchmark's loop, driven by the
    /// measured reference (the force applied one sample late, as the
    /// README's loop has it); ours against the published errors:
    /// docs/measurements.md. Bound: 3× the published error for position
    /// and velocity, 2× for acceleration and force — the same rigid model
    /// in the same loop, our parameters a few % off theirs; the
    /// acceleration is a second central difference of the raw positions on
    /// both sides. Our position error is several times below the published
    /// one; why (their sensor model, their treatment of sign(q̇) or of the
    /// first sample) we cannot tell from the README, so only an upper bound
    /// is asserted.
    #[test]
    fn val_emps_forward_simulation_in_the_known_loop() {
        let r = runs();
        let ours = rigid_of(&fits().catalogue.0);
        let mut rows = Vec::new();
        for (run, published) in [(&r.est, PUBLISHED_EMPS), (&r.pulses, PUBLISHED_PULSES)] {
            let e = loop_errors(run, &r.c, &ours);
            let e_pub_params = loop_errors(run, &r.c, &Rigid::PUBLISHED);
            rows.push((run.name.clone(), e, e_pub_params, published));
        }
        eprintln!(
            "forward simulation, relative error [%]: ours (our parameters) | our loop with the published parameters | published"
        );
        for (name, e, ep, p) in &rows {
            for (k, what) in ["position", "velocity", "acceleration", "force"]
                .iter()
                .enumerate()
            {
                eprintln!(
                    "  {name:22} {what:12} {:>10.5} | {:>10.5} | {:>10.5}",
                    e[k], ep[k], p[k]
                );
            }
        }
        for (name, e, _, p) in &rows {
            for (k, factor) in [3.0, 3.0, 2.0, 2.0].iter().enumerate() {
                assert!(
                    e[k] <= factor * p[k],
                    "{name} [{k}]: {} vs published {}",
                    e[k],
                    p[k]
                );
            }
        }
    }

    /// What the diagnosis says about the error left on PULSES once
    /// Coulomb friction is in: the only catalogue candidate left that the
    /// logs can score is structural_resonance (the flexibility the authors
    /// blame for their larger acceleration error there). Scored two ways:
    /// fitted on DATA_EMPS and held out on PULSES, and within PULSES (first
    /// half fitted, second held out). No effect counts either way
    /// (structural_resonance cuts the held-out error hardly at all, BIC
    /// worse both times); the verdict is `undecided`, since EMPS logs
    /// nothing the compensator, the valve or the loop can be scored on. The rigid model with Coulomb friction leaves a
    /// small part of the PULSES rate's spread beyond the noise, and no
    /// effect of the catalogue explains it. With the load compared in free
    /// run instead, the within-PULSES split had found a mode cutting a large
    /// share (docs/measurements.md). Under 50 ms restarts it does not, so
    /// that mode was fitting slow drift, not a flexibility.
    #[test]
    fn val_emps_pulses_remaining_error() {
        let r = runs();
        let f = fits();
        let with = &f.catalogue.0;
        let t0 = std::time::Instant::now();
        let cross = diagnose_all(with, &r.est_log, &r.pulses_log);
        print_diagnosis(
            "PULSES, friction in, fitted on DATA_EMPS, scored on PULSES",
            &cross,
        );
        let n = r.pulses.t_s.len();
        let first = vec![
            r.pulses
                .slice(0..n / 2, "PULSES first half")
                .to_run_data(&r.c),
        ];
        let second = vec![
            r.pulses
                .slice(n / 2..n, "PULSES second half")
                .to_run_data(&r.c),
        ];
        let within = diagnose_all(with, &first, &second);
        print_diagnosis(
            "PULSES, friction in, first half fitted, second scored",
            &within,
        );
        eprintln!("  both diagnoses took {:.1} s", t0.elapsed().as_secs_f64());
        for d in [&cross, &within] {
            // The two load candidates left: the flexibility and the
            // friction's asymmetry.
            let mut names: Vec<&str> = d.ranking.iter().map(|r| r.effect).collect();
            names.sort();
            assert_eq!(names, ["friction_asymmetry", "structural_resonance"]);
            let res = d
                .ranking
                .iter()
                .find(|r| r.effect == "structural_resonance")
                .unwrap();
            assert!(res.reduction_pct < 10.0, "{res:?}");
        }
    }

    /// The friction's asymmetry: `friction_asymmetry` added to
    /// the catalogue friction model and refitted on DATA_EMPS
    /// (`add_and_fit`), then the inverse-model error on DATA_EMPS, computed
    /// the way the benchmark computes its IDIM-LS errors
    /// ([`inverse_model_error_pct`], 50 Hz zero-phase filter), against the
    /// published models' errors computed the same way (published: 4.08 %
    /// symmetric, 3.11 % asymmetric). Our output-error fit of the load
    /// subsystem is not the least-squares inverse model, so it cannot beat
    /// the published asymmetric model on the inverse model's own error;
    /// the asymmetry must lower our inverse-model error with the published
    /// sign of the viscous asymmetry.
    #[test]
    fn val_emps_asymmetric_friction_inverse_model_error() {
        let r = runs();
        let f = fits();
        let (with, fit) = add_and_fit(
            &f.catalogue.0,
            "friction_asymmetry",
            &r.est_log,
            &FitOptions::default(),
        )
        .unwrap();
        print_params("EMPS with load_friction + friction_asymmetry", &fit);
        let asym = |m: &Model| match m.effect("friction_asymmetry") {
            Some(Effect::FrictionAsymmetry {
                coulomb_diff_n_m,
                viscous_diff_n_m_s_per_rad,
            }) => (*coulomb_diff_n_m, *viscous_diff_n_m_s_per_rad),
            _ => (0.0, 0.0),
        };
        let ours_sym = Asymmetric {
            rigid: rigid_of(&f.catalogue.0),
            dfc_n: 0.0,
            dfv_n_s_per_m: 0.0,
        };
        let (dfc, dfv) = asym(&with);
        let ours_asym = Asymmetric {
            rigid: rigid_of(&with),
            dfc_n: dfc,
            dfv_n_s_per_m: dfv,
        };
        let pub_sym = Asymmetric {
            rigid: Rigid::PUBLISHED,
            dfc_n: 0.0,
            dfv_n_s_per_m: 0.0,
        };
        let e = |p: &Asymmetric| inverse_model_error_pct(&r.est, &r.c, 50.0, p);
        let (e_ps, e_pa, e_os, e_oa) = (
            e(&pub_sym),
            e(&Asymmetric::PUBLISHED),
            e(&ours_sym),
            e(&ours_asym),
        );
        eprintln!(
            "inverse-model error on DATA_EMPS [%]: published symmetric {e_ps:.3} (paper 4.083), published asymmetric {e_pa:.3} (paper 3.112); ours symmetric {e_os:.3}, ours with friction_asymmetry {e_oa:.3}; fitted ΔFv {dfv:.1} N·s/m (published {:.1}), ΔFc {dfc:.2} N",
            Asymmetric::PUBLISHED.dfv_n_s_per_m
        );
        // Under our reading of the benchmark's error (filter choice: the
        // paper's own numbers are printed beside), the published asymmetric
        // model beats the symmetric one, as in the paper.
        assert!(e_pa < e_ps, "{e_pa} vs {e_ps}");
        // The fitted asymmetry has the published sign (Fv− > Fv+, by 74
        // N·s/m published) and lowers our own inverse-model error.
        assert!(dfv < 0.0, "{dfv}");
        assert!(e_oa < e_os, "{e_oa} vs {e_os}");
    }
}

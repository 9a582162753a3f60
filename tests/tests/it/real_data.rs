//! Real hydraulic data (`../shared/data/hydraulic-actuator`, Sjöberg et al.
//! 1995): valve opening → oil pressure, 1024 samples. The valve, actuator
//! and load chain of the plant, driven open loop by the valve opening, is
//! fitted on the first half and scored in free run on the second, against
//! a linear ARX model fitted the same way.

use fmscope_analysis::fit::{FitOptions, Subsystem, least_squares};
use fmscope_plant::{FreeParam, Model, Procedure, RunOptions, Simulation};
use nalgebra::{DMatrix, DVector};

const DATA: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../shared/data/hydraulic-actuator/actuator.csv"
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
    let text = std::fs::read_to_string(DATA)
        .unwrap_or_else(|e| panic!("{DATA}: {e} (CI lays shared/ beside the clone)"));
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
    // Measured: chain 0.966, ARX(4,4) 1.048 (README of the data: ARX ≈ 1.0),
    // zero model 1.594. The physical chain beats the linear model in free
    // run on data it was not fitted on.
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

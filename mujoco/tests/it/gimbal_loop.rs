//! The gimbal in closed loop: three fmscope axes, the frames stepped by
//! MuJoCo, against each axis alone as the one-axis plant.

use fmscope_mujoco::gimbal::{Frame, Gimbal, GimbalDynamics};
use fmscope_mujoco::gimbal_loop::{
    AxisDemand, GimbalError, GimbalFile, axis_noise_seed, simulate, simulate_uncoupled,
    sized_axis_model, summarise,
};
use fmscope_plant::{Model, Procedure, SampledDemand};

/// The table-sized gimbal of `gimbal.rs`, balanced, no gravity; the inner
/// frame (the unit under test) symmetric about its roll axis x (Iy = Iz),
/// as a missile is, so its gyroscopic torque does not depend on its roll
/// angle.
fn gimbal() -> Gimbal {
    let f = |mass_kg, inertia_kg_m2| Frame {
        mass_kg,
        inertia_kg_m2,
        com_m: [0.0; 3],
    };
    Gimbal {
        outer: f(200.0, [60.0, 60.0, 80.0]),
        middle: f(100.0, [20.0, 25.0, 20.0]),
        inner: f(30.0, [1.5, 3.0, 3.0]),
        gravity_m_s2: 0.0,
    }
}

/// The default axis sized to each axis' zero-pose inertia, the limiter's
/// travel opened for continuous rotation.
fn models(g: &Gimbal) -> [Model; 3] {
    let j0 = GimbalDynamics::new(g).unwrap().zero_pose_inertia_kg_m2();
    std::array::from_fn(|i| {
        let mut m = sized_axis_model(&Model::default_axis(), j0[i]);
        m.limiter.pos_limit_deg = 1e4;
        m.run.axis = ["outer", "middle", "inner"][i].into();
        m
    })
}

/// Constant rate from t = 0 [deg/s] for `duration_s` (the limiter's
/// acceleration limit shapes the start).
fn spin(rate_deg_s: f64, duration_s: f64) -> AxisDemand {
    AxisDemand::sampled(
        &format!("spin {rate_deg_s} deg/s"),
        SampledDemand {
            t_s: vec![0.0, duration_s],
            pos_deg: vec![0.0, rate_deg_s * duration_s],
            vel_deg_s: Some(vec![rate_deg_s; 2]),
            acc_deg_s2: Some(vec![0.0; 2]),
        },
    )
}

/// Only the outer axis moves (a 2 Hz, 10° sine): every frame turns about
/// z, a principal axis of each, so nothing couples into the middle and
/// inner axes. Their tracking error is their noise floor (the sensors'
/// noise through the loop), the same with the MuJoCo frames as with the
/// one-axis plant: the runs differ by under 5 % of it (what is left: the
/// two integrators on the noise-driven motion, MuJoCo's semi-implicit step
/// against RK4). Their coupling torque is the product of their noise-floor
/// rates with the outer's: under 1 % of their own noise-driven actuator
/// torque. The outer axis tracks as the one-axis plant does, to 1e-4 deg
/// RMS (1e-5 of the amplitude; the integrators again). The figures:
/// docs/measurements.md.
#[test]
fn inv_gimbal_loop_one_axis_moving_leaves_the_others_at_their_noise_floor() {
    let g = gimbal();
    let m = models(&g);
    let d = 1.0;
    let demands = [
        AxisDemand::test(Procedure::parse("sine 2 10").unwrap()),
        AxisDemand::hold(d),
        AxisDemand::hold(d),
    ];
    let run = simulate(&g, &m, &demands, Some(d)).unwrap();
    let alone = simulate_uncoupled(&m, &demands, Some(d)).unwrap();
    let s = summarise(&run, &alone, 0);
    for (i, a) in s.iter().enumerate() {
        eprintln!(
            "axis {i}: peak torque {:.3e} N·m, coupling {:.3e} N·m ({:.2e} %), rms error coupled {:.3e} uncoupled {:.3e} deg, difference {:.3e} deg",
            a.peak_actuator_n_m,
            a.peak_coupling_n_m,
            a.coupling_pct(),
            a.rms_error_coupled_deg,
            a.rms_error_uncoupled_deg,
            a.rms_coupling_error_deg
        );
    }
    assert_eq!(run.traces[1].len(), 4001);
    assert!(s[0].rms_coupling_error_deg < 1e-4, "{:?}", s[0]);
    assert!(s[0].coupling_pct() < 1e-6, "{:?}", s[0]);
    for a in &s[1..] {
        assert!(a.rms_error_uncoupled_deg < 1e-3, "{a:?}");
        assert!(
            a.rms_coupling_error_deg < 0.05 * a.rms_error_uncoupled_deg,
            "{a:?}"
        );
        assert!(a.coupling_pct() < 1.0, "{a:?}");
    }
}

/// Three axes of one model file holding zero: each axis's encoder noise
/// (`pos − true_pos`) is its own. With one stream for all three (the
/// plant mixes only the seed and the test's label) the noise of any two
/// axes would correlate by 1; independent over 2001 samples its
/// correlation has a standard error of about 0.022, so |r| < 0.15 is
/// over six of them. The coupled run and its uncoupled twin still draw
/// the same noise, axis by axis (the same stream, its quantisation apart:
/// correlated above 0.9).
#[test]
fn inv_gimbal_loop_each_axis_draws_its_own_noise() {
    let g = gimbal();
    let m = models(&g);
    let d = 0.5;
    let demands = [
        AxisDemand::hold(d),
        AxisDemand::hold(d),
        AxisDemand::hold(d),
    ];
    let run = simulate(&g, &m, &demands, Some(d)).unwrap();
    let alone = simulate_uncoupled(&m, &demands, Some(d)).unwrap();
    let noise = |t: &fmscope_plant::Trace| -> Vec<f64> {
        let (pos, truth) = (t.column("pos").unwrap(), t.column("true_pos").unwrap());
        pos.iter().zip(truth).map(|(p, q)| p - q).collect()
    };
    let n: Vec<Vec<f64>> = run.traces.iter().map(noise).collect();
    let corr = |a: &[f64], b: &[f64]| {
        let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
        let (ma, mb) = (mean(a), mean(b));
        let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
        for (x, y) in a.iter().zip(b) {
            sab += (x - ma) * (y - mb);
            saa += (x - ma).powi(2);
            sbb += (y - mb).powi(2);
        }
        sab / (saa * sbb).sqrt()
    };
    assert_eq!(n[0].len(), 2001);
    for (i, j) in [(0, 1), (0, 2), (1, 2)] {
        let r = corr(&n[i], &n[j]);
        assert!(r.abs() < 0.15, "axes {i} and {j}: noise correlation {r}");
    }
    for i in 0..3 {
        let r = corr(&noise(&alone[i]), &n[i]);
        assert!(r > 0.9, "axis {i}: the twin's noise correlates by {r}");
    }
}

/// The outer axis spinning at Ω and the inner (Ix = 1.5 kg·m²) at ω while
/// the middle holds zero: the gimbal test's gyroscopic torque Ix·ω·Ω on the
/// middle axis, constant once both spin (Ω = 150°/s, ω = 300°/s: 20.6
/// N·m). The one-axis plant feels the same torque as a load offset; its
/// middle-axis error must match. Over the second half of the run (the
/// limiter's acceleration ramps are long over): the mean coupling torque
/// is Ix·ω·Ω within 1 %, the middle axis' mean error the offset twin's
/// within 2 % (the integrators and the noise), and it stands out of the
/// noise floor: its RMS error more than doubles (docs/measurements.md).
#[test]
fn val_gimbal_loop_gyroscopic_torque_moves_the_middle_axis_as_an_offset_would() {
    let g = gimbal();
    let m = models(&g);
    let d = 1.0;
    let (big_w, w) = (150.0, 300.0);
    let demands = [spin(big_w, d), AxisDemand::hold(d), spin(w, d)];
    let run = simulate(&g, &m, &demands, Some(d)).unwrap();
    let alone = simulate_uncoupled(&m, &demands, Some(d)).unwrap();
    let half = run.traces[1].len() / 2;
    let s = summarise(&run, &alone, half);
    let deg = std::f64::consts::PI / 180.0;
    let gyro = 1.5 * w * deg * big_w * deg;
    let mut off = m[1].clone();
    off.load.offset_n_m = gyro;
    // The middle axis's own noise, as the gimbal gives it.
    off.sensors.seed = axis_noise_seed(off.sensors.seed, "middle");
    let [_, hold, _] = &demands;
    let twin = fmscope_plant::Simulation::new(
        &off,
        &hold.test,
        fmscope_plant::RunOptions {
            duration_s: Some(d),
            replay: hold.replay.clone(),
            ..Default::default()
        },
    )
    .unwrap()
    .run()
    .unwrap();
    let mean = |v: &[f64]| v[half..].iter().sum::<f64>() / (v.len() - half) as f64;
    let e_gimbal = mean(run.traces[1].column("true_pos").unwrap());
    let e_offset = mean(twin.column("true_pos").unwrap());
    let c_mean = mean(&run.coupling_n_m[1]);
    eprintln!(
        "gyro {gyro:.3} N·m, mean coupling {c_mean:.3} N·m; middle mean error gimbal {e_gimbal:.4e} deg, offset twin {e_offset:.4e} deg; {:?}",
        s[1]
    );
    assert!((c_mean - gyro).abs() < 0.01 * gyro, "{c_mean} vs {gyro}");
    assert!(
        (e_gimbal - e_offset).abs() < 0.02 * e_offset.abs(),
        "{e_gimbal} vs {e_offset}"
    );
    assert!(
        s[1].rms_error_coupled_deg > 2.0 * s[1].rms_error_uncoupled_deg,
        "{:?}",
        s[1]
    );
}

/// The committed gimbal file as `fmscope mjcf --gimbal` writes it:
/// MuJoCo compiles it to the three nested hinges, each damped by its
/// axis's viscous friction and driven by a motor of gear 1 whose control
/// is limited to the axis's stall torque Dm·Ps, read back as the doubles
/// written.
#[test]
fn val_gimbal_file_mjcf_compiles_with_motors_limited_to_the_stall_torque() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/data");
    let text = std::fs::read_to_string(format!("{dir}/gimbal.toml")).unwrap();
    let spec = GimbalFile::from_toml(&text).unwrap();
    let models = spec
        .axis_models(std::path::Path::new(dir), |p| {
            std::fs::read_to_string(p).map_err(|e| e.to_string())
        })
        .unwrap();
    let xml = spec.mjcf(&models);
    let m = mujoco_rs::prelude::MjModel::from_xml_string(&xml).unwrap();
    let f = m.ffi();
    assert_eq!((f.nbody, f.njnt, f.nv, f.nu), (4, 3, 3, 3));
    for (i, am) in models.iter().enumerate() {
        let stall = am.actuator.dm_m3_per_rad * am.actuator.supply_pressure_bar * 1e5;
        assert!(stall > 0.0);
        assert_eq!(m.actuator_ctrlrange()[i], [-stall, stall], "axis {i}");
        assert_eq!(m.actuator_gear()[i][0], 1.0, "axis {i}");
        assert_eq!(
            m.actuator_trnid()[i][0],
            i as i32,
            "axis {i}: its own hinge"
        );
        assert_eq!(
            m.dof_damping()[i],
            am.load.viscous_n_m_s_per_rad,
            "axis {i}"
        );
    }
    // The closed loop's own document applies the torques and has no motors.
    let bare =
        mujoco_rs::prelude::MjModel::from_xml_string(&spec.gimbal().mjcf_with_damping([0.0; 3]))
            .unwrap();
    assert_eq!(bare.ffi().nu, 0);
}

/// A gimbal file that is not a rigid body, or an axis model with a load
/// effect the frames do not have, is refused with the field named.
#[test]
fn regress_gimbal_file_bad_input_is_named() {
    let ok = "[outer]\nmass_kg = 1\ninertia_kg_m2 = [1, 1, 1]\n[middle]\nmass_kg = 1\ninertia_kg_m2 = [1, 1, 1]\n[inner]\nmass_kg = 1\ninertia_kg_m2 = [1, 1, 1]\n";
    assert!(GimbalFile::from_toml(ok).is_ok());
    let e =
        GimbalFile::from_toml(&ok.replace("[1, 1, 1]\n[inner]", "[1, 1, 3]\n[inner]")).unwrap_err();
    assert!(
        matches!(&e, GimbalError::Axis { axis: "middle", reason } if reason.contains("triangle")),
        "{e}"
    );
    let e = GimbalFile::from_toml(&ok.replace(
        "mass_kg = 1\ninertia_kg_m2 = [1, 1, 1]\n[middle]",
        "mass_kg = -1\ninertia_kg_m2 = [1, 1, 1]\n[middle]",
    ))
    .unwrap_err();
    assert!(
        e.to_string().contains("outer") && e.to_string().contains("mass_kg"),
        "{e}"
    );
    let g = gimbal();
    let mut m = models(&g);
    m[2].add_effect("load_friction").unwrap();
    let d = [
        AxisDemand::hold(0.1),
        AxisDemand::hold(0.1),
        AxisDemand::hold(0.1),
    ];
    let e = simulate(&g, &m, &d, Some(0.1)).err().unwrap();
    assert!(
        e.to_string().contains("inner") && e.to_string().contains("load_friction"),
        "{e}"
    );
}

//! MuJoCo (the Rust binding, and the Python package as a second reader)
//! compiles the generated MJCF, with the model's numbers in it.

use fmscope_mujoco::engine::MujocoLoad;
use fmscope_mujoco::mjcf::{AxisMechanics, MjcfOptions};
use fmscope_plant::Model;

fn axis(effects: &[&str]) -> AxisMechanics {
    let m = Model::default_with("pressure_rate", effects).unwrap();
    AxisMechanics::from_model(&m, &MjcfOptions::default()).unwrap()
}

/// The rigid load: world + one body, one hinge, one motor; inertia,
/// damping (B + Bv = 30 + 10), frictionloss (Ts = 30), the stops (±180°)
/// and the time step read back from the compiled model as the very doubles
/// written (the text holds each number's shortest round-trip form).
#[test]
fn val_mujoco_mjcf_rigid_load_compiles_with_the_model_values() {
    let a = axis(&["load_friction"]);
    let l = MujocoLoad::new(a.clone()).unwrap();
    let m = l.model();
    let f = m.ffi();
    assert_eq!((f.nbody, f.njnt, f.nv, f.nu), (2, 1, 1, 1));
    assert_eq!(m.body_inertia()[1], [a.jm_kg_m2; 3]);
    assert_eq!(m.dof_damping()[0], a.damping_n_m_s_per_rad);
    assert_eq!(a.damping_n_m_s_per_rad, 40.0);
    assert_eq!(m.dof_frictionloss()[0], 30.0);
    assert!(m.jnt_limited()[0]);
    assert_eq!(
        m.jnt_range()[0],
        [-std::f64::consts::PI, std::f64::consts::PI]
    );
    assert_eq!(m.opt().timestep, a.timestep_s);
    assert_eq!(a.timestep_s, 125e-6);
    // The soft-constraint settings: time constant two steps, impedance 0.9999.
    assert_eq!(m.dof_solref()[0][0], 2.0 * a.timestep_s);
    assert_eq!(m.jnt_solref()[0][0], 2.0 * a.timestep_s);
}

/// The file `fmscope mjcf` writes limits the motor's control to the
/// actuator's stall torque Dm·Ps (a user driving it in MuJoCo's viewer
/// cannot ask more), while the model fmscope's loop steps leaves it
/// unlimited (the plant's Δp sets it, and may pass the supply in a
/// transient). Names from the model file are escaped: a table called
/// `lab "A" <2> & --b` still makes a file MuJoCo compiles, with no `--`
/// inside its opening comment, as XML requires.
#[test]
fn val_mujoco_mjcf_motor_limited_to_the_stall_torque_and_names_escaped() {
    let mut m = Model::default_with("pressure_rate", &[]).unwrap();
    m.run.table = r#"lab "A" <2> & --b"#.into();
    let a = AxisMechanics::from_model(&m, &MjcfOptions::default()).unwrap();
    let stall = m.actuator.dm_m3_per_rad * m.actuator.supply_pressure_bar * 1e5;
    assert_eq!(a.stall_torque_n_m, stall);
    let written = mujoco_rs::prelude::MjModel::from_xml_string(&a.mjcf()).unwrap();
    assert_eq!(written.ffi().nu, 1);
    assert_eq!(written.actuator_ctrlrange()[0], [-stall, stall]);
    assert!(written.actuator_ctrllimited()[0]);
    let comment_end = a.mjcf().find("-->").unwrap();
    assert!(!a.mjcf()[4..comment_end].contains("--"), "{}", a.mjcf());
    let stepped = MujocoLoad::new(a).unwrap();
    assert!(!stepped.model().actuator_ctrllimited()[0]);
}

/// The two-inertia load: two bodies, the twist hinge with k and c, the
/// table inertia Jt = 0.6 J, the actuator side Jm = 0.4 J; the relative
/// joint's stiffness is k = Jt·(2π·120 Hz)².
#[test]
fn val_mujoco_mjcf_two_inertia_load_compiles_with_the_spring() {
    let a = axis(&["structural_resonance"]);
    let r = a.resonance.unwrap();
    let l = MujocoLoad::new(a.clone()).unwrap();
    let m = l.model();
    let f = m.ffi();
    assert_eq!((f.nbody, f.njnt, f.nv, f.nu), (3, 2, 2, 1));
    assert_eq!(m.body_inertia()[1], [0.4; 3]);
    assert_eq!(m.body_inertia()[2], [r.jt; 3]);
    assert!((r.jt - 0.6).abs() < 1e-15);
    assert_eq!(m.jnt_stiffness()[1], r.k);
    assert!((r.k - 0.6 * (2.0 * std::f64::consts::PI * 120.0f64).powi(2)).abs() < 1e-6);
    assert_eq!(m.dof_damping()[1], r.c);
    assert_eq!(m.dof_damping()[0], 30.0);
    assert_eq!(m.dof_frictionloss()[0], 0.0);
    // The twist has no stops; the table's parent body is the actuator side.
    assert!(!m.jnt_limited()[1]);
    assert_eq!(m.body_parentid()[2], 1);
}

/// The Python `mujoco` package (the same 3.17.0 library, a second parser
/// front end) reads the file `fmscope mjcf` would write, with the same
/// counts and inertias.
#[test]
fn val_mujoco_python_reads_the_mjcf() {
    let a = axis(&["load_friction", "structural_resonance"]);
    let dir = std::env::temp_dir().join(format!("fmscope-mjcf-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("axis.xml");
    std::fs::write(&path, a.mjcf()).unwrap();
    let out = std::process::Command::new("python3")
        .args([
            "-c",
            "import sys, mujoco; m = mujoco.MjModel.from_xml_path(sys.argv[1]); \
             print(m.nbody, m.njnt, m.nu, repr(float(m.body_inertia[1][0])), repr(float(m.body_inertia[2][0])), \
             repr(float(m.jnt_stiffness[1])), repr(float(m.dof_frictionloss[0])))",
        ])
        .arg(&path)
        .output()
        .expect("python3 (scripts/setup installs mujoco==3.17.0)");
    std::fs::remove_dir_all(&dir).ok();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let v: Vec<&str> = text.split_whitespace().collect();
    assert_eq!(&v[..3], &["3", "2", "1"]);
    let r = a.resonance.unwrap();
    let num = |s: &str| s.parse::<f64>().unwrap();
    assert_eq!(num(v[3]), a.jm_kg_m2);
    assert_eq!(num(v[4]), r.jt);
    assert_eq!(num(v[5]), r.k);
    assert_eq!(num(v[6]), 30.0);
}

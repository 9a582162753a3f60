//! The three-axis gimbal's inverse dynamics in MuJoCo against the rigid
//! body's equations where they are short enough to write down.

use fmscope_mujoco::gimbal::{Frame, Gimbal, GimbalDynamics, SineMotion, coupling_peaks};

/// A table-sized gimbal, balanced: outer, middle and inner frame (the last
/// with the unit under test); principal inertias about x, y, z [kg·m²].
fn gimbal(gravity_m_s2: f64, inner_com_m: [f64; 3]) -> Gimbal {
    let f = |mass_kg, inertia_kg_m2, com_m| Frame {
        mass_kg,
        inertia_kg_m2,
        com_m,
    };
    Gimbal {
        outer: f(200.0, [60.0, 60.0, 80.0], [0.0; 3]),
        middle: f(100.0, [20.0, 25.0, 20.0], [0.0; 3]),
        inner: f(30.0, [1.5, 3.0, 3.2], inner_com_m),
        gravity_m_s2,
    }
}

/// Rounding only (MuJoCo's recursive Newton–Euler in f64).
const TIGHT: f64 = 1e-9;

/// With only the outer axis moving, every frame turns about z, a
/// principal axis of each: the outer actuator's torque is the sum of the
/// frames' z inertias times its acceleration, at any outer angle and rate,
/// and the middle and inner actuators carry nothing; no coupling.
#[test]
fn inv_gimbal_one_axis_moving_has_no_coupling() {
    let mut d = GimbalDynamics::new(&gimbal(0.0, [0.0; 3])).unwrap();
    let j = 80.0 + 20.0 + 3.2;
    assert!((d.zero_pose_inertia_kg_m2()[0] - j).abs() < TIGHT * j);
    let t = d.torques([0.7, 0.0, 0.0], [1.5, 0.0, 0.0], [4.0, 0.0, 0.0]);
    assert!(
        (t.actuator_n_m[0] - j * 4.0).abs() < TIGHT * j * 4.0,
        "{t:?}"
    );
    for c in t.coupling_n_m() {
        assert!(c.abs() < TIGHT * j * 4.0, "{t:?}");
    }
}

/// The gyroscopic torque: the outer axis turning at Ω and the inner at ω
/// (constant, zero angles) need a torque on the middle axis of
/// ωΩ·(Ix + Iy − Iz) of the inner frame (Euler's equations: ω×Iω plus the
/// inner rate's axis turning with the outer frame), nothing on the others;
/// the one-axis model, with no acceleration, says zero on all three.
#[test]
fn val_gimbal_gyroscopic_torque_on_the_middle_axis() {
    let mut d = GimbalDynamics::new(&gimbal(0.0, [0.0; 3])).unwrap();
    let (big_w, w) = (1.0, 2.0);
    let t = d.torques([0.0; 3], [big_w, 0.0, w], [0.0; 3]);
    let want = w * big_w * (1.5 + 3.0 - 3.2);
    assert!((t.actuator_n_m[1] - want).abs() < TIGHT * want, "{t:?}");
    assert!(t.actuator_n_m[0].abs() < TIGHT * want, "{t:?}");
    assert!(t.actuator_n_m[2].abs() < TIGHT * want, "{t:?}");
    assert!((t.coupling_n_m()[1] - want).abs() < TIGHT * want);
}

/// Unbalance: the inner frame's centre of mass r = 5 mm off its axis
/// (along y), at rest, under gravity: the inner actuator holds m·g·r, the
/// others nothing.
#[test]
fn val_gimbal_unbalance_torque_is_m_g_r() {
    let mut d = GimbalDynamics::new(&gimbal(9.81, [0.0, 0.005, 0.0])).unwrap();
    let t = d.torques([0.0; 3], [0.0; 3], [0.0; 3]);
    let want = 30.0 * 9.81 * 0.005;
    assert!((t.actuator_n_m[2] - want).abs() < TIGHT * want, "{t:?}");
    assert!(t.actuator_n_m[0].abs() < TIGHT * want && t.actuator_n_m[1].abs() < TIGHT * want);
}

/// Three sines at once (illustrative, not a named profile: 20°/2 Hz outer,
/// 15°/3 Hz middle, 30°/5 Hz inner) with a 5 mm unbalance: prints the
/// coupling as a share of each actuator's peak torque. On the middle axis
/// the gyroscopic term ωΩ·(Ix + Iy − Iz) of the inner frame peaks near
/// 16.4 · 4.4 · 1.3 ≈ 94 N·m against its own Jα ≈ 28 · 93 ≈ 2600 N·m, so
/// its coupling must show (> 1 %); on every axis it stays below the
/// actuator's own torque.
#[test]
fn val_gimbal_coupling_share_of_three_sines() {
    let motion = SineMotion {
        amplitude_deg: [20.0, 15.0, 30.0],
        freq_hz: [2.0, 3.0, 5.0],
    };
    let p = coupling_peaks(&gimbal(9.81, [0.0, 0.005, 0.0]), &motion, 1.0, 1e-3).unwrap();
    let pct = p.coupling_pct();
    eprintln!(
        "gimbal, three sines: peak actuator torque {:.1} / {:.1} / {:.1} N·m, coupling {:.2} / {:.2} / {:.2} % (outer / middle / inner)",
        p.actuator_n_m[0], p.actuator_n_m[1], p.actuator_n_m[2], pct[0], pct[1], pct[2]
    );
    assert!(pct[1] > 1.0, "{pct:?}");
    assert!(pct.iter().all(|c| *c < 100.0), "{pct:?}");
}

//! The HWIL profile's body rates turned into the gimbal's angles.

use fmscope_mujoco::hwil::{BodyRates, HwilError};

/// Constant body rates (p, q, r) = (20, 30, −15) °/s from rest: the
/// attitude after t is exactly R = exp(t·[ω]×) (Rodrigues), and the gimbal's
/// angles must be its z-y-x Euler angles. RK4 at 1 ms on these smooth
/// equations errs by ~h⁴ ≈ 1e-12 rad: 1e-8° leaves room for rounding.
#[test]
fn val_hwil_angles_are_the_euler_angles_of_the_body_rotation() {
    let rates = [20.0, 30.0, -15.0];
    let csv = format!(
        "t_s,p_deg_s,q_deg_s,r_deg_s\n0,{0},{1},{2}\n1.5,{0},{1},{2}\n",
        rates[0], rates[1], rates[2]
    );
    let d = BodyRates::from_csv(&csv, "const.csv")
        .unwrap()
        .gimbal_demands(1e-3, "const.csv")
        .unwrap();
    let deg = std::f64::consts::PI / 180.0;
    let w: Vec<f64> = rates.iter().map(|r| r * deg * 1.5).collect();
    let th = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
    let k: Vec<f64> = w.iter().map(|x| x / th).collect();
    let (s, c) = th.sin_cos();
    let kx = [[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]];
    let r = |i: usize, j: usize| {
        let kk: f64 = (0..3).map(|m| kx[i][m] * kx[m][j]).sum();
        f64::from(u8::from(i == j)) + s * kx[i][j] + (1.0 - c) * kk
    };
    let want = [
        r(1, 0).atan2(r(0, 0)), // ψ, outer
        (-r(2, 0)).asin(),      // θ, middle
        r(2, 1).atan2(r(2, 2)), // φ, inner
    ];
    for (axis, want) in d.iter().zip(want) {
        let s = axis.replay.as_ref().unwrap();
        assert_eq!(s.t_s.len(), 1501);
        let got = s.pos_deg[1500];
        assert!((got - want / deg).abs() < 1e-8, "{got} vs {}", want / deg);
    }
}

/// The committed profile (mujoco/data/hwil) parses into 4 s at 1 kHz and
/// stays clear of gimbal lock; its peaks are the documented phases' (p
/// 180°/s in the midcourse roll, q and r 120°/s in the weave).
#[test]
fn regress_hwil_committed_profile_reads() {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/data/hwil/boost_turn_terminal.csv"
    );
    let text = std::fs::read_to_string(path).unwrap();
    let b = BodyRates::from_csv(&text, path).unwrap();
    assert_eq!(b.t_s.len(), 801);
    let peak = |v: &[f64]| v.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    assert!((peak(&b.p_deg_s) - 180.0).abs() < 0.5);
    assert!((peak(&b.q_deg_s) - 120.0).abs() < 0.5);
    let d = b.gimbal_demands(1e-3, path).unwrap();
    assert_eq!(d[0].replay.as_ref().unwrap().t_s.len(), 4001);
}

/// Bad profiles are refused with the file and the reason.
#[test]
fn regress_hwil_bad_profiles_are_named() {
    let err = |csv: &str| match BodyRates::from_csv(csv, "p.csv")
        .and_then(|b| b.gimbal_demands(1e-3, "p.csv"))
    {
        Err(HwilError::Profile { file, reason }) => {
            assert_eq!(file, "p.csv");
            reason
        }
        Ok(_) => panic!("accepted {csv}"),
    };
    assert!(err("t_s,p_deg_s,q_deg_s\n0,1,2\n").contains("r_deg_s"));
    assert!(err("t_s,p_deg_s,q_deg_s,r_deg_s\n0,1,x,2\n1,1,1,1\n").contains("line 2"));
    assert!(err("t_s,p_deg_s,q_deg_s,r_deg_s\n0,1,1,1\n0,1,1,1\n").contains("increasing"));
    // 100 °/s of pitch for 1 s: 100° of pitch, beyond the 80° guard.
    assert!(err("t_s,p_deg_s,q_deg_s,r_deg_s\n0,0,100,0\n1,0,100,0\n").contains("lock"));
}

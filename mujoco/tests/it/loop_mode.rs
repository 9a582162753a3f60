//! MuJoCo inside the closed loop: the plant's controller, valve, actuator
//! pressure and sensors, the load stepped by MuJoCo once per physics step
//! (`Simulation::with_load_mechanics`).

use fmscope_mujoco::engine::simulate;
use fmscope_plant::{LoadMechanics, LoadState, Model, Procedure, RunOptions, Simulation, Trace};

fn opts(duration_s: f64) -> RunOptions {
    RunOptions {
        duration_s: Some(duration_s),
        ..Default::default()
    }
}

fn plant(m: &Model, test: &str, d: f64) -> Trace {
    Simulation::new(m, &Procedure::parse(test).unwrap(), opts(d))
        .unwrap()
        .run()
        .unwrap()
}

fn mujoco(m: &Model, test: &str, d: f64) -> Trace {
    simulate(m, &Procedure::parse(test).unwrap(), opts(d)).unwrap()
}

fn max_diff(a: &Trace, b: &Trace, sig: &str) -> f64 {
    a.column(sig)
        .unwrap()
        .iter()
        .zip(b.column(sig).unwrap())
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// A rigid load integrated exactly as the plant does (RK4 of
/// J·ω̇ = T − B·ω), but through the seam: what remains is the coupling's
/// own error (explicit, pressure first with the rate extrapolated, then
/// the load under the step's mean torque).
struct Rk4Rigid {
    j: f64,
    b: f64,
    s: (f64, f64),
}

impl LoadMechanics for Rk4Rigid {
    fn reset(&mut self, s: LoadState) -> Result<(), String> {
        self.s = (s.actuator_angle_rad, s.actuator_rate_rad_s);
        Ok(())
    }
    fn step(&mut self, torque: f64, h: f64) -> Result<LoadState, String> {
        let f = |w: f64| (torque - self.b * w) / self.j;
        let (th, w) = self.s;
        let (k1, l1) = (w, f(w));
        let (k2, l2) = (w + 0.5 * h * l1, f(w + 0.5 * h * l1));
        let (k3, l3) = (w + 0.5 * h * l2, f(w + 0.5 * h * l2));
        let (k4, l4) = (w + h * l3, f(w + h * l3));
        self.s = (
            th + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4),
            w + h / 6.0 * (l1 + 2.0 * l2 + 2.0 * l3 + l4),
        );
        Ok(LoadState {
            actuator_angle_rad: self.s.0,
            actuator_rate_rad_s: self.s.1,
            table_angle_rad: self.s.0,
            table_rate_rad_s: self.s.1,
        })
    }
}

/// The coupling alone: the default axis (rigid, linear valve... with the
/// orifice law) through the seam with an RK4 rigid load follows the
/// plant's own run of a 10° step and a 5 Hz 1° sine to 1e-3° and 0.2 bar
/// (the sensors' noise: 1e-5° and 0.2 bar 1σ; what it reaches: see the
/// printout).
#[test]
fn inv_the_seam_with_the_plants_own_load_reproduces_the_plant() {
    let m = Model::default_with("pressure_rate", &["orifice_nonlinearity"]).unwrap();
    for (test, d) in [("step 10", 0.5), ("sine 5 1", 1.0)] {
        let own = plant(&m, test, d);
        let seam = Simulation::new(&m, &Procedure::parse(test).unwrap(), opts(d))
            .unwrap()
            .with_load_mechanics(Box::new(Rk4Rigid {
                j: m.load.inertia_kg_m2,
                b: m.load.viscous_n_m_s_per_rad,
                s: (0.0, 0.0),
            }))
            .unwrap()
            .run()
            .unwrap();
        let (dpos, ddp) = (
            max_diff(&own, &seam, "true_pos"),
            max_diff(&own, &seam, "true_dp"),
        );
        eprintln!("seam with RK4 load, {test}: max |Δpos| {dpos:.3e} deg, max |Δdp| {ddp:.3e} bar");
        assert!(dpos < 1e-3 && ddp < 0.2, "{test}: {dpos} deg, {ddp} bar");
    }
}

/// The closed loop with MuJoCo's load against the plant's own, on the
/// load effects the suite hides: a 10° step and a 2 Hz 5° sine track alike
/// to 0.5 % of the amplitude (MuJoCo's first-order step and the soft dry
/// friction; docs/measurements.md), and the 10° step's final value within
/// 0.01°.
#[test]
fn val_mujoco_closed_loop_tracks_as_the_plant() {
    for effects in [
        &["orifice_nonlinearity"][..],
        &["orifice_nonlinearity", "load_friction"],
        &[
            "orifice_nonlinearity",
            "load_friction",
            "friction_asymmetry",
        ],
    ] {
        let m = Model::default_with("pressure_rate", effects).unwrap();
        for (test, d, amp) in [("step 10", 0.5, 10.0), ("sine 2 5", 1.0, 5.0)] {
            let (a, b) = (plant(&m, test, d), mujoco(&m, test, d));
            let dpos = max_diff(&a, &b, "true_pos");
            let ddp = max_diff(&a, &b, "true_dp");
            let last = |t: &Trace| *t.column("true_pos").unwrap().last().unwrap();
            eprintln!(
                "closed loop {effects:?} {test}: max |Δpos| {dpos:.3e} deg ({:.2e} of the amplitude), max |Δdp| {ddp:.2} bar, final {:.5} vs {:.5} deg",
                dpos / amp,
                last(&a),
                last(&b)
            );
            assert!(dpos < 5e-3 * amp, "{effects:?} {test}: {dpos}");
            if test.starts_with("step") {
                assert!((last(&a) - last(&b)).abs() < 1e-2);
            }
        }
    }
}

/// The default two-inertia load (120 Hz, ζ = 0.05) in the `pressure_rate`
/// loop does not settle after a 10° step: it keeps ringing at the
/// free-free mode, in the plant and with MuJoCo alike. Sample by sample the
/// two drift apart in phase (MuJoCo's mode rings slightly slow), so what is
/// compared is the ringing: peak-to-peak over the last 0.1 s within 5 %
/// (a limit cycle's amplitude also moves with the sensor noise's draw;
/// docs/measurements.md) and its mean within 0.005°; and halving MuJoCo's
/// and the plant's step twice brings MuJoCo's early response onto the
/// plant's (first order).
#[test]
fn val_mujoco_closed_loop_rings_as_the_plant_with_the_resonance() {
    let tail = |t: &Trace| {
        let p = t.column("true_pos").unwrap();
        let s = &p[p.len() - 400..];
        let (hi, lo) = (
            s.iter().copied().fold(f64::MIN, f64::max),
            s.iter().copied().fold(f64::MAX, f64::min),
        );
        (hi - lo, s.iter().sum::<f64>() / s.len() as f64)
    };
    let mut early = Vec::new();
    for h in [125e-6, 31.25e-6] {
        let mut m = Model::default_with(
            "pressure_rate",
            &["orifice_nonlinearity", "structural_resonance"],
        )
        .unwrap();
        m.simulation.max_step_s = h;
        let (a, b) = (plant(&m, "step 10", 0.5), mujoco(&m, "step 10", 0.5));
        let ((ppa, ma), (ppb, mb)) = (tail(&a), tail(&b));
        // 20–60 ms after the step (at 0.1 s): the first swings.
        let (pa, pb) = (a.column("true_pos").unwrap(), b.column("true_pos").unwrap());
        let e = (480..640)
            .map(|k| (pa[k] - pb[k]).abs())
            .fold(0.0, f64::max);
        eprintln!(
            "closed loop with resonance, step {:.2} µs: ringing p-p {ppa:.4} vs {ppb:.4} deg, mean {ma:.5} vs {mb:.5} deg; first swings max |Δpos| {e:.4} deg",
            h * 1e6
        );
        assert!(
            ppa > 0.1 && (ppb / ppa - 1.0).abs() < 5e-2,
            "{ppa} vs {ppb}"
        );
        assert!((ma - mb).abs() < 5e-3, "{ma} vs {mb}");
        early.push(e);
    }
    assert!(early[1] < early[0] / 2.0, "{early:?}");
}

/// MuJoCo is deterministic: the same model, test and seed give the same
/// run bit for bit, and the metadata names the mechanics.
#[test]
fn inv_mujoco_loop_is_deterministic() {
    let m =
        Model::default_with("pressure_rate", &["load_friction", "structural_resonance"]).unwrap();
    let (a, b) = (mujoco(&m, "sine 1 2", 0.5), mujoco(&m, "sine 1 2", 0.5));
    for (x, y) in a.columns().iter().zip(b.columns()) {
        assert!(x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits()));
    }
    assert!(
        a.metadata()
            .iter()
            .any(|(k, v)| k == "load_mechanics" && v.starts_with("MuJoCo 3.17.0"))
    );
}

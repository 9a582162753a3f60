//! The EMPS benchmark (Janot, Gautier & Brunot, "Data Set and Reference
//! Models of EMPS", Workshop on Nonlinear System Identification Benchmarks,
//! 2019; data in `tests/data/emps`, see its README) as logs the fit
//! understands, and the benchmark's known loop.
//!
//! # The analogy: a prismatic axis as a rotary one
//!
//! The EMPS is a linear axis, `M·q̈ = F − Fv·q̇ − Fc·sign(q̇) − offset`
//! with `F = gtau·u`. The load subsystem of the plant is rotary,
//! `J·ω̇ = Dm·PL − B·ω − T_f(ω) − T0`. The two are the same equation when
//! metres are read as radians and newtons as newton-metres, exactly:
//!
//! | EMPS | log signal / model parameter | conversion |
//! |---|---|---|
//! | position q [m] | `pos` [deg] | `pos = q·180/π` (q read as radians) |
//! | force F = gtau·u [N] | `dp` [bar] | `dp = F`, with `actuator.dm_m3_per_rad` = [`DM_M3_PER_RAD`] = 1e-5, so `Dm·Δp` = 1e-5 m³/rad · Δp·1e5 Pa = Δp N·m |
//! | M [kg] | `load.inertia_kg_m2` | equal |
//! | Fv [N·s/m] | `load.viscous_n_m_s_per_rad` (+ `effects.load_friction.viscous_n_m_s_per_rad`) | equal (the sum) |
//! | Fc [N] | `effects.load_friction.coulomb_n_m` | equal |
//! | offset [N] | `load.offset_n_m` | equal, same sign (both oppose positive motion) |
//!
//! The force input is `gtau·vir` on both runs: on PULSES the logged
//! controller voltage `vir_V` already holds the pulses (`vir − law` is
//! 5.06 V on average where `pulses_N` = 5 and 0.01 V elsewhere, the law
//! `kv·(kp·(qg − q) − dqf)` recomputed from the logged positions), so
//! adding `pulses_N` again would count them twice. The logs carry no
//! `drive` (the EMPS has no servo valve): the valve subsystem's candidates
//! are skipped by the diagnosis, which is what it should do.
//!
//! The logged force is aligned with the position sample of the same index
//! (`dp[k] = gtau·vir[k]`), as the published inverse model (IDIM-LS) aligns
//! them; the load subsystem interpolates it linearly between samples.
//!
//! # The known loop
//!
//! [`simulate_loop`]: the benchmark's 1 kHz controller (README "The loop")
//! around the rigid plant, driven by the measured reference `qg`.

use fmscope_analysis::checking::fit::RunData;
use fmscope_plant::StickSlip;

/// The data folder.
pub const DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/data/emps");

/// Dm of the analogy [m³/rad]: Dm·(Δp [bar]·1e5 Pa/bar) = Δp N·m, so the
/// load torque in N·m equals the force in N.
pub const DM_M3_PER_RAD: f64 = 1e-5;

/// Saturation of the controller voltage [V].
pub const U_LIMIT_V: f64 = 10.0;

/// The loop's constants (`constants.json`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Constants {
    /// Force per controller volt [N/V].
    pub gtau_n_per_v: f64,
    /// Position gain [1/s].
    pub kp_per_s: f64,
    /// Velocity gain [V/(m/s)].
    pub kv_v_s_per_m: f64,
}

impl Constants {
    /// Read `constants.json`.
    pub fn read() -> Self {
        let path = format!("{DIR}/constants.json");
        let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
        let v: serde_json::Value = serde_json::from_str(&text).expect("constants.json is JSON");
        let get = |k: &str| v[k].as_f64().unwrap_or_else(|| panic!("{path}: no `{k}`"));
        Self {
            gtau_n_per_v: get("gtau"),
            kp_per_s: get("kp"),
            kv_v_s_per_m: get("kv"),
        }
    }
}

/// One EMPS run, in the benchmark's units.
#[derive(Debug, Clone, PartialEq)]
pub struct EmpsRun {
    /// The file name.
    pub name: String,
    /// Sample times [s].
    pub t_s: Vec<f64>,
    /// Measured position [m].
    pub q_m: Vec<f64>,
    /// Reference position [m].
    pub qg_m: Vec<f64>,
    /// Controller output [V], the pulses included on PULSES.
    pub vir_v: Vec<f64>,
    /// Pulses added to the saturated controller voltage [V] (0 without).
    pub pulses_v: Vec<f64>,
}

impl EmpsRun {
    /// Read `DATA_EMPS.csv` or `DATA_EMPS_PULSES.csv` from [`DIR`].
    pub fn read(file: &str) -> Self {
        let path = format!("{DIR}/{file}");
        let text = std::fs::read_to_string(&path).unwrap_or_else(|e| {
            panic!("{path}: {e} (the data live in the repository: tests/data/emps)")
        });
        let mut lines = text.lines();
        let header: Vec<&str> = lines.next().expect("a header").split(',').collect();
        let col = |name: &str| header.iter().position(|h| h.trim() == name);
        let (it, iq, ig, iv) = (
            col("t_s").expect("t_s"),
            col("qm_m").expect("qm_m"),
            col("qg_m").expect("qg_m"),
            col("vir_V").expect("vir_V"),
        );
        let ip = col("pulses_N");
        let mut r = Self {
            name: file.into(),
            t_s: Vec::new(),
            q_m: Vec::new(),
            qg_m: Vec::new(),
            vir_v: Vec::new(),
            pulses_v: Vec::new(),
        };
        for (i, line) in lines.enumerate() {
            let f: Vec<f64> = line
                .split(',')
                .map(|x| {
                    x.trim()
                        .parse()
                        .unwrap_or_else(|e| panic!("{path}:{}: `{x}`: {e}", i + 2))
                })
                .collect();
            r.t_s.push(f[it]);
            r.q_m.push(f[iq]);
            r.qg_m.push(f[ig]);
            r.vir_v.push(f[iv]);
            r.pulses_v.push(ip.map_or(0.0, |p| f[p]));
        }
        r
    }

    /// Samples `range` of the run, named `name`.
    pub fn slice(&self, range: std::ops::Range<usize>, name: &str) -> Self {
        Self {
            name: name.into(),
            t_s: self.t_s[range.clone()].to_vec(),
            q_m: self.q_m[range.clone()].to_vec(),
            qg_m: self.qg_m[range.clone()].to_vec(),
            vir_v: self.vir_v[range.clone()].to_vec(),
            pulses_v: self.pulses_v[range].to_vec(),
        }
    }

    /// The measured force gtau·vir [N].
    pub fn force_n(&self, c: &Constants) -> Vec<f64> {
        self.vir_v.iter().map(|u| c.gtau_n_per_v * u).collect()
    }

    /// The run as a log of the load subsystem (module doc: `pos` [deg] =
    /// q [m]·180/π, `dp` [bar] = force [N]). No `drive`: there is no valve.
    pub fn to_run_data(&self, c: &Constants) -> RunData {
        let mut signals = std::collections::BTreeMap::new();
        signals.insert(
            "pos".to_string(),
            self.q_m.iter().map(|q| q.to_degrees()).collect(),
        );
        signals.insert("dp".to_string(), self.force_n(c));
        RunData {
            name: self.name.clone(),
            test: String::new(),
            t: self.t_s.clone(),
            signals,
        }
    }
}

/// The rigid EMPS model: `M·q̈ = F − Fv·q̇ − Fc·sign(q̇) − offset`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rigid {
    /// Mass M [kg].
    pub m_kg: f64,
    /// Viscous friction Fv [N·s/m].
    pub fv_n_s_per_m: f64,
    /// Coulomb friction Fc [N].
    pub fc_n: f64,
    /// Constant force offset [N].
    pub offset_n: f64,
}

impl Rigid {
    /// The published IDIM-LS estimates (data README).
    pub const PUBLISHED: Self = Self {
        m_kg: 95.1089,
        fv_n_s_per_m: 203.5034,
        fc_n: 20.3935,
        offset_n: -3.1648,
    };
}

/// Output of the known loop at the samples.
#[derive(Debug, Clone, PartialEq)]
pub struct LoopRun {
    /// Position [m].
    pub q_m: Vec<f64>,
    /// Force gtau·u [N], u the controller voltage (saturated, pulses added).
    pub force_n: Vec<f64>,
}

/// RK4 sub-steps per 1 ms controller period: 0.1 ms steps against a
/// mechanical time constant M/Fv ≈ 0.47 s and a loop bandwidth of
/// kp = 160 rad/s (kv·gtau/M ≈ 90 /s for the velocity loop): far below
/// RK4's error at that rate; Coulomb events are located to a sub-step.
pub const LOOP_SUBSTEPS: usize = 10;

/// The benchmark's closed loop (README "The loop") around [`Rigid`], driven
/// by the measured reference `qg` and pulses of `run`:
///
/// - controller at each sample k: qf(k) = (q(k) + q(k−1))/2,
///   dqf(k) = (qf(k) − qf(k−1))/Ts, u(k) = sat±10 V(kv·(kp·(qg(k) − q(k)) −
///   dqf(k))) + pulses(k);
/// - the force gtau·u(k − `delay`) is held over [t_k, t_k+1) (zero-order
///   hold; `delay` = 1 is the README's "applied one sample later"); before
///   the first sample the logged voltage is held;
/// - plant: RK4 in [`LOOP_SUBSTEPS`] sub-steps per period, started at the
///   measured q(0) and its first difference; `sign(q̇)` by Karnopp's
///   stick-slip ([`StickSlip`]) with the breakaway level equal to Fc (no
///   Stribeck): a body whose velocity reaches zero stops and stays until
///   |F − offset| > Fc. A plain `sign` with a fixed step chatters around
///   zero velocity instead; Karnopp's is the standard well-posed reading of
///   the same model.
///
/// WARNING: rigid body (the authors' own model); the sensor is ideal (no
/// quantisation).
pub fn simulate_loop(run: &EmpsRun, c: &Constants, p: &Rigid, delay: usize) -> LoopRun {
    assert!(p.fv_n_s_per_m > 0.0 && p.m_kg > 0.0, "{p:?}");
    let n = run.t_s.len();
    let ts = (run.t_s[n - 1] - run.t_s[0]) / (n - 1) as f64;
    let h = ts / LOOP_SUBSTEPS as f64;
    let (mut q, mut v) = (run.q_m[0], (run.q_m[1] - run.q_m[0]) / ts);
    let mut slip = if v == 0.0 {
        StickSlip::at_rest()
    } else {
        StickSlip {
            stuck: false,
            dir: v.signum(),
        }
    };
    let mut out = LoopRun {
        q_m: Vec::with_capacity(n),
        force_n: Vec::with_capacity(n),
    };
    let (mut q_prev, mut qf_prev) = (q, q);
    let mut u_hist: Vec<f64> = Vec::with_capacity(n);
    for k in 0..n {
        out.q_m.push(q);
        let qf = 0.5 * (q + q_prev);
        let dqf = (qf - qf_prev) / ts;
        let law = c.kv_v_s_per_m * (c.kp_per_s * (run.qg_m[k] - q) - dqf);
        let u = law.clamp(-U_LIMIT_V, U_LIMIT_V) + run.pulses_v[k];
        (q_prev, qf_prev) = (q, qf);
        u_hist.push(u);
        out.force_n.push(c.gtau_n_per_v * u);
        if k + 1 == n {
            break;
        }
        let applied_u = if k >= delay {
            u_hist[k - delay]
        } else {
            run.vir_v[0]
        };
        let f = c.gtau_n_per_v * applied_u;
        let applied = f - p.offset_n;
        for _ in 0..LOOP_SUBSTEPS {
            slip.begin_step(v, applied, p.fc_n);
            if slip.stuck {
                v = 0.0;
                continue;
            }
            let dir = slip.dir;
            let acc = |v: f64| (applied - p.fv_n_s_per_m * v - p.fc_n * dir) / p.m_kg;
            let (k1q, k1v) = (v, acc(v));
            let v2 = v + 0.5 * h * k1v;
            let (k2q, k2v) = (v2, acc(v2));
            let v3 = v + 0.5 * h * k2v;
            let (k3q, k3v) = (v3, acc(v3));
            let v4 = v + h * k3v;
            let (k4q, k4v) = (v4, acc(v4));
            let mut vn = v + h / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
            let mut qn = q + h / 6.0 * (k1q + 2.0 * k2q + 2.0 * k3q + k4q);
            if v * dir > 0.0 && vn * dir <= 0.0 {
                // The velocity reaches zero inside the sub-step. Between
                // events the dynamics are linear, v(t) = v∞ + (v − v∞)·e^(−t/T)
                // with T = M/Fv and v∞ = (F − offset − Fc·dir)/Fv: the
                // crossing time and the position there are exact.
                let big_t = p.m_kg / p.fv_n_s_per_m;
                let v_inf = (applied - p.fc_n * dir) / p.fv_n_s_per_m;
                let decay = (-v_inf / (v - v_inf)).clamp(0.0, 1.0);
                let tau = (-big_t * decay.ln()).min(h);
                qn = q + v_inf * tau + (v - v_inf) * big_t * (1.0 - decay);
                vn = 0.0;
            }
            slip.end_step(&mut vn, applied, p.fc_n);
            (q, v) = (qn, vn);
        }
    }
    out
}

/// Central-difference derivative of `x` sampled every `ts` (one-sided at
/// the ends).
pub fn central_diff(x: &[f64], ts: f64) -> Vec<f64> {
    let n = x.len();
    (0..n)
        .map(|k| match k {
            0 => (x[1] - x[0]) / ts,
            k if k + 1 == n => (x[k] - x[k - 1]) / ts,
            k => (x[k + 1] - x[k - 1]) / (2.0 * ts),
        })
        .collect()
}

/// Relative error `100·‖y − ŷ‖/‖y‖` [%].
pub fn rel_err_pct(y: &[f64], yhat: &[f64]) -> f64 {
    let num: f64 = y.iter().zip(yhat).map(|(a, b)| (a - b).powi(2)).sum();
    let den: f64 = y.iter().map(|a| a * a).sum();
    100.0 * (num / den).sqrt()
}

/// The published estimator, IDIM-LS (inverse dynamic model, least
/// squares): position and force through the same zero-phase low-pass at
/// `fc_hz` ([`fmscope_analysis::checking::fit::zero_phase_lowpass`]), velocity and
/// acceleration by central differences, then
/// `F = M·q̈ + Fv·q̇ + Fc·sign(q̇) + offset` solved on the samples whose
/// filtered speed satisfies `keep`
/// (100 samples cut at each end). A check of the data's reading and a
/// measure of how the symmetric model's parameters depend on which speeds
/// weigh.
pub fn idim_ls(run: &EmpsRun, c: &Constants, fc_hz: f64, keep: impl Fn(f64) -> bool) -> Rigid {
    use fmscope_analysis::checking::fit::zero_phase_lowpass;
    let n = run.t_s.len();
    let ts = (run.t_s[n - 1] - run.t_s[0]) / (n - 1) as f64;
    let fs = 1.0 / ts;
    let q = zero_phase_lowpass(&run.q_m, fs, fc_hz);
    let f = zero_phase_lowpass(&run.force_n(c), fs, fc_hz);
    let dq = central_diff(&q, ts);
    let ddq = central_diff(&dq, ts);
    let rows: Vec<usize> = (100..n - 100).filter(|&k| keep(dq[k])).collect();
    let x = nalgebra::DMatrix::from_fn(rows.len(), 4, |r, j| {
        let k = rows[r];
        match j {
            0 => ddq[k],
            1 => dq[k],
            2 => dq[k].signum(),
            _ => 1.0,
        }
    });
    let y = nalgebra::DVector::from_iterator(rows.len(), rows.iter().map(|&k| f[k]));
    let th = x.svd(true, true).solve(&y, 1e-12).expect("IDIM-LS solves");
    Rigid {
        m_kg: th[0],
        fv_n_s_per_m: th[1],
        fc_n: th[2],
        offset_n: th[3],
    }
}

/// A rigid axis with direction-dependent friction: `F = M·q̈ + Fv·q̇ +
/// Fc·sign(q̇) + offset + ΔFc/2 + (ΔFv/2)·|q̇|` (plant's `friction_asymmetry`
/// on top of [`Rigid`]); the published asymmetric model is `offset = 0`,
/// `Fc = (Fc+ + Fc−)/2`, `ΔFc = Fc+ − Fc−`, `Fv = (Fv+ + Fv−)/2`,
/// `ΔFv = Fv+ − Fv−`.
#[derive(Debug, Clone, Copy)]
pub struct Asymmetric {
    pub rigid: Rigid,
    pub dfc_n: f64,
    pub dfv_n_s_per_m: f64,
}

impl Asymmetric {
    /// The published asymmetric IDIM-LS model (README: M 95.1540, Fv+
    /// 166.7061, Fc+ 20.1440, Fv− 240.4236, Fc− 20.6277).
    pub const PUBLISHED: Asymmetric = Asymmetric {
        rigid: Rigid {
            m_kg: 95.1540,
            fv_n_s_per_m: 0.5 * (166.7061 + 240.4236),
            fc_n: 0.5 * (20.1440 + 20.6277),
            offset_n: 0.0,
        },
        dfc_n: 20.1440 - 20.6277,
        dfv_n_s_per_m: 166.7061 - 240.4236,
    };
}

/// Relative error [%] of the inverse model on a run, as the benchmark
/// measures its IDIM-LS fits: position and force through the zero-phase
/// low-pass at `fc_hz`, velocity and acceleration by central differences,
/// the model's force `F̂(q, q̇, q̈)` against the measured one on the same
/// samples as [`idim_ls`] (100 cut at each end).
pub fn inverse_model_error_pct(run: &EmpsRun, c: &Constants, fc_hz: f64, p: &Asymmetric) -> f64 {
    use fmscope_analysis::checking::fit::zero_phase_lowpass;
    let n = run.t_s.len();
    let ts = (run.t_s[n - 1] - run.t_s[0]) / (n - 1) as f64;
    let fs = 1.0 / ts;
    let q = zero_phase_lowpass(&run.q_m, fs, fc_hz);
    let f = zero_phase_lowpass(&run.force_n(c), fs, fc_hz);
    let dq = central_diff(&q, ts);
    let ddq = central_diff(&dq, ts);
    let r = &p.rigid;
    let (y, yhat): (Vec<f64>, Vec<f64>) = (100..n - 100)
        .map(|k| {
            let v = dq[k];
            (
                f[k],
                r.m_kg * ddq[k]
                    + r.fv_n_s_per_m * v
                    + r.fc_n * v.signum()
                    + r.offset_n
                    + 0.5 * p.dfc_n
                    + 0.5 * p.dfv_n_s_per_m * v.abs(),
            )
        })
        .unzip();
    rel_err_pct(&y, &yhat)
}

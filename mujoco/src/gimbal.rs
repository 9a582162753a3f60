//! A first part of the three-axis gimbal: the cross-axis
//! torques that the seed's one-axis-at-a-time model neglects, from
//! MuJoCo's inverse dynamics of the three nested frames.
//!
//! The gimbal: an outer frame on a hinge about the world's z (yaw), a
//! middle frame on it about y (pitch), an inner frame with the unit under
//! test about x (roll); at zero angles the three axes meet at one point and
//! each frame's principal axes are the world's. For a prescribed motion
//! (angles, rates, accelerations of the three axes) [`torques`] gives the
//! torque each axis' actuator must apply (MuJoCo's `mj_inverse`: the
//! configuration-dependent inertia, the gyroscopic and Coriolis terms, and
//! with gravity an unbalance), and beside it what the one-axis model of
//! each axis says: its inertia at the zero pose (the diagonal of MuJoCo's
//! mass matrix there, the load inertia the seed's model would be given)
//! times its own acceleration. Their difference is the coupling.
//!
//! The closed loop (each axis with its own fmscope controller and valve,
//! the frames stepped by MuJoCo) is [`crate::gimbal_loop`].

use std::f64::consts::PI;
use std::fmt::Write;

use mujoco_rs::prelude::*;

use crate::engine::EngineError;

/// One frame of the gimbal: mass, principal inertias about its centre of
/// mass along the world's x, y, z at zero angles [kg·m²], and the centre of
/// mass relative to the axes' intersection [m] (zero: balanced).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    pub mass_kg: f64,
    pub inertia_kg_m2: [f64; 3],
    pub com_m: [f64; 3],
}

/// The three frames, outermost first (the inner one carries the unit under
/// test), and gravity along −z [m/s²] (0: none, so no unbalance torque).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gimbal {
    pub outer: Frame,
    pub middle: Frame,
    pub inner: Frame,
    pub gravity_m_s2: f64,
}

/// The axes, outermost first, with their hinge directions.
pub const AXES: [(&str, &str); 3] = [("outer", "0 0 1"), ("middle", "0 1 0"), ("inner", "1 0 0")];

impl Gimbal {
    /// The gimbal as MJCF (radians, no contacts; opens in MuJoCo's viewer).
    pub fn mjcf(&self) -> String {
        self.mjcf_with_damping([0.0; 3])
    }

    /// [`Gimbal::mjcf`] with viscous damping on each hinge [N·m·s/rad],
    /// outermost first (the axes' `load.viscous_n_m_s_per_rad`).
    pub fn mjcf_with_damping(&self, damping_n_m_s_per_rad: [f64; 3]) -> String {
        self.mjcf_document(damping_n_m_s_per_rad, None)
    }

    /// The gimbal as a file to open on its own (`fmscope mjcf --gimbal`):
    /// [`Gimbal::mjcf_with_damping`] with a torque motor on each hinge
    /// (gear 1, named as its axis) whose control is limited to
    /// ±`torque_limit_n_m` (the axis's stall torque, outermost first), so
    /// that a user driving it in MuJoCo cannot ask more of an axis than its
    /// actuator gives. The closed loop applies the torques directly
    /// (`qfrc_applied`) and has no motors.
    pub fn mjcf_with_motors(
        &self,
        damping_n_m_s_per_rad: [f64; 3],
        torque_limit_n_m: [f64; 3],
    ) -> String {
        self.mjcf_document(damping_n_m_s_per_rad, Some(torque_limit_n_m))
    }

    fn mjcf_document(
        &self,
        damping_n_m_s_per_rad: [f64; 3],
        torque_limit_n_m: Option<[f64; 3]>,
    ) -> String {
        let mut x = String::new();
        let _ = writeln!(x, r#"<mujoco model="fmscope three-axis gimbal">"#);
        let _ = writeln!(
            x,
            r#"  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>"#
        );
        let _ = writeln!(
            x,
            r#"  <option integrator="implicitfast" gravity="0 0 {}"><flag contact="disable"/></option>"#,
            -self.gravity_m_s2
        );
        let _ = writeln!(x, "  <worldbody>");
        for (depth, (f, (name, axis))) in [self.outer, self.middle, self.inner]
            .iter()
            .zip(AXES)
            .enumerate()
        {
            let b = damping_n_m_s_per_rad[depth];
            let ind = "  ".repeat(depth + 2);
            let [cx, cy, cz] = f.com_m;
            let [ix, iy, iz] = f.inertia_kg_m2;
            let _ = writeln!(x, r#"{ind}<body name="{name}">"#);
            let _ = writeln!(
                x,
                r#"{ind}  <joint name="{name}" type="hinge" axis="{axis}" damping="{b}"/>"#
            );
            let _ = writeln!(
                x,
                r#"{ind}  <inertial pos="{cx} {cy} {cz}" mass="{}" diaginertia="{ix} {iy} {iz}"/>"#,
                f.mass_kg
            );
            let r = 0.3 / (depth + 1) as f64;
            let _ = writeln!(
                x,
                r#"{ind}  <geom type="box" size="{r} {r} 0.01" rgba="0.5 0.5 0.6 0.4"/>"#
            );
        }
        for depth in (0..3).rev() {
            let _ = writeln!(x, "{}</body>", "  ".repeat(depth + 2));
        }
        let _ = writeln!(x, "  </worldbody>");
        if let Some(limits) = torque_limit_n_m {
            let _ = writeln!(x, "  <actuator>");
            for ((name, _), t) in AXES.iter().zip(limits) {
                let _ = writeln!(
                    x,
                    r#"    <motor name="{name}" joint="{name}" gear="1" ctrllimited="true" ctrlrange="{} {t}"/>"#,
                    -t
                );
            }
            let _ = writeln!(x, "  </actuator>");
        }
        let _ = writeln!(x, "</mujoco>");
        x
    }
}

/// The torques of one instant [N·m], outermost axis first.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisTorques {
    /// What each actuator must apply (MuJoCo's inverse dynamics).
    pub actuator_n_m: [f64; 3],
    /// What the one-axis model says: zero-pose inertia × own acceleration.
    pub one_axis_n_m: [f64; 3],
}

impl AxisTorques {
    /// The cross-axis coupling: actuator torque less the one-axis torque.
    pub fn coupling_n_m(&self) -> [f64; 3] {
        std::array::from_fn(|i| self.actuator_n_m[i] - self.one_axis_n_m[i])
    }
}

/// The gimbal compiled by MuJoCo, for inverse dynamics.
pub struct GimbalDynamics {
    data: MjData<Box<MjModel>>,
    /// Each axis' inertia at zero angles [kg·m²] (mass matrix diagonal).
    zero_pose_inertia_kg_m2: [f64; 3],
}

impl GimbalDynamics {
    /// Compile `g`.
    pub fn new(g: &Gimbal) -> Result<Self, EngineError> {
        let model =
            MjModel::from_xml_string(&g.mjcf()).map_err(|e| EngineError::Compile(e.to_string()))?;
        let mut data = MjData::new(Box::new(model));
        data.forward();
        let mut m = [0.0; 9];
        data.full_m(&mut m)
            .map_err(|e| EngineError::Compile(e.to_string()))?;
        Ok(Self {
            data,
            zero_pose_inertia_kg_m2: [m[0], m[4], m[8]],
        })
    }

    /// Each axis' inertia at zero angles [kg·m²]: the one-axis model's.
    pub fn zero_pose_inertia_kg_m2(&self) -> [f64; 3] {
        self.zero_pose_inertia_kg_m2
    }

    /// The torques for angles `q` [rad], rates `w` [rad/s] and
    /// accelerations `a` [rad/s²] of the three axes.
    pub fn torques(&mut self, q: [f64; 3], w: [f64; 3], a: [f64; 3]) -> AxisTorques {
        self.data.qpos_mut().copy_from_slice(&q);
        self.data.qvel_mut().copy_from_slice(&w);
        self.data.qacc_mut().copy_from_slice(&a);
        self.data.inverse();
        let f = self.data.qfrc_inverse();
        AxisTorques {
            actuator_n_m: [f[0], f[1], f[2]],
            one_axis_n_m: std::array::from_fn(|i| self.zero_pose_inertia_kg_m2[i] * a[i]),
        }
    }
}

/// Sines on the three axes at once: amplitude [deg] and frequency [Hz],
/// outermost first.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SineMotion {
    pub amplitude_deg: [f64; 3],
    pub freq_hz: [f64; 3],
}

impl SineMotion {
    /// Angles, rates and accelerations at `t_s` [rad, rad/s, rad/s²].
    pub fn at(&self, t_s: f64) -> ([f64; 3], [f64; 3], [f64; 3]) {
        let mut out = ([0.0; 3], [0.0; 3], [0.0; 3]);
        for i in 0..3 {
            let a = self.amplitude_deg[i] * PI / 180.0;
            let w = 2.0 * PI * self.freq_hz[i];
            let (s, c) = (w * t_s).sin_cos();
            out.0[i] = a * s;
            out.1[i] = a * w * c;
            out.2[i] = -a * w * w * s;
        }
        out
    }
}

/// Peaks over a motion, outermost axis first [N·m].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CouplingPeaks {
    pub actuator_n_m: [f64; 3],
    pub coupling_n_m: [f64; 3],
}

impl CouplingPeaks {
    /// Peak coupling as a percentage of the peak actuator torque, per axis.
    pub fn coupling_pct(&self) -> [f64; 3] {
        std::array::from_fn(|i| 100.0 * self.coupling_n_m[i] / self.actuator_n_m[i])
    }
}

/// The peak actuator and coupling torques of `motion` over `duration_s`,
/// sampled every `dt_s`.
pub fn coupling_peaks(
    g: &Gimbal,
    motion: &SineMotion,
    duration_s: f64,
    dt_s: f64,
) -> Result<CouplingPeaks, EngineError> {
    let mut d = GimbalDynamics::new(g)?;
    let mut p = CouplingPeaks {
        actuator_n_m: [0.0; 3],
        coupling_n_m: [0.0; 3],
    };
    let n = (duration_s / dt_s).round() as usize;
    for k in 0..=n {
        let (q, w, a) = motion.at(k as f64 * dt_s);
        let t = d.torques(q, w, a);
        for (i, c) in t.coupling_n_m().iter().enumerate() {
            p.actuator_n_m[i] = p.actuator_n_m[i].max(t.actuator_n_m[i].abs());
            p.coupling_n_m[i] = p.coupling_n_m[i].max(c.abs());
        }
    }
    Ok(p)
}

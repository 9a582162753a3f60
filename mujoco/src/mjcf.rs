//! The load of a model file as MJCF, MuJoCo's model format (pure text: no
//! MuJoCo needed to write it).
//!
//! [`AxisMechanics::from_model`] reads the load the plant integrates
//! ([`fmscope_plant::load_of`]) and [`AxisMechanics::mjcf`] writes it:
//! - angles in radians (`<compiler angle="radian"/>`), no gravity, no
//!   contacts (the geoms are only there to be seen in MuJoCo's viewer);
//! - the load inertia as a body on a hinge about z (`<inertial>` given, the
//!   geoms' own mass ignored: `inertiafromgeom="false"`);
//! - viscous friction B (+ the friction's viscous part Bv) as the hinge's
//!   `damping`;
//! - dry friction (`load_friction`) as `frictionloss` at the breakaway level
//!   Ts, a soft constraint whose creep under a torque below Ts is kept far
//!   below the rate noise by `solreffriction` (time constant two time
//!   steps, the least MuJoCo accepts) and `solimpfriction` (impedance
//!   0.9999, the most it accepts): creep ≈ T·(1−d)/d·τ/(2J), 1e-7 rad/s for
//!   20 N·m on 1 kg·m² (measured in the tests);
//! - travel stops as the hinge's `range`, a soft limit with the same
//!   stiff settings (`solreflimit`, `solimplimit`);
//! - the two-inertia resonance (`structural_resonance`) as a second body
//!   (the table side) on a hinge inside the first, whose `stiffness` k and
//!   `damping` c act on the twist θt − θm, as the plant's spring does;
//! - a torque actuator (`<motor>`, gear 1) whose control is the hydraulic
//!   torque Dm·Δp [N·m].
//!
//! What MJCF cannot say, and the stepper ([`crate::engine`]) applies as a
//! generalised force on the actuator hinge (`qfrc_applied`) each step:
//! the Stribeck drop from Ts to the sliding level Tc (as an aid
//! `(Ts − Tc)·(1 − exp(−|ω/vs|^δ))·sgn ω` that is zero at rest, so the
//! breakaway stays MuJoCo's), the constant load torque T0 and the
//! `friction_asymmetry` torque. The file lists them in a comment.
//!
//! ```
//! use fmscope_mujoco::mjcf::{AxisMechanics, MjcfOptions};
//! let model = fmscope_plant::Model::default_with("pressure_rate", &["structural_resonance"]).unwrap();
//! let axis = AxisMechanics::from_model(&model, &MjcfOptions::default()).unwrap();
//! let xml = axis.mjcf();
//! assert!(xml.contains(r#"<compiler angle="radian""#));
//! assert!(xml.contains(r#"<joint name="twist""#));
//! ```

use std::f64::consts::PI;
use std::fmt::Write;

use fmscope_plant::{Model, Resonance, Stribeck};

/// Solver impedance of the dry-friction and limit constraints: MuJoCo's
/// largest (`mjMAXIMP`), the hardest constraint it allows.
pub const IMPEDANCE: f64 = 0.9999;

/// Options of the MJCF beside the model.
#[derive(Debug, Clone, Default)]
pub struct MjcfOptions {
    /// Travel stops ± [deg] of the actuator hinge; `None`: 10° beyond the
    /// command limiter's displacement limit; `Some(0.0)`: no stops.
    pub stops_deg: Option<f64>,
    /// MuJoCo's time step [s]; `None`: the plant's physics step (the
    /// controller period split as `Simulation` splits it).
    pub timestep_s: Option<f64>,
}

/// The load's mechanics as MuJoCo is given them, in SI.
#[derive(Debug, Clone)]
pub struct AxisMechanics {
    /// Actuator-side inertia (the whole inertia when rigid) [kg·m²].
    pub jm_kg_m2: f64,
    /// Hinge damping B + Bv [N·m·s/rad].
    pub damping_n_m_s_per_rad: f64,
    /// Dry friction: Coulomb, breakaway, Stribeck velocity and shape;
    /// `frictionloss` is the breakaway level.
    pub friction: Option<Stribeck>,
    /// The two-inertia resonance (table inertia, twist stiffness and damping).
    pub resonance: Option<Resonance>,
    /// Constant load torque T0 [N·m], against positive motion.
    pub offset_n_m: f64,
    /// `friction_asymmetry`: (ΔFc/2 [N·m], ΔFv/2 [N·m·s/rad]).
    pub asymmetry: (f64, f64),
    /// Travel stops ± [rad], if any.
    pub stops_rad: Option<f64>,
    /// MuJoCo's time step [s].
    pub timestep_s: f64,
    /// Hydraulic displacement Dm [m³/rad] (the actuator's control is Dm·Δp).
    pub dm_m3_per_rad: f64,
    /// The actuator's stall torque Dm·Ps [N·m]: the written file's control
    /// range (a user driving it in MuJoCo cannot ask more of the actuator
    /// than its supply gives).
    pub stall_torque_n_m: f64,
    /// The model's table/axis names, for the file's title (as given: the
    /// text is escaped where it is written).
    pub title: String,
}

/// `s` as the text of an XML attribute in double quotes.
fn xml_attr(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// `s` as the text of an XML comment, which may not hold `--`.
fn xml_comment(s: &str) -> String {
    let mut out = s.to_string();
    while out.contains("--") {
        out = out.replace("--", "- -");
    }
    out
}

/// Why a model cannot be written as MJCF.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MjcfError {
    #[error("invalid model: {0}")]
    Model(#[from] fmscope_plant::PlantError),
    #[error("{what} = {value}: expected {expected}")]
    Option {
        what: &'static str,
        value: f64,
        expected: &'static str,
    },
}

/// A body's inertia about its hinge `j` [kg·m²] (mass 1, no offset: only
/// the rotation about the axis matters) and what the viewer draws: a disc
/// (`cylinder` attributes) and a pointer (`box` attributes).
fn inertia_and_looks(x: &mut String, indent: &str, j: f64, cylinder: &str, pointer: &str) {
    let _ = writeln!(
        x,
        r#"{indent}<inertial pos="0 0 0" mass="1" diaginertia="{j} {j} {j}"/>"#
    );
    let _ = writeln!(x, r#"{indent}<geom type="cylinder" {cylinder}/>"#);
    let _ = writeln!(x, r#"{indent}<geom type="box" {pointer}/>"#);
}

impl AxisMechanics {
    /// The load of `model` (validated), with the stops and time step of `opts`.
    pub fn from_model(model: &Model, opts: &MjcfOptions) -> Result<Self, MjcfError> {
        model.validate()?;
        let load = fmscope_plant::load_of(model);
        let stops_deg = opts.stops_deg.unwrap_or(model.limiter.pos_limit_deg + 10.0);
        if !(stops_deg.is_finite() && stops_deg >= 0.0) {
            return Err(MjcfError::Option {
                what: "--stops-deg",
                value: stops_deg,
                expected: "a finite angle ≥ 0 (0: no stops)",
            });
        }
        let timestep_s = match opts.timestep_s {
            Some(h) => h,
            None => plant_step_s(model),
        };
        if !(timestep_s.is_finite() && timestep_s > 0.0 && timestep_s <= 0.01) {
            return Err(MjcfError::Option {
                what: "--timestep",
                value: timestep_s,
                expected: "a time step in (0, 0.01] s",
            });
        }
        Ok(Self {
            jm_kg_m2: load.jm,
            damping_n_m_s_per_rad: load.b + load.friction.map_or(0.0, |f| f.viscous),
            friction: load.friction,
            resonance: load.resonance,
            offset_n_m: load.offset,
            asymmetry: load.asymmetry,
            stops_rad: (stops_deg > 0.0).then_some(stops_deg * PI / 180.0),
            timestep_s,
            dm_m3_per_rad: model.actuator.dm_m3_per_rad,
            stall_torque_n_m: model.actuator.dm_m3_per_rad
                * model.actuator.supply_pressure_bar
                * 1e5,
            title: format!("fmscope axis {}/{}", model.run.table, model.run.axis),
        })
    }

    /// The dry-friction level MuJoCo holds the hinge with (`frictionloss`):
    /// the breakaway torque Ts [N·m], 0 without `load_friction`.
    pub fn frictionloss_n_m(&self) -> f64 {
        self.friction.map_or(0.0, |f| f.stat)
    }

    /// What the file's MuJoCo alone does not do, in words: the torques the
    /// stepper adds (empty when there are none).
    pub fn applied_by_stepper(&self) -> Vec<String> {
        let mut v = Vec::new();
        if let Some(f) = self.friction
            && f.stat > f.coulomb
        {
            v.push(format!(
                "the Stribeck drop from Ts = {} to Tc = {} N·m (vs = {} rad/s, δ = {}): \
                 frictionloss holds the breakaway level Ts",
                f.stat, f.coulomb, f.vel_s, f.exponent
            ));
        }
        if self.offset_n_m != 0.0 {
            v.push(format!(
                "the constant load torque T0 = {} N·m (against positive motion)",
                self.offset_n_m
            ));
        }
        if self.asymmetry != (0.0, 0.0) {
            v.push(format!(
                "friction_asymmetry: ΔFc/2 + ΔFv/2·|ω| = {} + {}·|ω| N·m while moving",
                self.asymmetry.0, self.asymmetry.1
            ));
        }
        v
    }

    /// The MJCF text as `fmscope mjcf` writes it: the actuator's control
    /// limited to ±[`AxisMechanics::stall_torque_n_m`].
    pub fn mjcf(&self) -> String {
        self.document(true)
    }

    /// The MJCF text MuJoCo steps inside fmscope's loop: the actuator's
    /// control unlimited, since the plant's Δp (which may pass the supply
    /// pressure in a transient) sets it and MuJoCo must not clip it.
    pub fn mjcf_for_stepper(&self) -> String {
        self.document(false)
    }

    fn document(&self, limited: bool) -> String {
        let mut x = String::new();
        self.write_comment(&mut x);
        let _ = writeln!(x, r#"<mujoco model="{}">"#, xml_attr(&self.title));
        self.write_options(&mut x);
        self.write_worldbody(&mut x);
        let _ = writeln!(x, "  <actuator>");
        let range = if limited {
            let t = self.stall_torque_n_m;
            format!(r#" ctrllimited="true" ctrlrange="{} {t}""#, -t)
        } else {
            String::new()
        };
        let _ = writeln!(
            x,
            r#"    <motor name="hydraulic_torque" joint="axis" gear="1"{range}/>"#
        );
        let _ = writeln!(x, "  </actuator>");
        let _ = writeln!(x, "</mujoco>");
        x
    }

    /// The file's opening comment: where it comes from, what its actuator's
    /// control is, what the stepper adds, and how to open it.
    fn write_comment(&self, x: &mut String) {
        let _ = writeln!(
            x,
            "<!-- {}: the load of an fmscope model as MJCF.",
            xml_comment(&self.title)
        );
        let _ = writeln!(
            x,
            "     Written by `fmscope mjcf` (fmscope-mujoco {}); SI units, radians.",
            env!("CARGO_PKG_VERSION")
        );
        let _ = writeln!(
            x,
            "     Actuator `hydraulic_torque`: ctrl = Dm·Δp [N·m] (Dm = {} m³/rad).",
            self.dm_m3_per_rad
        );
        let applied = self.applied_by_stepper();
        if !applied.is_empty() {
            let _ = writeln!(
                x,
                "     Not in this file; fmscope-mujoco's stepper applies them as qfrc_applied:"
            );
            for a in &applied {
                let _ = writeln!(x, "       - {a}");
            }
        }
        // An XML comment may not hold a double hyphen, so the viewer's
        // option is not spelled out here.
        let _ = writeln!(
            x,
            "     Open it in MuJoCo's viewer: python -m mujoco.viewer, then drop the file on its window -->"
        );
    }

    /// The compiler and the simulation options: radians, the given
    /// inertias, the time step, no gravity and no contacts.
    fn write_options(&self, x: &mut String) {
        let h = self.timestep_s;
        let _ = writeln!(
            x,
            r#"  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>"#
        );
        let _ = writeln!(
            x,
            r#"  <option timestep="{h}" integrator="implicitfast" gravity="0 0 0">"#
        );
        let _ = writeln!(x, r#"    <flag contact="disable"/>"#);
        let _ = writeln!(x, "  </option>");
    }

    /// The bodies: the actuator side (the whole load when rigid) on its
    /// hinge, and the table side on the twist hinge inside it.
    fn write_worldbody(&self, x: &mut String) {
        let _ = writeln!(x, "  <worldbody>");
        let _ = writeln!(x, r#"    <light pos="0 0 2" dir="0 0 -1"/>"#);
        let first = if self.resonance.is_some() {
            "actuator"
        } else {
            "load"
        };
        let _ = writeln!(x, r#"    <body name="{first}">"#);
        self.write_axis_joint(x);
        inertia_and_looks(
            x,
            "      ",
            self.jm_kg_m2,
            r#"size="0.08 0.05" rgba="0.5 0.5 0.55 1""#,
            r#"pos="0.12 0 0.06" size="0.12 0.01 0.01" rgba="0.9 0.5 0.1 1""#,
        );
        if let Some(r) = &self.resonance {
            let _ = writeln!(x, r#"      <body name="table" pos="0 0 0.2">"#);
            let _ = writeln!(
                x,
                r#"        <joint name="twist" type="hinge" axis="0 0 1" stiffness="{}" damping="{}"/>"#,
                r.k, r.c
            );
            inertia_and_looks(
                x,
                "        ",
                r.jt,
                r#"size="0.3 0.02" rgba="0.3 0.45 0.7 1""#,
                r#"pos="0.3 0 0.03" size="0.08 0.015 0.015" rgba="0.9 0.1 0.1 1""#,
            );
            let _ = writeln!(x, "      </body>");
        }
        let _ = writeln!(x, "    </body>");
        let _ = writeln!(x, "  </worldbody>");
    }

    /// The actuator hinge: its damping, its dry friction and its travel
    /// stops, both as constraints as stiff as MuJoCo allows.
    fn write_axis_joint(&self, x: &mut String) {
        // Two time steps: the stiffest reference MuJoCo's `refsafe` accepts.
        let tc = 2.0 * self.timestep_s;
        let soft =
            format!(r#"solreffriction="{tc} 1" solimpfriction="{IMPEDANCE} {IMPEDANCE} 0.001""#);
        let range = match self.stops_rad {
            Some(r) => format!(
                r#" range="{} {r}" solreflimit="{tc} 1" solimplimit="{IMPEDANCE} {IMPEDANCE} 0.001""#,
                -r
            ),
            None => String::new(),
        };
        let friction = if self.frictionloss_n_m() > 0.0 {
            format!(r#" frictionloss="{}" {soft}"#, self.frictionloss_n_m())
        } else {
            String::new()
        };
        let _ = writeln!(
            x,
            r#"      <joint name="axis" type="hinge" axis="0 0 1" damping="{}"{friction}{range}/>"#,
            self.damping_n_m_s_per_rad
        );
    }
}

/// The plant's physics step for `model`: the controller period split into
/// the fewest equal steps not longer than the stable step (as
/// `Simulation` splits it).
pub fn plant_step_s(model: &Model) -> f64 {
    let period = 1.0 / model.controller.rate_hz;
    let substeps = (period / model.stable_step_s()).ceil().max(1.0);
    period / substeps
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every number in the file is written with Rust's shortest round-trip
    /// form, so MuJoCo's parser reads back the same double.
    #[test]
    fn inv_numbers_round_trip_through_the_text() {
        let mut m =
            Model::default_with("pressure_rate", &["load_friction", "structural_resonance"])
                .unwrap();
        m.load.inertia_kg_m2 = 1.0 / 3.0;
        let a = AxisMechanics::from_model(&m, &MjcfOptions::default()).unwrap();
        let xml = a.mjcf();
        let jm = a.jm_kg_m2.to_string();
        assert!(xml.contains(&format!(r#"diaginertia="{jm} {jm} {jm}""#)));
        assert_eq!(jm.parse::<f64>().unwrap().to_bits(), a.jm_kg_m2.to_bits());
    }

    #[test]
    fn bad_options_are_refused_by_name() {
        let m = Model::default_axis();
        let e = AxisMechanics::from_model(
            &m,
            &MjcfOptions {
                stops_deg: Some(f64::NAN),
                ..Default::default()
            },
        )
        .unwrap_err();
        assert!(e.to_string().contains("--stops-deg"), "{e}");
        let e = AxisMechanics::from_model(
            &m,
            &MjcfOptions {
                timestep_s: Some(0.0),
                ..Default::default()
            },
        )
        .unwrap_err();
        assert!(e.to_string().contains("--timestep"), "{e}");
    }

    /// Default stops 10° beyond the limiter (170° → 180° = π rad); 0 = none.
    #[test]
    fn stops_default_beyond_the_limiter_and_zero_leaves_them_out() {
        let m = Model::default_axis();
        let a = AxisMechanics::from_model(&m, &MjcfOptions::default()).unwrap();
        assert!((a.stops_rad.unwrap() - PI).abs() < 1e-12);
        let none = AxisMechanics::from_model(
            &m,
            &MjcfOptions {
                stops_deg: Some(0.0),
                ..Default::default()
            },
        )
        .unwrap();
        assert!(none.stops_rad.is_none() && !none.mjcf().contains(" range="));
    }
}

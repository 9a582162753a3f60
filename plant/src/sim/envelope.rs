//! The envelope of a run (its state in the physical ranges, the test's
//! demand and the controller's output finite): the run stops with the time
//! and the first value that left it.

use super::Simulation;
use super::state::{BAR, P_MEAS, PL, STATE_NAMES, TH_M, TH_T, W_M, W_T, X, XD};
use crate::PlantError;
use crate::controller::ControlOutput;
use crate::procedure::Demand;

impl Simulation {
    /// Stop with the time and the state that left the physical envelope.
    #[inline]
    pub(super) fn check_state(&self, t_s: f64) -> Result<(), PlantError> {
        // Fast path: one pass that the compiler vectorises.
        let ps = self.ps_bar * BAR;
        let s = &self.state;
        if s[X].abs() <= 1.0 + 1e-9
            && s[XD].abs() <= 1e7
            && s[PL].abs() <= 4.0 * ps
            && s[P_MEAS].abs() <= 4.0 * ps
            && s[W_M].abs() <= 2000.0
            && s[W_T].abs() <= 2000.0
            && s[TH_M].abs() <= 1e7
            && s[TH_T].abs() <= 1e7
        {
            return Ok(());
        }
        self.diverged(t_s, ps)
    }

    #[cold]
    fn diverged(&self, t_s: f64, ps: f64) -> Result<(), PlantError> {
        for (i, &v) in self.state.iter().enumerate() {
            let (limit, why) = match i {
                X => (1.0 + 1e-9, "spool beyond its stroke"),
                XD => (1e7, "spool velocity beyond any physical value"),
                PL | P_MEAS => (4.0 * ps, "pressure above four times the supply pressure"),
                W_M | W_T => (2000.0, "rate above 2000 rad/s"),
                _ => (1e7, "angle beyond 1e7 rad"),
            };
            if !v.is_finite() {
                return Err(PlantError::Diverged {
                    t_s,
                    state: STATE_NAMES[i],
                    value: v,
                    why: "not finite",
                });
            }
            if v.abs() > limit {
                return Err(PlantError::Diverged {
                    t_s,
                    state: STATE_NAMES[i],
                    value: v,
                    why,
                });
            }
        }
        Ok(())
    }
}

/// The test's demand at `t_s` is finite.
pub(super) fn check_demand(t_s: f64, demand: &Demand) -> Result<(), PlantError> {
    if !(demand.pos_deg.is_finite()
        && demand.vel_deg_s.is_finite()
        && demand.acc_deg_s2.is_finite())
    {
        return Err(PlantError::Diverged {
            t_s,
            state: "demand",
            value: demand.pos_deg,
            why: "the test's demand is not finite (check its amplitude and frequency)",
        });
    }
    Ok(())
}

/// The controller's output at `t_s` is finite.
pub(super) fn check_control(t_s: f64, out: &ControlOutput) -> Result<(), PlantError> {
    if let Some((state, value)) = [
        ("controller drive", out.drive_v),
        ("controller pressure demand", out.dp_demand_bar),
        ("controller rate estimate", out.vel_deg_s),
    ]
    .into_iter()
    .find(|(_, v)| !v.is_finite())
    {
        return Err(PlantError::Diverged {
            t_s,
            state,
            value,
            why: "the compensator's pressure demand, drive or rate estimate is not finite (check the controller gains)",
        });
    }
    Ok(())
}

//! The parameter sections of the model file, one per element of the axis:
//! limiter, controller, amplifier, valve, actuator, load, sensors and the
//! integration settings.

use serde::{Deserialize, Serialize};

use super::Structure;

/// Command limiter (seed 2.1, Fig. 1): keeps the command inside the axis'
/// displacement, velocity and acceleration envelope.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LimiterParams {
    /// Off: command = demand (the peak-rate test switches it off).
    pub enabled: bool,
    /// Displacement limit, ± [deg]. Default 170.
    pub pos_limit_deg: f64,
    /// Velocity limit, ± [deg/s]. Default 500.
    pub vel_limit_deg_s: f64,
    /// Acceleration limit, ± [deg/s²]. Default 60 000.
    pub acc_limit_deg_s2: f64,
}

/// The motion controller: sampled at `rate_hz`, separate from the physics step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ControllerParams {
    /// Controller sample rate [Hz], 1–10 kHz. Default 4000.
    pub rate_hz: f64,
    /// Drive saturation, ± [V]. Default 10.
    pub drive_limit_v: f64,
    /// Cut-off of the 2nd-order Butterworth filter on the differenced
    /// displacement that estimates the rate [Hz]. Default 250.
    pub rate_filter_hz: f64,
    /// Scale of the pressure demand in volts, for the inner-loop stiction
    /// test's amplitude [bar/V] (10 V = supply pressure). Default 21.
    pub pressure_scale_bar_per_v: f64,
    /// Dither superimposed on the drive: frequency [Hz] (seed: 300–400).
    pub dither_freq_hz: f64,
    /// Dither amplitude [V]; 0 = off. Default 0.
    pub dither_amp_v: f64,
    /// Dither phase at t = 0 [rad]: the dither is `amp·sin(2π·f·t + phase)`.
    /// Default 0 (and then left out of the file); a table's dither runs on
    /// its own clock, so a fit of the compensator estimates it.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub dither_phase_rad: f64,
    /// Optional notch filter on the drive against a structural resonance.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub notch: Option<NotchParams>,
    /// Which loops are closed, with their gains.
    pub structure: Structure,
}

/// A second-order notch (bilinear, pre-warped) on the drive.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NotchParams {
    /// Centre frequency [Hz].
    pub freq_hz: f64,
    /// −3 dB width [Hz].
    pub width_hz: f64,
}

/// Servo amplifier: drive voltage → valve current.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AmplifierParams {
    /// Valve current at full drive (`drive_limit_v`) [mA]. Default 15.
    pub rated_current_ma: f64,
}

/// Two-stage servo valve: spool dynamics and the flow law.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ValveParams {
    /// Spool natural frequency [Hz] (typ. 100–300). Default 200.
    pub natural_freq_hz: f64,
    /// Spool damping ratio [-]. Default 0.7.
    pub damping_ratio: f64,
    /// Rated flow at full opening [L/min]. Default 40.
    pub rated_flow_lpm: f64,
    /// Valve pressure drop at which the rated flow is given [bar]. Default 70.
    pub rated_drop_bar: f64,
    /// Null flow-pressure coefficient Kc (leakage of a real critically-centred
    /// spool) [m³/(s·Pa)]. Default 2e-12.
    pub kc_m3_per_s_pa: f64,
}

/// Rotary actuator with its trapped oil.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ActuatorParams {
    /// Volumetric displacement Dm [m³/rad]. Default 1e-4.
    pub dm_m3_per_rad: f64,
    /// Total trapped volume of both chambers Vt [m³]. Default 1.5e-4.
    pub volume_m3: f64,
    /// Effective bulk modulus β [Pa]. Default 1.2e9.
    pub bulk_modulus_pa: f64,
    /// Supply pressure Ps [bar]. Default 210.
    pub supply_pressure_bar: f64,
}

/// The load on the axis (table + unit under test).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LoadParams {
    /// Total inertia J [kg·m²]. Default 1.
    pub inertia_kg_m2: f64,
    /// Bearing viscous friction B [N·m·s/rad]. Default 30.
    pub viscous_n_m_s_per_rad: f64,
    /// Constant load torque T0 [N·m], signed, acting against positive
    /// motion: `J·ω̇ = Dm·PL − B·ω − T_f(ω) − T0` (an unbalanced table, a
    /// cable drag, the `offset` of the EMPS benchmark). Default 0 (and then
    /// left out of the file, so files without it read and print as before).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub offset_n_m: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

/// Sensors: displacement (Inductosyn/resolver) and differential pressure.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SensorParams {
    /// Displacement quantisation step [deg]; 0 = none. Default 2e-5.
    pub pos_resolution_deg: f64,
    /// Displacement noise, 1σ [deg]. Default 1e-5.
    pub pos_noise_deg: f64,
    /// Differential-pressure noise, 1σ [bar]. Default 0.2.
    pub dp_noise_bar: f64,
    /// Seed of the noise generator: same model, seed and test, same output
    /// bit for bit. Each test draws its own stream from the seed and the
    /// test's label, so two runs of one seed share no noise.
    pub seed: u64,
}

/// Integration settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimulationParams {
    /// Largest physics step [s]; the controller period is split into the
    /// fewest equal RK4 steps not longer than this. Default 125e-6 (two
    /// steps per 4 kHz period): against 15.6 µs steps it changes `pos` by
    /// < 3e-6 deg and `dp` by < 3e-3 bar on the peak-rate step, far below
    /// the sensor noise (`cargo run --release -p fmscope-plant --example
    /// stepsize`). Stick-slip events are resolved to one step.
    pub max_step_s: f64,
}

impl Default for SimulationParams {
    fn default() -> Self {
        Self { max_step_s: 125e-6 }
    }
}

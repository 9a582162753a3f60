//! The report as text, one section of it per function.

use std::fmt::{self, Formatter};

use crate::measures::frf::FrequencyResponse;
use crate::metric::Metric;

use super::{AmplitudeResponse, RunReport, StepReport, StictionReport};

fn num(m: &Metric<f64>, unit: &str, digits: usize) -> String {
    match m {
        Metric::Value(v) => format!("{v:.digits$}{unit}"),
        Metric::Unavailable(r) => format!("unavailable ({r})"),
    }
}

fn verdict(m: &Metric<bool>) -> &'static str {
    match m {
        Metric::Value(true) => "PASS",
        Metric::Value(false) => "FAIL",
        Metric::Unavailable(_) => "n/a",
    }
}

fn pass(ok: bool) -> &'static str {
    if ok { "PASS" } else { "FAIL" }
}

impl fmt::Display for RunReport {
    fn fmt(&self, f: &mut Formatter<'_>) -> fmt::Result {
        writeln!(f, "Segments: {}", self.segments.len())?;
        write_steps(f, &self.steps)?;
        write_frequency_response(f, &self.frequency_response)?;
        write_amplitude_dependence(f, &self.amplitude_dependence)?;
        write_peaks(f, self)?;
        write_checks(f, self)?;
        write_stiction(f, &self.stiction)?;
        for w in &self.warnings {
            writeln!(f, "warning: {w}")?;
        }
        Ok(())
    }
}

fn write_steps(f: &mut Formatter<'_>, steps: &Metric<Vec<StepReport>>) -> fmt::Result {
    writeln!(
        f,
        "Step response (seed 2.2.2; limits: overshoot < 10 %, steady-state error < 10 % of step)"
    )?;
    let steps = match steps {
        Metric::Unavailable(r) => return writeln!(f, "  unavailable ({r})"),
        Metric::Value(steps) => steps,
    };
    for s in steps {
        let m = &s.metrics;
        writeln!(
            f,
            "  step at {:.3} s, {:+.3} deg:",
            m.t_start_s, m.amplitude_deg
        )?;
        writeln!(
            f,
            "    rise time 10-90 %     {}",
            num(&m.rise_time_s, " s", 4)
        )?;
        writeln!(
            f,
            "    overshoot             {}  [{}]",
            num(&m.overshoot_pct, " %", 2),
            verdict(&s.overshoot_pass)
        )?;
        writeln!(
            f,
            "    settling ±1 %         {}",
            num(&m.settling_time_s, " s", 4)
        )?;
        writeln!(
            f,
            "    settling (MATLAB 2 % of peak error) {}",
            num(&m.settling_time_matlab_s, " s", 4)
        )?;
        writeln!(
            f,
            "    steady-state error    {} ({})  [{}]",
            num(&m.steady_state_error_deg, " deg", 4),
            num(&m.steady_state_error_pct, " %", 2),
            verdict(&s.steady_state_error_pass)
        )?;
    }
    Ok(())
}

fn write_frequency_response(f: &mut Formatter<'_>, fr: &Metric<FrequencyResponse>) -> fmt::Result {
    writeln!(f, "Frequency response (seed 2.2.3)")?;
    let fr = match fr {
        Metric::Unavailable(r) => return writeln!(f, "  unavailable ({r})"),
        Metric::Value(fr) => fr,
    };
    writeln!(
        f,
        "  estimator {}, amplitude {:.3} deg, {} points",
        fr.estimator,
        fr.amplitude_deg,
        fr.points.len()
    )?;
    writeln!(
        f,
        "  bandwidth (gain 0.707)  {}",
        num(&fr.bandwidth_hz, " Hz", 3)
    )?;
    writeln!(
        f,
        "  resonance peak          {} at {}",
        num(&fr.resonance_peak, "", 3),
        num(&fr.resonance_freq_hz, " Hz", 3)
    )?;
    writeln!(
        f,
        "  low-frequency gain      {}",
        num(&fr.low_frequency_gain, "", 4)
    )?;
    if fr.points.len() <= 40 {
        write_points(f, fr)?;
    }
    Ok(())
}

/// The response's table, point by point.
fn write_points(f: &mut Formatter<'_>, fr: &FrequencyResponse) -> fmt::Result {
    writeln!(f, "    freq_hz    gain   phase_deg  delay_ms  coherence")?;
    for p in &fr.points {
        match (p.gain.get(), p.phase_deg.get(), p.delay_s.get()) {
            (Some(g), Some(ph), Some(d)) => writeln!(
                f,
                "    {:8.3} {:7.4} {:10.2} {:9.3}  {}",
                p.freq_hz,
                g,
                ph,
                d * 1e3,
                num(&p.coherence, "", 3)
            )?,
            _ => writeln!(
                f,
                "    {:8.3}  {}",
                p.freq_hz,
                p.gain.reason().unwrap_or("")
            )?,
        }
    }
    Ok(())
}

fn write_amplitude_dependence(f: &mut Formatter<'_>, amps: &[AmplitudeResponse]) -> fmt::Result {
    for a in amps {
        writeln!(
            f,
            "  amplitude {:.3} deg ({}): bandwidth {}, Eq. 2 limit {}",
            a.response.amplitude_deg,
            a.response.estimator,
            num(&a.response.bandwidth_hz, " Hz", 3),
            num(&a.eq2_max_bandwidth_hz, " Hz", 3)
        )?;
    }
    Ok(())
}

fn write_peaks(f: &mut Formatter<'_>, r: &RunReport) -> fmt::Result {
    writeln!(f, "Peak rate and acceleration (seed 2.2.1, 450 Hz)")?;
    writeln!(f, "  Vmax {}", num(&r.peak_rate_deg_s, " deg/s", 2))?;
    writeln!(f, "  Amax {}", num(&r.peak_acc_deg_s2, " deg/s^2", 1))
}

/// The sizing and the Fig. 24 specification, a line each.
fn write_checks(f: &mut Formatter<'_>, r: &RunReport) -> fmt::Result {
    match &r.sizing {
        Metric::Value(s) => writeln!(
            f,
            "Sizing (seed 4.1): Vmax >= {:.2} deg/s [{}], Amax >= {:.1} deg/s^2 [{}]",
            s.required_rate_deg_s,
            pass(s.rate_pass),
            s.required_acc_deg_s2,
            pass(s.acc_pass)
        )?,
        Metric::Unavailable(r) => writeln!(f, "Sizing (seed 4.1): unavailable ({r})")?,
    }
    match &r.closed_loop_spec {
        Metric::Value(s) => writeln!(
            f,
            "Closed-loop spec (seed Fig. 24, α = {:.4}): gain [{}], phase [{}], worst at {:.3} Hz ({} ratio {:.3}) => {}",
            s.alpha,
            pass(s.gain_pass),
            pass(s.phase_pass),
            s.worst_freq_hz,
            s.worst_criterion,
            s.worst_ratio,
            pass(s.pass)
        ),
        Metric::Unavailable(r) => writeln!(f, "Closed-loop spec (seed Fig. 24): unavailable ({r})"),
    }
}

fn write_stiction(f: &mut Formatter<'_>, stiction: &Metric<StictionReport>) -> fmt::Result {
    let s = match stiction {
        Metric::Unavailable(r) => return writeln!(f, "Stiction: unavailable ({r})"),
        Metric::Value(s) => s,
    };
    writeln!(
        f,
        "Stiction (seed 2.1.1): index {}",
        num(&s.stiction_index_pct, " %", 2)
    )?;
    for d in &s.dwells {
        writeln!(
            f,
            "  dwell {:.3} s, {:.3} Hz, {:.3} deg: stuck {:.1} %, breakaway demand rate {}",
            d.t_start_s,
            d.freq_hz,
            d.amplitude_deg,
            100.0 * d.stuck_time_fraction,
            num(&d.breakaway_demand_rate_deg_s, " deg/s", 3)
        )?;
    }
    for d in &s.inner_loop {
        writeln!(
            f,
            "  inner loop {:.3} s, {:.3} Hz, {}: coherence {}",
            d.t_start_s,
            d.freq_hz,
            num(&d.amplitude_bar, " bar", 3),
            num(&d.coherence, "", 3)
        )?;
    }
    Ok(())
}

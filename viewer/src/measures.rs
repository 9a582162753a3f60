//! The seed's measures of one run in the recording: a markdown document
//! (steps with pass/fail, the frequency response with the Eq. 1 delay, the
//! Eq. 2 limit and the Fig. 24 check, peak rate and acceleration,
//! stiction), a log line at each step on the time axis, and the Bode plot
//! ([`crate::bode`]).

use fmscope_analysis::measures::frf::{FrequencyResponse, eq2_max_bandwidth_hz};
use fmscope_analysis::measures::report::RunReport;
use fmscope_analysis::metric::Metric;
use rerun::{RecordingStream, TextDocument, TextLog, TextLogLevel, TimeColumn};

use crate::TIMELINE;
use crate::error::Result;
use crate::paths;
use crate::scene::{RunScene, Scene, fmt_metric};

fn pass(m: &Metric<bool>) -> &'static str {
    match m {
        Metric::Value(true) => "pass",
        Metric::Value(false) => "**FAIL**",
        Metric::Unavailable(_) => "n/a",
    }
}

/// The frequency responses to draw: one per excitation amplitude, or the
/// run's single response.
pub(crate) fn responses(rep: &RunReport) -> Vec<&FrequencyResponse> {
    if rep.amplitude_dependence.is_empty() {
        rep.frequency_response.value().into_iter().collect()
    } else {
        rep.amplitude_dependence
            .iter()
            .map(|a| &a.response)
            .collect()
    }
}

/// The Eq. 2 limit for amplitude `a`: from this run's own peak-rate step,
/// else from the largest Amax of the scene's runs (named).
pub(crate) fn eq2(scene: &Scene, rep: &RunReport, amplitude_deg: f64) -> Metric<(f64, String)> {
    let (amax, from) = match (rep.peak_acc_deg_s2.get(), &scene.peak_acc) {
        (Some(a), _) => (a, "this run".to_string()),
        (None, Some((a, run))) => (*a, run.clone()),
        (None, None) => {
            return Metric::unavailable(
                "needs the peak acceleration Amax of a large step (seed 2.2.1); no run has one",
            );
        }
    };
    match eq2_max_bandwidth_hz(amax, amplitude_deg) {
        Ok(f) => Metric::Value((f, format!("Amax {amax:.0} deg/s² from {from}"))),
        Err(e) => Metric::unavailable(e.to_string()),
    }
}

/// The measures document of one run.
pub(crate) fn markdown(scene: &Scene, r: &RunScene, rep: &RunReport) -> String {
    let mut s = format!("# Measures of {}\n\n", r.data.name);
    steps_section(&mut s, rep);
    frequency_response_section(&mut s, scene, rep);
    dwells_section(&mut s, rep);
    fig24_section(&mut s, scene, rep);
    peak_section(&mut s, rep);
    stiction_section(&mut s, rep);
    for w in &rep.warnings {
        s.push_str(&format!("- warning: {w}\n"));
    }
    s
}

/// The steps with their rise, overshoot, settling and steady-state error,
/// each check passed or failed.
fn steps_section(s: &mut String, rep: &RunReport) {
    s.push_str(
        "## Steps (seed 2.2.2: overshoot < 10 %, steady-state error < 10 % of the step)\n\n",
    );
    match &rep.steps {
        Metric::Unavailable(why) => s.push_str(&format!("Unavailable: {why}.\n\n")),
        Metric::Value(steps) if steps.is_empty() => s.push_str("No step in this run.\n\n"),
        Metric::Value(steps) => {
            s.push_str("| at [s] | step [deg] | rise 10–90 % [ms] | overshoot [%] | | settling ±1 % [ms] | ss error [deg] | |\n|---|---|---|---|---|---|---|---|\n");
            for st in steps {
                let m = &st.metrics;
                s.push_str(&format!(
                    "| {:.3} | {:+.3} | {} | {} | {} | {} | {} | {} |\n",
                    m.t_start_s,
                    m.amplitude_deg,
                    fmt_metric(&m.rise_time_s, |v| format!("{:.2}", v * 1e3)),
                    fmt_metric(&m.overshoot_pct, |v| format!("{v:.2}")),
                    pass(&st.overshoot_pass),
                    fmt_metric(&m.settling_time_s, |v| format!("{:.1}", v * 1e3)),
                    fmt_metric(&m.steady_state_error_deg, |v| format!("{v:+.4}")),
                    pass(&st.steady_state_error_pass),
                ));
            }
            s.push('\n');
        }
    }
}

/// One subsection per excitation amplitude, or why there is none.
fn frequency_response_section(s: &mut String, scene: &Scene, rep: &RunReport) {
    s.push_str("## Closed-loop frequency response (seed 2.2.3)\n\n");
    let rs = responses(rep);
    if rs.is_empty() {
        s.push_str(&format!(
            "Unavailable: {}.\n\n",
            rep.frequency_response
                .reason()
                .unwrap_or("no sweep or dwell")
        ));
    }
    for fr in &rs {
        response_heading(s, scene, rep, fr);
        response_points(s, fr);
    }
}

/// A response's heading and its bandwidth, resonance, gain and Eq. 2 limit.
fn response_heading(s: &mut String, scene: &Scene, rep: &RunReport, fr: &FrequencyResponse) {
    s.push_str(&format!(
        "### {:.3}° ({}, {} points)\n\nbandwidth (gain 0.707) {}, resonance peak {} at {}, low-frequency gain {}; Eq. 2 limit {}\n\n",
        fr.amplitude_deg,
        fr.estimator,
        fr.points.len(),
        fmt_metric(&fr.bandwidth_hz, |v| format!("**{v:.2} Hz**")),
        fmt_metric(&fr.resonance_peak, |v| format!("{v:.3}")),
        fmt_metric(&fr.resonance_freq_hz, |v| format!("{v:.2} Hz")),
        fmt_metric(&fr.low_frequency_gain, |v| format!("{v:.4}")),
        match eq2(scene, rep, fr.amplitude_deg) {
            Metric::Value((f, from)) => format!("**{f:.2} Hz** ({from})"),
            Metric::Unavailable(why) => format!("n/a ({why})"),
        }
    ));
}

/// A response's points as a table when few, else their count and the
/// Eq. 1 delay at the lowest trusted point.
fn response_points(s: &mut String, fr: &FrequencyResponse) {
    if fr.points.len() <= 60 {
        s.push_str("| f [Hz] | gain | phase [deg] | delay Eq. 1 [ms] | coherence |\n|---|---|---|---|---|\n");
        for p in &fr.points {
            s.push_str(&format!(
                "| {:.2} | {} | {} | {} | {} |\n",
                p.freq_hz,
                fmt_metric(&p.gain, |v| format!("{v:.4}")),
                fmt_metric(&p.phase_deg, |v| format!("{v:.2}")),
                fmt_metric(&p.delay_s, |v| format!("{:.3}", v * 1e3)),
                fmt_metric(&p.coherence, |v| format!("{v:.3}")),
            ));
        }
        s.push('\n');
    } else {
        s.push_str(&format!(
            "{} points (the Bode plot has them all); Eq. 1 delay at the lowest trusted point: {}\n\n",
            fr.points.len(),
            fr.points
                .iter()
                .find_map(|p| p.delay_s.get().map(|d| format!("{:.3} ms at {:.2} Hz", d * 1e3, p.freq_hz)))
                .unwrap_or_else(|| "n/a".into())
        ));
    }
}

/// The sine dwells' gain, phase and Eq. 1 delay, when there are any.
fn dwells_section(s: &mut String, rep: &RunReport) {
    if !rep.dwells.is_empty() {
        s.push_str("### Sine dwells (Eq. 1 delay: Td = −φ / (360 f))\n\n| f [Hz] | amplitude [deg] | gain | phase [deg] | delay [ms] |\n|---|---|---|---|---|\n");
        for d in &rep.dwells {
            s.push_str(&format!(
                "| {:.2} | {:.3} | {:.4} | {:.2} | {:.3} |\n",
                d.point.freq_hz,
                d.point.demand_amplitude_deg,
                d.point.gain,
                d.point.phase_deg,
                d.point.delay_s * 1e3
            ));
        }
        s.push('\n');
    }
}

/// The Fig. 24 check and, when ε and Δε were assumed, what was assumed.
fn fig24_section(s: &mut String, scene: &Scene, rep: &RunReport) {
    s.push_str("## Fig. 24 specification\n\n");
    let spec = scene.options.report.spec;
    match (&rep.closed_loop_spec, spec) {
        (Metric::Value(c), _) => s.push_str(&format!(
            "|H| within 1 ± α (α = {:.3}) below fb/2 = {:.2} Hz: {}; phase lag < 90° below fb: {}; worst at {:.2} Hz ({} ratio {:.2}) ⇒ {}\n\n",
            c.alpha,
            0.5 * c.bandwidth_hz,
            if c.gain_pass { "pass" } else { "**FAIL**" },
            if c.phase_pass { "pass" } else { "**FAIL**" },
            c.worst_freq_hz,
            c.worst_criterion,
            c.worst_ratio,
            if c.pass { "**pass**" } else { "**FAIL**" }
        )),
        (Metric::Unavailable(why), _) => s.push_str(&format!("Unavailable: {why}.\n\n")),
    }
    if let Some(sp) = spec
        && scene.options.spec_assumed
    {
        s.push_str(&format!(
            "ε = {} and Δε = {} are assumed (70 % of ε, the middle of the seed's 60–80 %); give the table's own with `--epsilon E --margin M`.\n\n",
            sp.max_orientation_error, sp.error_margin
        ));
    }
}

/// The peak rate and acceleration.
fn peak_section(s: &mut String, rep: &RunReport) {
    s.push_str(&format!(
        "## Peak rate and acceleration (seed 2.2.1)\n\nVmax {}, Amax {}\n\n",
        fmt_metric(&rep.peak_rate_deg_s, |v| format!("{v:.1} deg/s")),
        fmt_metric(&rep.peak_acc_deg_s2, |v| format!("{v:.0} deg/s²"))
    ));
}

/// The stiction index and each dwell's and inner-loop test's findings.
fn stiction_section(s: &mut String, rep: &RunReport) {
    if let Metric::Value(st) = &rep.stiction {
        s.push_str(&format!(
            "## Stiction (seed 2.1.1)\n\nindex {}\n\n",
            fmt_metric(&st.stiction_index_pct, |v| format!("{v:.1} %"))
        ));
        for d in &st.dwells {
            s.push_str(&format!(
                "- dwell at {:.2} s, {:.2} Hz, {:.3}°: stuck {:.1} % of the moving demand, breakaway at {}\n",
                d.t_start_s,
                d.freq_hz,
                d.amplitude_deg,
                100.0 * d.stuck_time_fraction,
                fmt_metric(&d.breakaway_demand_rate_deg_s, |v| format!("{v:.2} deg/s"))
            ));
        }
        for d in &st.inner_loop {
            s.push_str(&format!(
                "- inner loop at {:.2} s, {:.2} Hz: Δp coherence {}\n",
                d.t_start_s,
                d.freq_hz,
                fmt_metric(&d.coherence, |v| format!("{v:.3}"))
            ));
        }
        s.push('\n');
    }
}

/// Writes the measures of run `r`: the document, the step lines and the
/// Bode plot.
pub(crate) fn record(
    rec: &RecordingStream,
    scene: &Scene,
    r: &RunScene,
    rep: &RunReport,
) -> Result<()> {
    let root = paths::run_root(&r.key);
    rec.log_static(
        format!("{root}/measures"),
        &TextDocument::from_markdown(markdown(scene, r, rep)),
    )?;
    if let Metric::Value(steps) = &rep.steps
        && !steps.is_empty()
    {
        let lines: Vec<(f64, String, bool)> = steps
            .iter()
            .map(|st| {
                let m = &st.metrics;
                let ok = matches!(st.overshoot_pass, Metric::Value(true))
                    && matches!(st.steady_state_error_pass, Metric::Value(true));
                (
                    m.t_start_s,
                    format!(
                        "step {:+.2}°: rise {}, overshoot {} [{}], settling {}, ss error {} [{}]",
                        m.amplitude_deg,
                        fmt_metric(&m.rise_time_s, |v| format!("{:.1} ms", v * 1e3)),
                        fmt_metric(&m.overshoot_pct, |v| format!("{v:.2} %")),
                        pass(&st.overshoot_pass).trim_matches('*'),
                        fmt_metric(&m.settling_time_s, |v| format!("{:.0} ms", v * 1e3)),
                        fmt_metric(&m.steady_state_error_deg, |v| format!("{v:+.4}°")),
                        pass(&st.steady_state_error_pass).trim_matches('*'),
                    ),
                    ok,
                )
            })
            .collect();
        rec.send_columns(
            format!("{root}/steps"),
            [TimeColumn::new_duration_secs(
                TIMELINE,
                lines.iter().map(|l| l.0),
            )],
            TextLog::update_fields()
                .with_many_text(lines.iter().map(|l| l.1.clone()))
                .with_many_level(lines.iter().map(|l| {
                    if l.2 {
                        TextLogLevel::INFO
                    } else {
                        TextLogLevel::WARN
                    }
                }))
                .columns_of_unit_batches()?,
        )?;
    }
    crate::bode::record(rec, scene, r, rep)
}

//! `fmscope demo`: the whole story on the embedded defaults. For now: the
//! seed's standard test set on the default simulated axis with its metrics,
//! the four controller structures side by side, and valve stiction with and
//! without dither.

use fmscope_analysis::sine::dwell_response;
use fmscope_analysis::step::{StepOptions, step_metrics};
use fmscope_plant::{Model, Procedure, RunOptions, Simulation, Trace};

#[derive(clap::Args, Debug)]
pub struct Args {}

fn run_test(model: &Model, test: &str, duration_s: f64) -> anyhow::Result<Trace> {
    let p = Procedure::parse(test)?;
    let opts = RunOptions {
        duration_s: Some(duration_s),
        ..Default::default()
    };
    Ok(Simulation::new(model, &p, opts)?.run()?)
}

fn col<'a>(tr: &'a Trace, name: &str) -> &'a [f64] {
    tr.column(name)
        .expect("the simulated axis logs every signal")
}

/// Step metrics of the step at 0.1 s of a `step` run, as printable cells.
fn step_row(tr: &Trace) -> anyhow::Result<[String; 4]> {
    let t = col(tr, "t");
    let i0 = t.partition_point(|&x| x < fmscope_plant::procedure::STEP_TIME_S);
    let (pos, d) = (col(tr, "pos"), col(tr, "demand_pos"));
    let m = step_metrics(
        &t[i0..],
        &pos[i0..],
        pos[i0 - 1],
        d[i0 - 1],
        d[d.len() - 1],
        &StepOptions::default(),
    )?;
    let ms = |x: Option<&f64>| x.map_or("n/a".into(), |v| format!("{:.1}", v * 1e3));
    let os = m.overshoot_pct.value().copied();
    let sse = m.steady_state_error_deg.value().copied();
    let pass =
        os.is_some_and(|o| o < 10.0) && sse.is_some_and(|e| e.abs() < 0.1 * m.amplitude_deg.abs());
    Ok([
        ms(m.rise_time_s.value()),
        os.map_or("n/a".into(), |o| format!("{o:.2}")),
        ms(m.settling_time_s.value()),
        format!(
            "{}  {}",
            sse.map_or("n/a".into(), |e| format!("{e:+.4}")),
            if pass { "pass" } else { "FAIL" }
        ),
    ])
}

pub fn run(_: Args) -> anyhow::Result<()> {
    let model = Model::default_axis();
    println!("fmscope demo: the seed's standard tests on the default simulated axis");
    println!(
        "  structure {}, effects: {}, controller {} Hz\n",
        model.controller.structure.name(),
        model
            .effects
            .iter()
            .map(|e| e.name())
            .collect::<Vec<_>>()
            .join(", "),
        model.controller.rate_hz
    );

    println!(
        "Step response (seed 2.2.2: rise 10-90 %, settling into +-1 %; pass = overshoot < 10 %, |ss error| < 10 %)"
    );
    println!(
        "  {:>6} {:>10} {:>14} {:>13} {:>16}",
        "step", "rise [ms]", "overshoot [%]", "settle [ms]", "ss error [deg]"
    );
    for amp in [1, 10, 20, 30] {
        let tr = run_test(&model, &format!("step {amp}"), 1.5)?;
        let r = step_row(&tr)?;
        println!(
            "  {:>5}° {:>10} {:>14} {:>13} {:>16}",
            amp, r[0], r[1], r[2], r[3]
        );
    }

    println!("\nClosed-loop frequency response, 1° sine dwells (seed 2.2.3; delay by Eq. 1)");
    println!(
        "  {:>8} {:>7} {:>11} {:>10}",
        "f [Hz]", "gain", "phase [°]", "delay [ms]"
    );
    for f in [1.0, 2.0, 5.0, 10.0, 15.0, 20.0, 30.0, 40.0, 60.0] {
        let periods = 6.0_f64;
        let settle = 0.3;
        let tr = run_test(&model, &format!("sine {f} 1"), settle + periods / f)?;
        let t = col(&tr, "t");
        let i = t.partition_point(|&x| x < settle);
        let p = dwell_response(
            &t[i..],
            &col(&tr, "demand_pos")[i..],
            &col(&tr, "pos")[i..],
            f,
        )?;
        println!(
            "  {:>8.1} {:>7.3} {:>11.1} {:>10.2}",
            f,
            p.gain,
            p.phase_deg,
            p.delay_s * 1e3
        );
    }

    println!("\nThe four controller structures on a 1° step (seed 4.3, Fig. 35 and 38)");
    println!(
        "  {:>22} {:>10} {:>14} {:>13}",
        "structure", "rise [ms]", "overshoot [%]", "settle [ms]"
    );
    for s in fmscope_plant::STRUCTURE_NAMES {
        let m = Model::default_with(s, &["orifice_nonlinearity"])?;
        let r = step_row(&run_test(&m, "step 1", 1.5)?)?;
        println!("  {:>22} {:>10} {:>14} {:>13}", s, r[0], r[1], r[2]);
    }

    println!("\nValve stiction (seed 2.1.1, Fig. 5 and 29): 1 Hz 0.1° sine, displacement_pressure");
    let mut m = Model::default_with(
        "displacement_pressure",
        &["orifice_nonlinearity", "valve_stiction"],
    )?;
    for (label, dither_v) in [("no dither", 0.0), ("dither 350 Hz 0.2 V", 0.2)] {
        m.controller.dither_amp_v = dither_v;
        let tr = run_test(&m, "sine 1 0.1", 4.0)?;
        let (p, d) = (col(&tr, "pos"), col(&tr, "demand_pos"));
        let from = 4000;
        let rms = (p[from..]
            .iter()
            .zip(&d[from..])
            .map(|(a, b)| (a - b).powi(2))
            .sum::<f64>()
            / (p.len() - from) as f64)
            .sqrt();
        println!("  {label:>22}: rms tracking error {:.4}°", rms);
    }
    Ok(())
}

use fmscope_plant::*;
fn stepinfo(t: &[f64], y: &[f64], amp: f64, t0: f64) -> (f64, f64, f64, f64) {
    let fin = y[y.len() - 1];
    let i0 = t.iter().position(|&x| x >= t0).unwrap();
    let r10 = t[(i0..y.len()).find(|&i| (y[i] / fin) >= 0.1).unwrap_or(i0)];
    let r90 = t[(i0..y.len()).find(|&i| (y[i] / fin) >= 0.9).unwrap_or(i0)];
    let peak = y[i0..].iter().cloned().fold(f64::MIN, f64::max);
    let os = 100.0 * (peak - fin) / fin;
    let mut ts = t0;
    for i in i0..y.len() {
        if (y[i] - fin).abs() > 0.01 * amp.abs() {
            ts = t[i];
        }
    }
    (r90 - r10, os, ts - t0, fin)
}
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let s = args[1].as_str();
    let effects: Vec<String> = args[2]
        .split(',')
        .filter(|x| !x.is_empty())
        .map(String::from)
        .collect();
    let sets: Vec<(String, String)> = args
        .iter()
        .skip(3)
        .filter_map(|a| {
            a.split_once('=')
                .map(|(a, b)| (a.to_string(), b.to_string()))
        })
        .collect();
    for amp in [1.0, 10.0, 20.0, 30.0] {
        let m0 = Model::default_with(s, &[]).unwrap();
        let m = Model::from_toml_with(&m0.to_toml(), &sets, &effects).unwrap();
        let tr = Simulation::new(
            &m,
            &Procedure::parse(&format!("step {amp}")).unwrap(),
            RunOptions {
                duration_s: Some(1.5),
                ..Default::default()
            },
        )
        .unwrap()
        .run()
        .unwrap();
        let (tr_, os, ts, fin) =
            stepinfo(tr.column("t").unwrap(), tr.column("pos").unwrap(), amp, 0.1);
        let drive = tr
            .column("drive")
            .unwrap()
            .iter()
            .cloned()
            .fold(0.0f64, |a, b| a.max(b.abs()));
        println!(
            "{s:22} {amp:5} rise {:7.4} os {:6.2}% settle {:7.4} final {:8.4} maxdrive {:5.2}",
            tr_, os, ts, fin, drive
        );
    }
}

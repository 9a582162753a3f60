//! A real browser: the rerun web viewer of the pip package, bound to
//! 127.0.0.1, opened in headless Chromium (software rasteriser), draws
//! the recording; the screenshot's plot areas are checked not to be blank.
//!
//! `FMSCOPE_UPDATE_SCREENSHOT=1` copies the screenshots to `docs/img/`
//! (the README's pictures).

use std::net::TcpStream;
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use fmscope_plant::Model;
use fmscope_viewer::{ModelInput, Scene, SceneOptions, Sink, Tab};

use crate::support::{free_port, rerun_bin, run, sticky};

/// Ends the viewer's whole process group when the test ends, however.
struct Group(Child);

impl Drop for Group {
    fn drop(&mut self) {
        // SAFETY: signalling the process group this test started.
        unsafe {
            libc::kill(-(self.0.id() as i32), libc::SIGKILL);
        }
        let _ = self.0.wait();
    }
}

fn wait_for_port(port: u16, within: Duration) -> bool {
    let t0 = Instant::now();
    while t0.elapsed() < within {
        if TcpStream::connect_timeout(
            &format!("127.0.0.1:{port}").parse().unwrap(),
            Duration::from_millis(200),
        )
        .is_ok()
        {
            return true;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    false
}

/// RGB pixels of a PNG.
fn decode(path: &Path) -> (usize, usize, Vec<[u8; 3]>) {
    let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut r = dec.read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size().unwrap()];
    let info = r.next_frame(&mut buf).unwrap();
    let ch = info.color_type.samples();
    assert_eq!(info.bit_depth, png::BitDepth::Eight);
    let px = buf[..info.buffer_size()]
        .chunks(ch)
        .map(|p| [p[0], p[1], p[2]])
        .collect();
    (info.width as usize, info.height as usize, px)
}

fn near(a: [u8; 3], b: [u8; 3], tol: i32) -> bool {
    a.iter()
        .zip(b)
        .all(|(x, y)| (*x as i32 - y as i32).abs() <= tol)
}

/// Viewport of the screenshots.
const W: usize = 1600;
const H: usize = 1000;
/// The two models' colours (`scene::MODEL_COLORS`); the first is also the
/// first excitation amplitude's in the Bode plot.
const BLUE: [u8; 3] = [66, 146, 245];
const ORANGE: [u8; 3] = [255, 150, 30];
/// The Fig. 24 band's colour (`bode::SPEC`).
const GREEN: [u8; 3] = [90, 200, 120];

/// Bands of rows, within columns `x0..x1` (fractions of the width), holding
/// pixels of `colours` (within 40 per channel: anti-aliased lines), merged
/// over gaps under 12 rows (a plot's own grid and legend gaps): (first
/// row, last row, pixels of each colour).
fn areas(shot: &Path, x0: f64, x1: f64, colours: &[[u8; 3]]) -> Vec<(usize, usize, Vec<usize>)> {
    let (w, h, px) = decode(shot);
    let (a, b) = ((x0 * w as f64) as usize, (x1 * w as f64) as usize);
    let mut out: Vec<(usize, usize, Vec<usize>)> = Vec::new();
    for y in 0..h {
        let row = &px[y * w + a..y * w + b];
        let n: Vec<usize> = colours
            .iter()
            .map(|c| row.iter().filter(|p| near(**p, *c, 40)).count())
            .collect();
        if n.iter().sum::<usize>() == 0 {
            continue;
        }
        match out.last_mut() {
            Some(r) if y - r.1 < 12 => {
                r.1 = y;
                r.2.iter_mut().zip(&n).for_each(|(s, k)| *s += k);
            }
            _ => out.push((y, y, n)),
        }
    }
    out
}

/// Plot areas at least 30 rows tall with at least `min` pixels of every
/// colour.
fn drawn(areas: &[(usize, usize, Vec<usize>)], min: usize) -> usize {
    areas
        .iter()
        .filter(|a| a.1 - a.0 >= 30 && a.2.iter().all(|n| *n >= min))
        .count()
}

/// Writes `scene`, serves it with the rerun web viewer on 127.0.0.1 and
/// screenshots it in headless Chromium every 2 s until `done` accepts
/// three screenshots in a row or 4 minutes have passed (the software
/// rasteriser on two busy cores is slow: docs/measurements.md). Returns
/// whether `done` accepted it; the last screenshot is in `shot`, and in
/// `docs/img/<name>` with `FMSCOPE_UPDATE_SCREENSHOT`.
fn capture(scene: &Scene, shot: &Path, name: &str, done: impl Fn(&Path) -> bool) -> bool {
    let chromium = ["chromium", "chromium-browser"]
        .into_iter()
        .find(|c| {
            Command::new(c)
                .arg("--version")
                .output()
                .is_ok_and(|o| o.status.success())
        })
        .expect("chromium is not installed: run scripts/setup");
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("shown.rrd");
    let sink = Sink::Save(rrd.clone());
    let rec = fmscope_viewer::open_scene(&sink, &scene).unwrap();
    scene.record(&rec).unwrap();
    fmscope_viewer::finish(&rec, &sink).unwrap();
    drop(rec);
    let (grpc, web) = (free_port(), free_port());
    let viewer = Group(
        Command::new(rerun_bin())
            .arg(&rrd)
            .args(["--web-viewer", "--bind", "127.0.0.1"])
            .args([
                "--port",
                &grpc.to_string(),
                "--web-viewer-port",
                &web.to_string(),
            ])
            .env("RERUN_ANALYTICS", "0")
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .process_group(0)
            .spawn()
            .expect("rerun binary"),
    );
    assert!(
        wait_for_port(web, Duration::from_secs(60)),
        "web viewer did not start"
    );
    assert!(
        wait_for_port(grpc, Duration::from_secs(30)),
        "gRPC server did not start"
    );
    let url =
        format!("http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy");
    let mut driver = Command::new("python3")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/py/screenshot.py"
        ))
        .arg(chromium)
        .arg(&url)
        .arg(shot)
        .args([W.to_string(), H.to_string()])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("python3");
    let mut to = driver.stdin.take().unwrap();
    let mut from = std::io::BufReader::new(driver.stdout.take().unwrap());
    let started = Instant::now();
    let mut accepted = false;
    // Once drawn, two more captures (4 s) so that the data still streaming
    // in is drawn too; the last one must still pass.
    let mut settle = 2;
    loop {
        use std::io::{BufRead, Write};
        let mut line = String::new();
        if from.read_line(&mut line).unwrap() == 0 {
            break;
        }
        let was = accepted;
        accepted = done(shot);
        eprintln!("{name}: {}, drawn: {accepted}", line.trim());
        if was && accepted {
            settle -= 1;
        }
        let stop = (accepted && settle == 0) || started.elapsed() > Duration::from_secs(240);
        writeln!(to, "{}", if stop { "done" } else { "again" }).unwrap();
        if stop {
            break;
        }
    }
    drop(to);
    let _ = driver.wait();
    drop(viewer);
    assert!(shot.exists(), "the screenshot driver captured nothing");
    if std::env::var_os("FMSCOPE_UPDATE_SCREENSHOT").is_some() {
        let to = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../docs/img")
            .join(name);
        std::fs::create_dir_all(to.parent().unwrap()).unwrap();
        std::fs::copy(shot, &to).unwrap();
    }
    accepted
}

/// The valve tab of a sticky table's sine with the clean and the sticky
/// model: the measurement and both models overlaid, and their residuals,
/// each a plot area with both models' colours in it (the plot column is
/// the left 62 % of the window, the documents sit right of it).
#[test]
fn val_browser_web_viewer_draws_the_measurement_and_both_models() {
    let runs = vec![run(&sticky(), "sine 1 3", "sine 1 3", 3.0)];
    let models = [
        ModelInput::new("baseline", Model::default_axis()),
        ModelInput::new("with_valve_stiction", sticky()),
    ];
    let opts = SceneOptions {
        first_tab: Some(Tab::Subsystem(
            fmscope_analysis::checking::fit::Subsystem::Valve,
        )),
        ..Default::default()
    };
    let scene = Scene::compute(&runs, &models, &opts);
    let dir = tempfile::tempdir().unwrap();
    let shot = dir.path().join("shot.png");
    // 100 pixels of each model: a blank plot, the loading or the welcome
    // screen have none; two areas: the overlay and the residuals.
    let judge = |p: &Path| drawn(&areas(p, 0.0, 0.62, &[BLUE, ORANGE]), 100) >= 2;
    let ok = capture(&scene, &shot, "viewer-valve.png", judge);
    assert!(
        ok,
        "the plots stayed blank: {:?}",
        areas(&shot, 0.0, 0.62, &[BLUE, ORANGE])
    );
}

/// The measures tab of a 0.5–60 Hz sweep (with a peak-rate step for the
/// Eq. 2 limit): the gain and the phase plots (the right 60 % of the
/// window) each draw the response, and the Fig. 24 band is drawn.
#[test]
fn val_browser_bode_plot_draws_the_response_and_the_fig24_band() {
    let table = Model::default_axis();
    let runs = vec![
        run(&table, "chirp.mcap", "chirp 0.5 60 1 15", 15.0),
        run(&table, "peak.mcap", "peak-rate", 1.0),
    ];
    let opts = SceneOptions {
        first_tab: Some(Tab::Measures),
        ..Default::default()
    };
    let scene = Scene::compute(&runs, &[], &opts);
    let dir = tempfile::tempdir().unwrap();
    let shot = dir.path().join("shot.png");
    // The response in two plot areas (gain, phase), and the band's green
    // in both (the 1 ± α lines and the 90° line sit apart from the curves).
    let judge = |p: &Path| {
        let green: usize = areas(p, 0.4, 1.0, &[GREEN]).iter().map(|a| a.2[0]).sum();
        drawn(&areas(p, 0.4, 1.0, &[BLUE]), 50) >= 2 && green >= 200
    };
    let ok = capture(&scene, &shot, "viewer-bode.png", judge);
    assert!(
        ok,
        "the Bode plot stayed blank: {:?}",
        areas(&shot, 0.4, 1.0, &[BLUE, GREEN])
    );
}

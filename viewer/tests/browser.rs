//! A real browser: the rerun web viewer of the pip package, bound to
//! 127.0.0.1, opened in headless Chromium (software rasteriser), draws
//! the recording; the screenshot's plot areas are checked not to be blank.
//!
//! `FMSCOPE_UPDATE_SCREENSHOT=1` copies the screenshot to
//! `docs/img/viewer-valve.png` (the README's picture).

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
/// The two models' colours (`scene::MODEL_COLORS`).
const BLUE: [u8; 3] = [66, 146, 245];
const ORANGE: [u8; 3] = [255, 150, 30];

/// What a screenshot shows: the plot areas holding the models' colours.
#[derive(Debug)]
struct Verdict {
    /// Bands of rows of the plot column with model colour in them:
    /// (first row, last row, baseline pixels, with_valve_stiction pixels).
    areas: Vec<(usize, usize, usize, usize)>,
}

impl Verdict {
    /// At least two separate plot areas (measured and models overlaid; the
    /// residuals) each drawing both models: 100 pixels of each colour,
    /// where a blank plot, the loading or the welcome screen have none.
    fn drawn(&self) -> bool {
        self.areas
            .iter()
            .filter(|a| a.1 - a.0 >= 30 && a.2 >= 100 && a.3 >= 100)
            .count()
            >= 2
    }
}

/// Finds the plot areas of the left 62 % of the window (the plot column;
/// the documents sit right of it): rows with the models' colours, merged
/// over gaps under 12 rows (a plot's own grid and legend gaps), split by
/// the views' title bars.
fn judge(shot: &Path) -> Verdict {
    let (w, h, px) = decode(shot);
    let x1 = w * 62 / 100;
    let rows: Vec<(usize, usize)> = (0..h)
        .map(|y| {
            let row = &px[y * w..y * w + x1];
            (
                row.iter().filter(|p| near(**p, BLUE, 40)).count(),
                row.iter().filter(|p| near(**p, ORANGE, 40)).count(),
            )
        })
        .collect();
    let mut areas: Vec<(usize, usize, usize, usize)> = Vec::new();
    for (y, (b, o)) in rows.iter().enumerate() {
        if b + o == 0 {
            continue;
        }
        match areas.last_mut() {
            Some(a) if y - a.1 < 12 => {
                a.1 = y;
                a.2 += b;
                a.3 += o;
            }
            _ => areas.push((y, y, *b, *o)),
        }
    }
    Verdict { areas }
}

#[test]
fn val_browser_web_viewer_draws_the_measurement_and_both_models() {
    let chromium = ["chromium", "chromium-browser"]
        .into_iter()
        .find(|c| {
            Command::new(c)
                .arg("--version")
                .output()
                .is_ok_and(|o| o.status.success())
        })
        .expect("chromium is not installed: run scripts/setup");
    // The sticky valve on a 1 Hz sine: the clean model misses the stick-slip.
    let runs = vec![run(&sticky(), "sine 1 3", "sine 1 3", 3.0)];
    let models = [
        ModelInput::new("baseline", Model::default_axis()),
        ModelInput::new("with_valve_stiction", sticky()),
    ];
    let opts = SceneOptions {
        first_tab: Some(Tab::Subsystem(fmscope_analysis::fit::Subsystem::Valve)),
        ..Default::default()
    };
    let scene = Scene::compute(&runs, &models, &opts);
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("valve.rrd");
    let sink = Sink::Save(rrd.clone());
    let rec = fmscope_viewer::open("fmscope", &sink, Some(scene.blueprint())).unwrap();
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
    let shot = dir.path().join("shot.png");
    let url =
        format!("http://127.0.0.1:{web}/?url=rerun%2Bhttp%3A%2F%2F127.0.0.1%3A{grpc}%2Fproxy");
    // Capture every 2 s until both models are drawn (or 4 minutes: the
    // software rasteriser on two busy cores takes 10–60 s).
    let mut driver = Command::new("python3")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/py/screenshot.py"
        ))
        .arg(chromium)
        .arg(&url)
        .arg(&shot)
        .args([W.to_string(), H.to_string()])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("python3");
    let mut to = driver.stdin.take().unwrap();
    let mut from = std::io::BufReader::new(driver.stdout.take().unwrap());
    let started = Instant::now();
    let mut verdict = None;
    loop {
        let mut line = String::new();
        use std::io::{BufRead, Write};
        if from.read_line(&mut line).unwrap() == 0 {
            break;
        }
        let v = judge(&shot);
        let done = v.drawn() || started.elapsed() > Duration::from_secs(240);
        eprintln!("{} -> {v:?}", line.trim());
        verdict = Some(v);
        writeln!(to, "{}", if done { "done" } else { "again" }).unwrap();
        if done {
            break;
        }
    }
    drop(to);
    let _ = driver.wait();
    drop(viewer);
    if std::env::var_os("FMSCOPE_UPDATE_SCREENSHOT").is_some() {
        let to = Path::new(env!("CARGO_MANIFEST_DIR")).join("../docs/img/viewer-valve.png");
        std::fs::create_dir_all(to.parent().unwrap()).unwrap();
        std::fs::copy(&shot, &to).unwrap();
    }
    let v = verdict.expect("the screenshot driver captured nothing");
    assert!(
        v.drawn(),
        "the plots stayed blank: {v:?} after {:.0} s",
        started.elapsed().as_secs_f64()
    );
}

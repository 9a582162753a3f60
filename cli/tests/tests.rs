//! Integration tests of the `fmscope` binary, one module per topic.

/// A loopback UDP address that nothing listens on yet.
fn free_udp_addr() -> String {
    let port = std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    format!("127.0.0.1:{port}")
}

/// Start `fmscope log` on `addr` writing `out`, with extra arguments; give
/// it time to bind.
fn spawn_logger(addr: &str, out: &std::path::Path, extra: &[&str]) -> std::process::Child {
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_fmscope"))
        .args([
            "log",
            "--listen",
            addr,
            "--out",
            out.to_str().unwrap(),
            "--max-duration-s",
            "60",
        ])
        .args(extra)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_millis(300));
    child
}

/// The official rerun SDK's summary of an .rrd (viewer/tests/py/read_rrd.py).
fn read_rrd(path: &std::path::Path) -> serde_json::Value {
    let out = std::process::Command::new("python3")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../viewer/tests/py/read_rrd.py"
        ))
        .arg(path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

/// `fmscope inspect` and `fmscope log` (the ingest commands).
mod ingest_commands {
    use std::collections::BTreeMap;
    use std::process::Command;

    fn bin() -> Command {
        Command::new(env!("CARGO_BIN_EXE_fmscope"))
    }

    fn small_log(n: usize) -> fmscope_ingest::RunLog {
        let t: Vec<f64> = (0..n).map(|i| i as f64 / 4000.0).collect();
        let d: Vec<f64> = t.iter().map(|t| (10.0 * t).sin()).collect();
        fmscope_ingest::RunLog::from_columns(
            "inner",
            BTreeMap::from([("table".to_string(), "fms-2".to_string())]),
            vec![
                ("t".into(), t),
                ("demand_pos".into(), d.clone()),
                ("pos".into(), d),
                ("spool_pos".into(), vec![0.5; n]),
            ],
        )
        .unwrap()
    }

    #[test]
    fn inv_inspect_json_reports_signals_units_counts_rate_span_meta_warnings() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("run.csv");
        fmscope_ingest::write(&p, &[small_log(4001)]).unwrap();
        // A duplicated last row: one warning.
        let mut text = std::fs::read_to_string(&p).unwrap();
        let last = text.lines().last().unwrap().to_string();
        text.push_str(&last);
        text.push('\n');
        std::fs::write(&p, text).unwrap();
        let out = bin()
            .args(["inspect", p.to_str().unwrap(), "--json"])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let a = &v["axes"][0];
        assert_eq!(a["axis"], "inner");
        assert_eq!(a["rows"], 4001);
        assert_eq!(a["span_s"], 1.0);
        assert_eq!(a["meta"]["table"], "fms-2");
        assert_eq!(a["signals"][1]["name"], "demand_pos");
        assert_eq!(a["signals"][1]["unit"], "deg");
        assert_eq!(a["signals"][3]["name"], "spool_pos");
        assert_eq!(a["signals"][3]["unit"], serde_json::Value::Null);
        assert!((a["sources"][0]["rate_hz"].as_f64().unwrap() - 4000.0).abs() < 1e-6);
        let w = a["warnings"].as_array().unwrap();
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(
            w[0].as_str()
                .unwrap()
                .contains("dropped 1 rows whose time repeats"),
            "{w:?}"
        );
    }

    #[test]
    fn inv_inspect_names_the_missing_axis_and_fails() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("run.mcap");
        fmscope_ingest::write(&p, &[small_log(10)]).unwrap();
        let out = bin()
            .args(["inspect", p.to_str().unwrap(), "--axis", "outer"])
            .output()
            .unwrap();
        assert!(!out.status.success());
        let e = String::from_utf8_lossy(&out.stderr);
        assert!(
            e.contains("run.mcap: axis `outer` is not in the file (axes found: inner)"),
            "{e}"
        );
    }

    #[test]
    fn inv_log_command_captures_what_the_sender_sends() {
        let dir = tempfile::tempdir().unwrap();
        let out_path = dir.path().join("live.mcap");
        let addr = super::free_udp_addr();
        let child = super::spawn_logger(&addr, &out_path, &["--meta", "test=cli"]);
        let log = small_log(4000);
        let opts = fmscope_ingest::live::SenderOptions {
            pace: fmscope_ingest::live::Pace::SamplesPerSec(100_000.0),
            ..Default::default()
        };
        let mut s = fmscope_ingest::live::Sender::connect(
            addr.parse().unwrap(),
            "inner",
            &log.signals(),
            opts,
        )
        .unwrap();
        s.send_log(&log).unwrap();
        assert_eq!(s.finish().unwrap(), 4000);
        let out = child.wait_with_output().unwrap();
        assert!(out.status.success());
        let text = String::from_utf8_lossy(&out.stdout);
        let back = fmscope_ingest::read(&out_path, None).unwrap();
        // Exactly what arrived is in the file, and the command says so.
        assert!(
            text.contains(&format!(
                "samples: {} written, {} missing (sender sent 4000)",
                back.len(),
                4000 - back.len()
            )),
            "{text}"
        );
        assert_eq!(back.meta["test"], "cli");
        let pos = back.column("pos").unwrap();
        for (r, &t) in back.t_s().iter().enumerate() {
            let i = (t * 4000.0).round() as usize;
            assert_eq!(pos[r], log.column("pos").unwrap()[i]);
        }
    }
}

/// `fmscope simulate`, `model`, `metrics`, `fit`, `validate`, `demo`: what a
/// test engineer types.
mod commands {

    use std::process::Command;

    fn fmscope(args: &[&str]) -> (i32, String, String) {
        let out = Command::new(env!("CARGO_BIN_EXE_fmscope"))
            .args(args)
            .output()
            .expect("run fmscope");
        (
            out.status.code().unwrap_or(-1),
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    }

    /// `fmscope mjcf` writes the model's load as MJCF on stdout (text
    /// only), in radians, with the two-inertia resonance as a second body,
    /// and says on stderr what the MuJoCo stepper applies beside it; a bad
    /// option is refused by name.
    #[test]
    fn mjcf_writes_the_load_as_mujoco_xml() {
        let (code, out, err) = fmscope(&[
            "mjcf",
            "--effect",
            "load_friction",
            "--effect",
            "structural_resonance",
            "--stops-deg",
            "90",
        ]);
        assert_eq!(code, 0, "{err}");
        assert!(out.contains(r#"<compiler angle="radian""#), "{out}");
        assert!(out.contains(r#"<joint name="twist""#), "{out}");
        assert!(out.contains(r#"frictionloss="30""#), "{out}");
        assert!(
            out.contains(r#"range="-1.5707963267948966 1.5707963267948966""#),
            "{out}"
        );
        assert!(err.contains("Stribeck"), "{err}");
        let (code, _, err) = fmscope(&["mjcf", "--timestep", "-1"]);
        assert_ne!(code, 0);
        assert!(err.contains("--timestep"), "{err}");
    }

    /// `fmscope mjcf --gimbal G.toml` writes the gimbal file's three
    /// nested hinges with a motor each (MuJoCo compiles it:
    /// mujoco/tests/it/gimbal_loop.rs); a one-axis option beside it is
    /// refused by name, and a gimbal file that is no rigid body by its
    /// field.
    #[cfg(feature = "mujoco")]
    #[test]
    fn mjcf_gimbal_writes_the_three_frames_with_their_motors() {
        let g = concat!(env!("CARGO_MANIFEST_DIR"), "/../mujoco/data/gimbal.toml");
        let (code, out, err) = fmscope(&["mjcf", "--gimbal", g]);
        assert_eq!(code, 0, "{err}");
        for axis in ["outer", "middle", "inner"] {
            assert!(
                out.contains(&format!(r#"<joint name="{axis}" type="hinge""#)),
                "{out}"
            );
            assert!(
                out.contains(&format!(r#"<motor name="{axis}" joint="{axis}""#)),
                "{out}"
            );
        }
        assert_eq!(out.matches("ctrlrange=").count(), 3, "{out}");
        let (code, _, err) = fmscope(&["mjcf", "--gimbal", g, "--effect", "load_friction"]);
        assert_ne!(code, 0);
        assert!(
            err.contains("--effect") && err.contains("--gimbal"),
            "{err}"
        );
        let dir = tempfile::tempdir().unwrap();
        let bad = dir.path().join("bad.toml");
        std::fs::write(
            &bad,
            std::fs::read_to_string(g)
                .unwrap()
                .replace("[1.5, 3.0, 3.0]", "[1.5, 3.0, 9.0]"),
        )
        .unwrap();
        let (code, _, err) = fmscope(&["mjcf", "--gimbal", bad.to_str().unwrap()]);
        assert_ne!(code, 0);
        assert!(err.contains("inner") && err.contains("triangle"), "{err}");
    }

    /// `simulate --mujoco` in a build with MuJoCo (`--features mujoco`):
    /// the load stepped by MuJoCo, named in the log's metadata, and a 1°
    /// step that tracks as the plant's own run (within 1 % of the step:
    /// the two mechanics agree far closer, loop_mode.rs).
    #[cfg(feature = "mujoco")]
    #[test]
    fn simulate_mujoco_steps_the_load_with_mujoco() {
        let dir = tempfile::tempdir().unwrap();
        let mut last = Vec::new();
        for extra in [&["--mujoco"][..], &[]] {
            let path = dir.path().join(format!("run{}.parquet", extra.len()));
            let mut args = vec!["simulate", "--test", "step 1", "--duration", "0.3"];
            args.extend(extra);
            args.extend(["--out", path.to_str().unwrap()]);
            let (code, _, err) = fmscope(&args);
            assert_eq!(code, 0, "{err}");
            let log = fmscope_ingest::read(&path, None).unwrap();
            assert_eq!(
                log.meta
                    .get("load_mechanics")
                    .is_some_and(|m| m.starts_with("MuJoCo 3.17.0")),
                !extra.is_empty(),
                "{:?}",
                log.meta
            );
            last.push(*log.column("pos").unwrap().last().unwrap());
        }
        assert!((last[0] - last[1]).abs() < 0.01, "{last:?}");
    }

    /// `simulate --gimbal G.toml --test "hwil FILE"` (the committed gimbal
    /// and profile, mujoco/data): one MCAP with the three axes, each with
    /// its demand (the profile's Euler angles), the coupling and actuator
    /// torques and the one-axis twin's position; the run prints the
    /// coupling table. The first second is the boost's roll oscillation
    /// (30°/s at 2 Hz, inner axis) and the pitch-over's first 60°/s: each
    /// axis tracks within 0.5° RMS (the pressure_rate axis lags its rate
    /// demand; docs/measurements.md), and up to 0.6 s the inner axis'
    /// demand is the integral of the profile's roll rate.
    #[cfg(feature = "mujoco")]
    #[test]
    fn simulate_gimbal_hwil_writes_three_axes() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("hwil.mcap");
        let data = concat!(env!("CARGO_MANIFEST_DIR"), "/../mujoco/data");
        let (code, _, err) = fmscope(&[
            "simulate",
            "--gimbal",
            &format!("{data}/gimbal.toml"),
            "--test",
            &format!("hwil {data}/hwil/boost_turn_terminal.csv"),
            "--duration",
            "1",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{err}");
        assert!(
            err.contains("| middle |") && err.contains("coupling"),
            "{err}"
        );
        for axis in ["outer", "middle", "inner"] {
            let log = fmscope_ingest::read(&out, Some(axis)).unwrap();
            assert_eq!(log.len(), 4001, "{axis}");
            assert!(log.meta["test"].contains("hwil"), "{:?}", log.meta);
            assert!(log.meta["load_mechanics"].contains(axis), "{:?}", log.meta);
            for c in [
                "coupling_torque_n_m",
                "actuator_torque_n_m",
                "true_pos_one_axis",
            ] {
                assert!(log.column(c).is_some(), "{axis}: no {c}");
            }
            let (p, d) = (
                log.column("true_pos").unwrap(),
                log.column("demand_pos").unwrap(),
            );
            let rms = (p.iter().zip(d).map(|(p, d)| (p - d).powi(2)).sum::<f64>() / p.len() as f64)
                .sqrt();
            let one = log.column("true_pos_one_axis").unwrap();
            let dc = (p.iter().zip(one).map(|(p, d)| (p - d).powi(2)).sum::<f64>()
                / p.len() as f64)
                .sqrt();
            eprintln!(
                "{axis}: RMS error {rms} deg, coupled − one-axis {dc} deg, demand peak {}",
                d.iter().fold(0.0_f64, |m, x| m.max(x.abs()))
            );
            assert!(rms < 0.5, "{axis}: RMS error {rms}");
            if axis == "inner" {
                // Up to 0.6 s only the roll rate p is on, so φ̇ = p: the
                // demand is the running integral of the profile's p (the
                // trapezoid is exact on its linearly interpolated rates).
                let csv = std::fs::read_to_string(format!("{data}/hwil/boost_turn_terminal.csv"))
                    .unwrap();
                let rows: Vec<(f64, f64)> = csv
                    .lines()
                    .filter(|l| !l.starts_with('#') && !l.starts_with('t'))
                    .map(|l| {
                        let f: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
                        (f[0], f[1])
                    })
                    .take_while(|(t, _)| *t <= 0.6)
                    .collect();
                let (mut phi, mut want) = (0.0_f64, 0.0_f64);
                for w in rows.windows(2) {
                    phi += 0.5 * (w[0].1 + w[1].1) * (w[1].0 - w[0].0);
                    want = want.max(phi);
                }
                let got = d[..2401].iter().fold(0.0_f64, |m, x| m.max(*x));
                assert!((got - want).abs() < 1e-6, "{got} vs {want}");
            }
        }
        let e = fmscope_ingest::read(&out, None).unwrap_err().to_string();
        assert!(e.contains("middle"), "{e}");
    }

    /// Without MuJoCo linked, `simulate --gimbal` says how to build it.
    #[cfg(not(feature = "mujoco"))]
    #[test]
    fn simulate_gimbal_without_the_feature_says_how_to_build_it() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("run.mcap");
        let g = concat!(env!("CARGO_MANIFEST_DIR"), "/../mujoco/data/gimbal.toml");
        let (code, _, err) = fmscope(&[
            "simulate",
            "--gimbal",
            g,
            "--test",
            "fig24",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_ne!(code, 0);
        assert!(err.contains("--features mujoco"), "{err}");
    }

    /// Without MuJoCo linked, `simulate --mujoco` says how to build it.
    #[cfg(not(feature = "mujoco"))]
    #[test]
    fn simulate_mujoco_without_the_feature_says_how_to_build_it() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("run.csv");
        let (code, _, err) = fmscope(&[
            "simulate",
            "--test",
            "step 1",
            "--mujoco",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert_ne!(code, 0);
        assert!(err.contains("--features mujoco"), "{err}");
        assert!(err.contains("scripts/setup"), "{err}");
    }

    #[test]
    fn simulate_writes_every_format_with_the_same_values() {
        let dir = tempfile::tempdir().unwrap();
        let mut logs = Vec::new();
        for ext in ["csv", "parquet", "mcap"] {
            let path = dir.path().join(format!("run.{ext}"));
            let p = path.to_str().unwrap();
            let (code, _, err) = fmscope(&[
                "simulate",
                "--test",
                "sine 5 2",
                "--duration",
                "0.5",
                "--out",
                p,
            ]);
            assert_eq!(code, 0, "{err}");
            logs.push(fmscope_ingest::read(&path, None).unwrap());
        }
        let n = logs[0].len();
        assert_eq!(n, 2001); // 0.5 s at 4 kHz, both ends
        for l in &logs[1..] {
            assert_eq!(l.len(), n);
            for s in ["t", "demand_pos", "pos", "dp", "drive", "spool_pos"] {
                assert_eq!(l.column(s).unwrap(), logs[0].column(s).unwrap(), "{s}");
            }
            assert_eq!(l.meta["structure"], "pressure_rate");
            assert_eq!(l.meta["test"], "sine 5 Hz 2 deg");
        }
    }

    #[test]
    fn replay_feeds_the_demand_of_a_log_back_in() {
        let dir = tempfile::tempdir().unwrap();
        let a = dir.path().join("profile.csv");
        let b = dir.path().join("replayed.parquet");
        let (code, _, err) = fmscope(&[
            "simulate",
            "--test",
            "chirp 1 20 3 1",
            "--out",
            a.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{err}");
        let test = format!("replay {}", a.display());
        let (code, _, err) = fmscope(&["simulate", "--test", &test, "--out", b.to_str().unwrap()]);
        assert_eq!(code, 0, "{err}");
        let (x, y) = (
            fmscope_ingest::read(&a, None).unwrap(),
            fmscope_ingest::read(&b, None).unwrap(),
        );
        assert_eq!(x.len(), y.len());
        // Same demand at the same sample instants: the interpolation of a
        // profile at its own samples is exact up to the time arithmetic.
        let worst = x
            .column("demand_pos")
            .unwrap()
            .iter()
            .zip(y.column("demand_pos").unwrap())
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max);
        assert!(worst < 1e-9, "{worst}");
        // The same model then gives the same response but for the noise:
        // the replay is a test of its own and draws its own noise stream
        // from the seed, so the loop reacts to other noise (its largest
        // difference: docs/measurements.md); a demand replayed wrong by
        // one sample would differ by the sine's slope times 0.25 ms, more
        // than 5e-3 deg at its zero crossings.
        let worst = x
            .column("pos")
            .unwrap()
            .iter()
            .zip(y.column("pos").unwrap())
            .map(|(p, q)| (p - q).abs())
            .fold(0.0, f64::max);
        assert!(worst < 5e-3, "{worst}");
    }

    #[test]
    fn model_default_switches_on_exactly_the_named_effects() {
        let (code, out, err) = fmscope(&[
            "model",
            "--default",
            "--structure",
            "displacement",
            "--effects",
            "valve_stiction,load_friction",
        ]);
        assert_eq!(code, 0, "{err}");
        let m = fmscope_plant::Model::from_toml(&out).unwrap();
        let names: Vec<&str> = m.effects.iter().map(|e| e.name()).collect();
        assert_eq!(names, ["valve_stiction", "load_friction"]);
        assert_eq!(m.controller.structure.name(), "displacement");
    }

    /// `simulate --gimbal` takes each axis's model from the gimbal file:
    /// the one-axis `--seed`, `--set` and `--effect` are refused by name
    /// (they used to be ignored), before the file is read or anything is
    /// written.
    #[test]
    fn simulate_gimbal_refuses_the_one_axis_model_options_by_name() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("g.mcap");
        let o = out.to_str().unwrap();
        for (extra, names) in [
            (vec!["--seed", "7"], "--seed is not applied"),
            (
                vec!["--set", "load.inertia_kg_m2=2"],
                "--set is not applied",
            ),
            (
                vec!["--effect", "valve_stiction", "--seed", "3"],
                "--seed, --effect are not applied",
            ),
        ] {
            let mut args = vec![
                "simulate",
                "--gimbal",
                "missing.toml",
                "--test",
                "step 1",
                "--out",
                o,
            ];
            args.extend(&extra);
            let (code, _, err) = fmscope(&args);
            assert_ne!(code, 0, "{extra:?}");
            assert!(
                err.contains(names) && err.contains("--gimbal missing.toml"),
                "{extra:?}: {err}"
            );
            assert!(!out.exists());
        }
    }

    #[test]
    fn bad_input_exits_non_zero_and_names_what_is_wrong() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("x.csv");
        let o = out.to_str().unwrap();
        let bad_model = dir.path().join("bad.toml");
        std::fs::write(
            &bad_model,
            fmscope_plant::Model::default_axis()
                .to_toml()
                .replace("[load]", "[load]\nmass_kg = 1.0"),
        )
        .unwrap();
        for (args, needle) in [
            (
                vec!["simulate", "--test", "stepp 1", "--out", o],
                "unknown test `stepp`",
            ),
            (
                vec![
                    "simulate",
                    "--test",
                    "step 1",
                    "--set",
                    "load.inertia_kg_m2=0",
                    "--out",
                    o,
                ],
                "load.inertia_kg_m2",
            ),
            (
                vec![
                    "simulate",
                    "--test",
                    "step 1",
                    "--effect",
                    "cavitation",
                    "--out",
                    o,
                ],
                "cavitation",
            ),
            (
                vec![
                    "simulate",
                    "--test",
                    "step 1",
                    "--structure",
                    "pid",
                    "--out",
                    o,
                ],
                "pid",
            ),
            (
                vec![
                    "simulate",
                    "--model",
                    bad_model.to_str().unwrap(),
                    "--test",
                    "step 1",
                    "--out",
                    o,
                ],
                "mass_kg",
            ),
            (
                vec!["simulate", "--test", "step 1", "--out", "x.txt"],
                "x.txt",
            ),
            (
                vec!["simulate", "--test", "replay /nonexistent.csv", "--out", o],
                "/nonexistent.csv",
            ),
            (
                vec!["model", "--check", bad_model.to_str().unwrap()],
                "mass_kg",
            ),
        ] {
            let (code, _, err) = fmscope(&args);
            assert_ne!(code, 0, "{args:?}");
            assert!(err.contains(needle), "{args:?}: {err}");
        }
        assert!(!out.exists(), "nothing is written on error");
    }

    #[test]
    fn demo_tells_the_story_with_numbers() {
        let dir = tempfile::tempdir().unwrap();
        let rrd = dir.path().join("demo.rrd");
        let (code, out, err) = fmscope(&["demo", "--rrd", rrd.to_str().unwrap()]);
        assert_eq!(code, 0, "{err}");
        for needle in [
            "step 10",
            "peak-rate",
            "bandwidth",
            "pressure_rate",
            "stiction index",
            "dither",
        ] {
            assert!(out.contains(needle), "{needle} missing from:\n{out}");
        }
        // Every standard step passes the seed's limits on the default axis.
        let steps: Vec<&str> = out
            .lines()
            .filter(|l| l.trim_start().starts_with("step "))
            .collect();
        assert_eq!(steps.len(), 4, "{out}");
        assert!(steps.iter().all(|l| l.ends_with("[pass]")), "{steps:?}");
        // Dither cures the sticky valve: the index falls from double digits to ~0.
        let index = |label: &str| -> f64 {
            let line = out
                .lines()
                .find(|l| l.contains(label) && l.contains("stiction index"))
                .unwrap();
            line.split("stiction index ")
                .nth(1)
                .unwrap()
                .split(' ')
                .next()
                .unwrap()
                .parse()
                .unwrap()
        };
        assert!(
            index("no dither") > 10.0 && index("dither 350 Hz") < 1.0,
            "{out}"
        );
        // The hidden sticky valve: found, added, and the valve error falls.
        assert!(
            out.contains("verdict: missing_effect: adding valve_stiction"),
            "{out}"
        );
        let falls = out
            .lines()
            .find(|l| l.contains("-> the valve error falls from"))
            .unwrap_or_else(|| panic!("{out}"));
        let pct: f64 = falls
            .split('(')
            .nth(1)
            .and_then(|x| x.split(' ').next())
            .and_then(|x| x.parse().ok())
            .unwrap_or_else(|| panic!("{falls}"));
        assert!(pct > 50.0, "{falls}");
        // Refitted with the effect, the valve's flow gain and bulk modulus
        // stay within 5 % of the table's (docs/measurements.md): no bulk
        // modulus dragged to absorb the stiction. The stick-slip levels are
        // not compared: the fit that wins is the two-parameter form, the
        // table's is Karnopp's.
        let refit: Vec<(&str, f64, f64)> = out
            .lines()
            .filter(|l| l.contains("(the table: "))
            .filter_map(|l| {
                let mut w = l.split_whitespace();
                let (path, value) = (w.next()?, w.next()?.parse().ok()?);
                let table = l
                    .rsplit("(the table: ")
                    .next()?
                    .trim_end_matches(')')
                    .parse()
                    .ok()?;
                Some((path, value, table))
            })
            .collect();
        for path in ["valve.rated_flow_lpm", "actuator.bulk_modulus_pa"] {
            let (_, v, t) = refit
                .iter()
                .find(|(p, _, _)| *p == path)
                .unwrap_or_else(|| panic!("{path} not in the refit: {out}"));
            assert!(
                (v / t - 1.0).abs() < 0.05,
                "{path}: {v} against the table's {t}"
            );
        }
        // The year of runs: the stiction trend rises (Kendall τ above 0.8,
        // a rank correlation a flat trend reaches by chance with p < 1e-6 over
        // 15 runs) and the alert fires, no earlier than the run before the
        // table's true crossing and at most three runs (42 days) after it: the
        // estimate reads low under dither (docs/measurements.md, Stiction
        // over months), which delays the alert by about one run.
        let line = |start: &str| -> &str {
            out.lines()
                .find(|l| l.trim_start().starts_with(start))
                .unwrap_or_else(|| panic!("no `{start}` line in:\n{out}"))
        };
        let tau: f64 = line("trend ")
            .split("Kendall τ ")
            .nth(1)
            .and_then(|x| x.trim().parse().ok())
            .unwrap_or_else(|| panic!("{out}"));
        assert!(tau > 0.8, "{tau}");
        let date_in = |l: &str, key: &str| -> String {
            l.split(key).nth(1).unwrap_or_else(|| panic!("{l}"))[..10].to_string()
        };
        let alert_day = date_in(line("ALERT"), "(");
        let true_day = date_in(line("the table was given"), " on ");
        let days = |d: &str| -> i64 {
            // Days from 2026-01-01, months of 2026.
            let m: usize = d[5..7].parse().unwrap();
            let dd: i64 = d[8..10].parse().unwrap();
            let before = [0, 31, 59, 90, 120, 151, 181, 212, 243, 273, 304, 334];
            before[m - 1] + dd
        };
        let late = days(&alert_day) - days(&true_day);
        assert!(
            (-14..=42).contains(&late),
            "alert {alert_day}, true crossing {true_day}"
        );
        // ... and the recording of it, with the one command that opens it.
        assert!(out.contains(&format!("rerun {}", rrd.display())), "{out}");
        assert!(std::fs::metadata(&rrd).unwrap().len() > 1_000_000);
    }

    #[test]
    fn metrics_reports_the_seed_measures_of_a_simulated_log() {
        let dir = tempfile::tempdir().unwrap();
        let step = dir.path().join("step.mcap");
        let (code, _, err) = fmscope(&[
            "simulate",
            "--test",
            "step 10",
            "--out",
            step.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{err}");
        let (code, out, err) = fmscope(&["metrics", "--json", step.to_str().unwrap()]);
        assert_eq!(code, 0, "{err}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        let s = &v[0]["report"]["steps"][0];
        assert!(
            (s["amplitude_deg"].as_f64().unwrap() - 10.0).abs() < 1e-9,
            "{s}"
        );
        // The default axis: rise within 15-30 ms on a 10° step, no overshoot.
        let rise = s["rise_time_s"].as_f64().unwrap();
        assert!((0.015..0.03).contains(&rise), "{rise}");
        assert!(s["overshoot_pct"].as_f64().unwrap() < 1.0);
        // No sweep in a step run: the frequency response says why, never a number.
        assert_eq!(
            v[0]["report"]["frequency_response"]["status"],
            "unavailable"
        );
        // The readable report carries the pass/fail.
        let (code, out, _) = fmscope(&["metrics", step.to_str().unwrap()]);
        assert_eq!(code, 0);
        assert!(out.contains("[PASS]"), "{out}");
        // A file that is not a log: an error that names it.
        let bad = dir.path().join("bad.csv");
        std::fs::write(&bad, "a,b\n1,2\n").unwrap();
        let (code, _, err) = fmscope(&["metrics", bad.to_str().unwrap()]);
        assert_ne!(code, 0);
        assert!(err.contains("bad.csv"), "{err}");
    }

    #[test]
    fn fit_then_validate_end_to_end() {
        let dir = tempfile::tempdir().unwrap();
        let p = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
        for (test, file) in [
            ("step 10", "a.mcap"),
            ("chirp 1 40 2 4", "b.parquet"),
            ("multisine 1 30 2 3", "held.csv"),
        ] {
            let (code, _, err) = fmscope(&["simulate", "--test", test, "--out", &p(file)]);
            assert_eq!(code, 0, "{err}");
        }
        let (code, model, _) =
            fmscope(&["model", "--default", "--effects", "orifice_nonlinearity"]);
        assert_eq!(code, 0);
        let model = model.replace("inertia_kg_m2 = 1.0", "inertia_kg_m2 = 1.6")
            + "\n[[fit.free]]\npath = \"load.inertia_kg_m2\"\nmin = 0.2\nmax = 5.0\n";
        std::fs::write(p("m.toml"), model).unwrap();
        let (code, out, err) = fmscope(&[
            "fit",
            "--model",
            &p("m.toml"),
            &p("a.mcap"),
            &p("b.parquet"),
            "--out",
            &p("fitted.toml"),
        ]);
        assert_eq!(code, 0, "{err}");
        assert!(out.contains("load.inertia_kg_m2"), "{out}");
        let fitted =
            fmscope_plant::Model::from_toml(&std::fs::read_to_string(p("fitted.toml")).unwrap())
                .unwrap();
        // The default axis has J = 1 kg·m²; the load fit from two runs lands within 3 %.
        let j = fitted.param("load.inertia_kg_m2").unwrap();
        assert!((j - 1.0).abs() < 0.03, "{j}");
        assert_eq!(fitted.fit.fitted_on.len(), 2);
        let (code, out, err) = fmscope(&[
            "validate",
            "--json",
            "--model",
            &p("fitted.toml"),
            &p("held.csv"),
            &p("a.mcap"),
        ]);
        assert_eq!(code, 0, "{err}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        let subs = v["subsystems"].as_array().unwrap();
        let names: Vec<&str> = subs.iter().map(|s| s["name"].as_str().unwrap()).collect();
        assert_eq!(names, ["compensator", "valve", "load", "loop"]);
        for s in subs {
            assert!(s["fit_pct"].as_f64().unwrap() > 90.0, "{s}");
            assert!(s["rms"].is_number() && s["max_abs"].is_number());
            let w = &s["worst_regimes"][0];
            assert!(
                w["regime"].is_string()
                    && w["energy_share"].is_number()
                    && w["intervals"].is_array()
            );
            assert_eq!(s["held_out"], true);
        }
        // A model with nothing free cannot be fitted: the error says what to add.
        let (code, _, err) = fmscope(&["fit", &p("a.mcap"), "--out", &p("x.toml")]);
        assert_ne!(code, 0);
        assert!(err.contains("fit.free"), "{err}");
    }

    /// The simulated axis stands in for the table end to end: `fmscope simulate
    /// --stream` sends what `fmscope log` captures; every sample that arrived is
    /// the simulated one bit for bit, and the logger accounts for every sample
    /// sent (written + missing = sent).
    #[test]
    fn simulate_streams_to_the_logger_like_a_table() {
        let dir = tempfile::tempdir().unwrap();
        let live = dir.path().join("live.mcap");
        let local = dir.path().join("local.parquet");
        let addr = super::free_udp_addr();
        let logger = super::spawn_logger(&addr, &live, &[]);
        let (code, _, err) = fmscope(&[
            "simulate",
            "--test",
            "sine 2 5",
            "--duration",
            "1",
            "--stream",
            &addr,
            "--out",
            local.to_str().unwrap(),
        ]);
        assert_eq!(code, 0, "{err}");
        assert!(err.contains("sent 4001 samples"), "{err}");
        let out = logger.wait_with_output().unwrap();
        assert!(out.status.success());
        let report = String::from_utf8_lossy(&out.stdout);
        let (got, want) = (
            fmscope_ingest::read(&live, None).unwrap(),
            fmscope_ingest::read(&local, None).unwrap(),
        );
        assert!(
            report.contains(&format!(
                "{} written, {} missing (sender sent 4001)",
                got.len(),
                4001 - got.len()
            )),
            "{report}"
        );
        assert!(
            got.len() > 3900,
            "loopback lost {} of 4001",
            4001 - got.len()
        );
        for name in ["demand_pos", "pos", "dp", "drive", "spool_pos"] {
            let (g, w) = (got.column(name).unwrap(), want.column(name).unwrap());
            for (r, &t) in got.t_s().iter().enumerate() {
                let i = (t * 4000.0).round() as usize;
                assert_eq!(g[r].to_bits(), w[i].to_bits(), "{name} at t = {t}");
            }
        }
    }

    /// `fit --add EFFECT`: a table with load friction, a model without it;
    /// adding the effect by name and refitting makes the load subsystem's
    /// held-out error fall.
    #[test]
    fn fit_add_effect_and_watch_the_error_fall() {
        let dir = tempfile::tempdir().unwrap();
        let p = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
        for (test, d, file) in [
            ("sine 1 5", "3", "a.mcap"),
            ("step 10", "1.5", "b.mcap"),
            ("sine 2 4", "3", "held.mcap"),
        ] {
            let (code, _, err) = fmscope(&[
                "simulate",
                "--effect",
                "load_friction",
                "--test",
                test,
                "--duration",
                d,
                "--out",
                &p(file),
            ]);
            assert_eq!(code, 0, "{err}");
        }
        let (_, model, _) = fmscope(&["model", "--default", "--effects", "orifice_nonlinearity"]);
        let model = model + "\n[[fit.free]]\npath = \"load.inertia_kg_m2\"\nmin = 0.2\nmax = 5.0\n";
        std::fs::write(p("m.toml"), model).unwrap();
        let load_fit = |m: &str| -> f64 {
            let (code, out, err) = fmscope(&[
                "validate",
                "--json",
                "--subsystem",
                "load",
                "--model",
                m,
                &p("held.mcap"),
            ]);
            assert_eq!(code, 0, "{err}");
            let v: serde_json::Value = serde_json::from_str(&out).unwrap();
            v["subsystems"][0]["fit_pct"].as_f64().unwrap()
        };
        let (code, _, err) = fmscope(&[
            "fit",
            "--model",
            &p("m.toml"),
            &p("a.mcap"),
            &p("b.mcap"),
            "--out",
            &p("without.toml"),
        ]);
        assert_eq!(code, 0, "{err}");
        let (code, out, err) = fmscope(&[
            "fit",
            "--model",
            &p("m.toml"),
            "--add",
            "load_friction",
            &p("a.mcap"),
            &p("b.mcap"),
            "--out",
            &p("with.toml"),
        ]);
        assert_eq!(code, 0, "{err}");
        assert!(out.contains("effects.load_friction.coulomb_n_m"), "{out}");
        let (before, after) = (load_fit(&p("without.toml")), load_fit(&p("with.toml")));
        eprintln!(
            "load subsystem on the held-out run: {before:.2} % without load_friction, {after:.2} % with it"
        );
        assert!(
            after >= 95.0 && (100.0 - after) < 0.5 * (100.0 - before),
            "{before} -> {after}"
        );
        // Adding an effect that is already on, or not in the catalogue, is refused by name.
        let (code, _, err) = fmscope(&[
            "fit",
            "--model",
            &p("with.toml"),
            "--add",
            "load_friction",
            &p("a.mcap"),
            "--out",
            &p("x.toml"),
        ]);
        assert_ne!(code, 0);
        assert!(
            err.contains("already") && err.contains("valve_stiction"),
            "{err}"
        );
        let (code, _, err) = fmscope(&[
            "fit",
            "--model",
            &p("m.toml"),
            "--add",
            "cavitation",
            &p("a.mcap"),
            "--out",
            &p("x.toml"),
        ]);
        assert_ne!(code, 0);
        assert!(
            err.contains("cavitation") && err.contains("load_friction"),
            "{err}"
        );
    }

    /// The table's valve has grown sticky: `fmscope fit` gives the baseline
    /// (which records the runs it was fitted on), `fmscope diagnose --json`
    /// ranks valve_stiction first with the schema of the issue, scoring on
    /// the logs the fit did not use; bad candidates are refused by name and
    /// a single log is `undecided`.
    #[test]
    fn diagnose_finds_the_sticky_valve_end_to_end() {
        let dir = tempfile::tempdir().unwrap();
        let p = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
        let mut fit_logs = Vec::new();
        let mut all_logs = Vec::new();
        let sets = [
            (fmscope_plant::DIAGNOSIS_FIT_SET.as_slice(), "fit"),
            (fmscope_plant::DIAGNOSIS_HELD_SET.as_slice(), "held"),
        ];
        for (set, tag) in sets {
            for (i, (test, d)) in set.iter().enumerate() {
                let file = p(&format!("{tag}{i}.mcap"));
                let (code, _, err) = fmscope(&[
                    "simulate",
                    "--effect",
                    "valve_stiction",
                    "--test",
                    test,
                    "--duration",
                    &d.to_string(),
                    "--out",
                    &file,
                ]);
                assert_eq!(code, 0, "{err}");
                if tag == "fit" {
                    fit_logs.push(file.clone());
                }
                all_logs.push(file);
            }
        }
        let (_, model, _) = fmscope(&["model", "--default", "--effects", "orifice_nonlinearity"]);
        let model = model
            + "\n[[fit.free]]\npath = \"valve.rated_flow_lpm\"\nmin = 10.0\nmax = 100.0\n"
            + "\n[[fit.free]]\npath = \"load.inertia_kg_m2\"\nmin = 0.2\nmax = 5.0\n";
        std::fs::write(p("m.toml"), model).unwrap();
        let (model_path, out_model) = (p("m.toml"), p("fitted.toml"));
        let mut args = vec!["fit", "--model", &model_path];
        args.extend(fit_logs.iter().map(String::as_str));
        args.extend(["--out", &out_model]);
        let (code, _, err) = fmscope(&args);
        assert_eq!(code, 0, "{err}");
        let diag = p("diag.rrd");
        let mut args = vec!["diagnose", "--json", "--model", &out_model, "--save", &diag];
        args.extend(all_logs.iter().map(String::as_str));
        let (code, out, err) = fmscope(&args);
        assert_eq!(code, 0, "{err}");
        // stdout stays one JSON document; the recording is said on stderr.
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert!(err.contains(&format!("rerun {diag}")), "{err}");
        // The recording: the held-out runs with the baseline and the model
        // with the first-ranked effect added and refitted, side by side.
        let r = super::read_rrd(std::path::Path::new(&diag));
        let e = &r["entities"];
        // One instance per model, in the legend's order.
        let m = &e["/runs/held0/valve/dp/model"]["scalars"];
        assert!(
            m["rows"].as_u64().unwrap() > 10_000 && m["width"] == 2,
            "{m}"
        );
        let d = e["/documents/diagnosis"]["texts"][0].as_str().unwrap();
        assert!(
            d.contains("missing effect") && d.contains("`valve_stiction`"),
            "{d}"
        );
        assert!(
            e["/documents/fit"]["texts"][0]
                .as_str()
                .unwrap()
                .contains("effects.valve_stiction")
        );
        assert_eq!(v["verdict"], "missing_effect", "{out}");
        let top = &v["ranking"][0];
        assert_eq!(top["effect"], "valve_stiction", "{out}");
        assert_eq!(top["subsystem"], "valve");
        for key in ["error_before", "error_after", "reduction_pct"] {
            assert!(
                top[key].as_f64().is_some_and(f64::is_finite),
                "{key}: {top}"
            );
        }
        assert!(top["reduction_pct"].as_f64().unwrap() > 50.0, "{top}");
        assert!(top["evidence"]["regime"].is_string() && top["params"].is_array());
        assert_eq!(v["held_out_runs"].as_array().unwrap().len(), 3, "{out}");
        // Every candidate the model lacks was scored or said why not.
        let scored =
            v["ranking"].as_array().unwrap().len() + v["skipped"].as_array().unwrap().len();
        assert_eq!(scored, fmscope_plant::EFFECT_NAMES.len() - 1, "{out}");
        // --held-out overrides the split; --candidate narrows the search.
        let (code, out, err) = fmscope(&[
            "diagnose",
            "--json",
            "--model",
            &out_model,
            "--candidate",
            "valve_stiction",
            &fit_logs[0],
            &fit_logs[1],
            "--held-out",
            &all_logs[4],
            &all_logs[5],
        ]);
        assert_eq!(code, 0, "{err}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        // Both logs after one --held-out are held out (it took one before).
        assert_eq!(v["held_out_runs"].as_array().unwrap().len(), 2, "{out}");
        assert!(
            err.contains("held out:") && err.contains("held1.mcap"),
            "the split is printed: {err}"
        );
        assert_eq!(v["fit_runs"].as_array().unwrap().len(), 2, "{out}");
        assert_eq!(v["ranking"].as_array().unwrap().len(), 1, "{out}");
        assert_eq!(v["ranking"][0]["effect"], "valve_stiction", "{out}");
        // Bad candidates are refused with the valid names; one log is undecided.
        let (code, _, err) = fmscope(&[
            "diagnose",
            "--model",
            &out_model,
            "--candidate",
            "cavitation",
            &all_logs[0],
            &all_logs[4],
        ]);
        assert_ne!(code, 0);
        assert!(
            err.contains("cavitation") && err.contains("load_friction"),
            "{err}"
        );
        let (code, _, err) = fmscope(&[
            "diagnose",
            "--model",
            &out_model,
            "--candidate",
            "orifice_nonlinearity",
            &all_logs[0],
            &all_logs[4],
        ]);
        assert_ne!(code, 0);
        assert!(
            err.contains("already in the model") && err.contains("valve_stiction"),
            "{err}"
        );
        let (code, out, err) =
            fmscope(&["diagnose", "--json", "--model", &out_model, &all_logs[0]]);
        assert_eq!(code, 0, "{err}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        assert_eq!(v["verdict"], "undecided", "{out}");
        assert!(
            v["reason"].as_str().unwrap().contains("0 held out"),
            "{out}"
        );
    }

    /// `model --default --free` marks the uncertain datasheet parameters
    /// free; a table with 0.2 V of dither: the compensator fits the dither's
    /// amplitude and phase from the drive; a free parameter no chosen
    /// subsystem owns is refused with the subsystem that would fit it.
    #[test]
    fn fit_from_the_free_default_recovers_the_dither_and_refuses_unowned_parameters() {
        let dir = tempfile::tempdir().unwrap();
        let p = |n: &str| dir.path().join(n).to_str().unwrap().to_string();
        for (test, d, file) in [("sine 2 3", "2", "a.csv"), ("step 10", "1.5", "held.csv")] {
            let (code, _, err) = fmscope(&[
                "simulate",
                "--set",
                "controller.dither_amp_v=0.2",
                "--test",
                test,
                "--duration",
                d,
                "--out",
                &p(file),
            ]);
            assert_eq!(code, 0, "{err}");
        }
        let (code, model, err) = fmscope(&["model", "--default", "--free"]);
        assert_eq!(code, 0, "{err}");
        std::fs::write(p("datasheet.toml"), &model).unwrap();
        for path in [
            "valve.rated_flow_lpm",
            "actuator.bulk_modulus_pa",
            "load.inertia_kg_m2",
            "controller.structure.kpp_v_per_bar",
            "controller.dither_amp_v",
        ] {
            assert!(
                model.contains(&format!("path = \"{path}\"")),
                "{path}: {model}"
            );
        }
        // The compensator alone, with the dither free (a fit of only some
        // subsystems must not leave other free parameters: see below).
        let (_, plain, _) = fmscope(&["model", "--default"]);
        let dither = plain
            + "\n[[fit.free]]\npath = \"controller.dither_amp_v\"\nmin = 0.0\nmax = 0.5\n"
            + "\n[[fit.free]]\npath = \"controller.dither_phase_rad\"\nmin = -3.2\nmax = 3.2\n";
        std::fs::write(p("free.toml"), &dither).unwrap();
        let (code, out, err) = fmscope(&[
            "fit",
            "--json",
            "--subsystem",
            "compensator",
            "--model",
            &p("free.toml"),
            &p("a.csv"),
            "--out",
            &p("fitted.toml"),
        ]);
        assert_eq!(code, 0, "{err}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        let param = |name: &str| {
            v[0]["params"]
                .as_array()
                .unwrap()
                .iter()
                .find(|p| p["path"] == name)
                .unwrap()["value"]
                .as_f64()
                .unwrap()
        };
        // Least squares on the logged controller signals: all but exact
        // (the drive law is exact but for the saturated samples left out
        // and the rate filter's start; docs/measurements.md); the bar
        // 1e-4 V, 0.05 %.
        let amp = param("controller.dither_amp_v");
        assert!((amp - 0.2).abs() < 1e-4, "{amp}");
        let phase = param("controller.dither_phase_rad");
        assert!(phase.abs() < 1e-3, "{phase}");
        let (code, out, err) = fmscope(&[
            "validate",
            "--json",
            "--subsystem",
            "compensator",
            "--model",
            &p("fitted.toml"),
            &p("held.csv"),
        ]);
        assert_eq!(code, 0, "{err}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        let fit = v["subsystems"][0]["fit_pct"].as_f64().unwrap();
        assert!(fit > 99.99, "compensator held-out fit {fit} %");
        // A parameter only the loop fits, with the default subsystems; and
        // the datasheet's valve parameters with the compensator alone.
        let (code, _, err) = fmscope(&[
            "fit",
            "--subsystem",
            "compensator",
            "--model",
            &p("datasheet.toml"),
            &p("a.csv"),
            "--out",
            &p("x.toml"),
        ]);
        assert_ne!(code, 0);
        assert!(
            err.contains("valve.rated_flow_lpm") && err.contains("--subsystem valve"),
            "{err}"
        );
        let unowned = model.clone()
            + "\n[[fit.free]]\npath = \"controller.rate_filter_hz\"\nmin = 100.0\nmax = 400.0\n";
        std::fs::write(p("unowned.toml"), unowned).unwrap();
        let (code, _, err) = fmscope(&[
            "fit",
            "--model",
            &p("unowned.toml"),
            &p("a.csv"),
            "--out",
            &p("x.toml"),
        ]);
        assert_ne!(code, 0);
        assert!(
            err.contains("controller.rate_filter_hz") && err.contains("--subsystem loop"),
            "{err}"
        );
        assert!(!std::path::Path::new(&p("x.toml")).exists());
    }

    /// Ctrl-C ends a live capture cleanly: the logger finishes the file
    /// (last chunk, index, footer), says so, and exits 0; every sample that
    /// arrived reads back.
    #[cfg(unix)]
    #[test]
    fn log_stops_cleanly_on_ctrl_c() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("live.mcap");
        let addr = super::free_udp_addr();
        let child = super::spawn_logger(&addr, &out, &[]);
        let names: Vec<String> = ["t", "demand_pos", "pos"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let opts = fmscope_ingest::live::SenderOptions {
            pace: fmscope_ingest::live::Pace::SamplesPerSec(100_000.0),
            ..Default::default()
        };
        let mut s =
            fmscope_ingest::live::Sender::connect(addr.parse().unwrap(), "inner", &names, opts)
                .unwrap();
        for k in 0..2000 {
            let t = k as f64 / 4000.0;
            s.send_row(&[t, t.sin(), t.sin()]).unwrap();
        }
        // No End packet: the table is still "running" when the engineer hits Ctrl-C.
        std::thread::sleep(std::time::Duration::from_millis(400));
        // SAFETY: sending SIGINT to our own child process.
        unsafe {
            libc::kill(child.id() as i32, libc::SIGINT);
        }
        let o = child.wait_with_output().unwrap();
        assert!(o.status.success(), "{:?}", o.status);
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(text.contains("Ctrl-C"), "{text}");
        let back = fmscope_ingest::read(&out, None).unwrap();
        assert!(back.len() > 1900, "{} of 2000 samples", back.len());
        assert!(
            back.warnings.is_empty(),
            "a cleanly finished file has no warnings: {:?}",
            back.warnings
        );
    }
}

/// `fmscope view`, `replay`, `log --view`, `diagnose --save`: recordings
/// for rerun, and a clear, fast failure where no viewer listens.
mod viewer_commands {
    use std::path::Path;
    use std::process::{Command, Stdio};
    use std::time::{Duration, Instant};

    fn fmscope(args: &[&str], cwd: &Path) -> (i32, String, String) {
        let out = Command::new(env!("CARGO_BIN_EXE_fmscope"))
            .args(args)
            .current_dir(cwd)
            .output()
            .expect("run fmscope");
        (
            out.status.code().unwrap_or(-1),
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    }

    /// A TCP port on 127.0.0.1 where nothing listens.
    fn closed_port() -> u16 {
        std::net::TcpListener::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port()
    }

    /// A sticky table's sine log and two model files (clean, sticky).
    fn setup(dir: &Path) {
        for (args, out) in [
            (
                vec![
                    "simulate",
                    "--effect",
                    "valve_stiction",
                    "--test",
                    "sine 1 3",
                    "--duration",
                    "2",
                    "--out",
                    "sine.mcap",
                ],
                None,
            ),
            (vec!["model", "--default"], Some("clean.toml")),
            (
                vec![
                    "model",
                    "--default",
                    "--effects",
                    "orifice_nonlinearity,valve_stiction",
                ],
                Some("sticky.toml"),
            ),
        ] {
            let (code, stdout, err) = fmscope(&args, dir);
            assert_eq!(code, 0, "{args:?}: {err}");
            if let Some(f) = out {
                std::fs::write(dir.join(f), stdout).unwrap();
            }
        }
    }

    #[test]
    fn view_saves_a_recording_by_default_and_says_how_to_open_it() {
        let dir = tempfile::tempdir().unwrap();
        setup(dir.path());
        let (code, out, err) = fmscope(
            &[
                "view",
                "sine.mcap",
                "--model",
                "clean.toml",
                "--model",
                "sticky.toml",
            ],
            dir.path(),
        );
        assert_eq!(code, 0, "{err}");
        assert!(out.contains("rerun sine.rrd"), "{out}");
        let v = super::read_rrd(&dir.path().join("sine.rrd"));
        assert_eq!(v["blueprints"], 1);
        let e = &v["entities"];
        // 2 s at 4 kHz, both models side by side in every subsystem.
        for (p, w) in [
            ("/runs/sine/signals/dp", 1),
            ("/runs/sine/valve/dp/model", 2),
            ("/runs/sine/valve/dp/residual", 2),
            ("/runs/sine/load/rate/model", 2),
            ("/runs/sine/loop/pos/model", 2),
            ("/runs/sine/compensator/drive/model", 2),
        ] {
            assert_eq!(e[p]["scalars"]["rows"], 8001, "{p}");
            assert_eq!(e[p]["scalars"]["width"], w, "{p}");
        }
        let models = e["/documents/models"]["texts"][0].as_str().unwrap();
        assert!(
            models.contains("| sticky |") && models.contains("valve_stiction"),
            "{models}"
        );
        // --save elsewhere; a model file that is not one is named.
        let (code, _, err) = fmscope(&["view", "sine.mcap", "--save", "other.rrd"], dir.path());
        assert_eq!(code, 0, "{err}");
        assert!(dir.path().join("other.rrd").exists());
        std::fs::write(
            dir.path().join("bad.toml"),
            "[valve]\nrated_flow_lpm = \"x\"\n",
        )
        .unwrap();
        let (code, _, err) = fmscope(&["view", "sine.mcap", "--model", "bad.toml"], dir.path());
        assert_ne!(code, 0);
        assert!(err.contains("bad.toml"), "{err}");
    }

    /// rerun's own connect never fails when nothing listens (it buffers
    /// and drops the data later): each command probes first and says so.
    #[test]
    fn connect_where_nothing_listens_fails_fast_naming_the_address() {
        let dir = tempfile::tempdir().unwrap();
        setup(dir.path());
        let port = closed_port();
        let url = format!("127.0.0.1:{port}");
        let udp = super::free_udp_addr();
        for args in [
            vec!["view", "sine.mcap", "--connect", &url],
            vec!["replay", "sine.mcap", "--connect", &url],
            vec![
                "log",
                "--listen",
                &udp,
                "--out",
                "live.mcap",
                "--view",
                &url,
            ],
        ] {
            let t0 = Instant::now();
            let (code, _, err) = fmscope(&args, dir.path());
            // The probe's timeout is 2 s; refused on loopback at once.
            assert!(
                t0.elapsed() < Duration::from_secs(5),
                "{args:?} took {:?}",
                t0.elapsed()
            );
            assert_ne!(code, 0, "{args:?}");
            assert!(
                err.contains(&format!(
                    "no rerun viewer is listening at rerun+http://127.0.0.1:{port}/proxy"
                )),
                "{args:?}: {err}"
            );
        }
        assert!(
            !dir.path().join("live.mcap").exists(),
            "no capture without its viewer"
        );
        let (code, _, err) = fmscope(&["view", "sine.mcap", "--connect", "sine.mcap"], dir.path());
        assert_ne!(code, 0);
        assert!(err.contains("is not a rerun viewer address"), "{err}");
    }

    /// Replay and live capture into a real rerun server (`rerun --save`,
    /// which writes what it receives): the samples arrive, at the pace.
    #[cfg(unix)]
    #[test]
    fn replay_and_live_capture_stream_to_a_running_viewer() {
        use std::os::unix::process::CommandExt;
        let dir = tempfile::tempdir().unwrap();
        setup(dir.path());
        let rerun = {
            let o = Command::new("python3")
                .args([
                    "-c",
                    "import os, rerun_cli; print(os.path.join(rerun_cli.__path__[0], 'rerun'))",
                ])
                .output()
                .unwrap();
            String::from_utf8(o.stdout).unwrap().trim().to_string()
        };
        let serve = |port: u16, file: &str| {
            let mut child = Command::new(&rerun);
            child
                .args([
                    "--save",
                    file,
                    "--bind",
                    "127.0.0.1",
                    "--port",
                    &port.to_string(),
                ])
                .current_dir(dir.path())
                .env("RERUN_ANALYTICS", "0")
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .process_group(0);
            // SAFETY: only async-signal-safe calls between fork and exec.
            // A test run started in the background of a non-interactive
            // shell inherits SIGINT ignored, and `stop`'s SIGINT would
            // then never end the server (the test once hung that way).
            unsafe {
                child.pre_exec(|| {
                    libc::signal(libc::SIGINT, libc::SIG_DFL);
                    Ok(())
                });
            }
            let child = child.spawn().unwrap();
            let t0 = Instant::now();
            while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
                assert!(
                    t0.elapsed() < Duration::from_secs(30),
                    "rerun did not start"
                );
                std::thread::sleep(Duration::from_millis(100));
            }
            child
        };
        let stop = |child: std::process::Child| {
            // SAFETY: ending the process group this test started.
            unsafe {
                libc::kill(-(child.id() as i32), libc::SIGINT);
            }
            let mut child = child;
            let _ = child.wait();
        };
        // Replay: 2 s of run at 4× the pace: at least 0.5 s, every sample.
        let port = closed_port();
        let server = serve(port, "replayed.rrd");
        let t0 = Instant::now();
        let url = format!("127.0.0.1:{port}");
        let (code, out, err) = fmscope(
            &[
                "replay",
                "sine.mcap",
                "--model",
                "sticky.toml",
                "--speed",
                "4",
                "--connect",
                &url,
            ],
            dir.path(),
        );
        let took = t0.elapsed();
        assert_eq!(code, 0, "{err}");
        assert!(out.contains("sent to the viewer"), "{out}");
        assert!(took >= Duration::from_millis(450), "{took:?}");
        std::thread::sleep(Duration::from_millis(500));
        stop(server);
        let v = super::read_rrd(&dir.path().join("replayed.rrd"));
        assert_eq!(v["blueprints"], 1);
        for p in ["/runs/sine/signals/pos", "/runs/sine/valve/dp/model"] {
            assert_eq!(v["entities"][p]["scalars"]["rows"], 8001, "{p}");
        }

        // Live: the logger draws what it writes.
        let port = closed_port();
        let server = serve(port, "live.rrd");
        let udp = super::free_udp_addr();
        let url = format!("127.0.0.1:{port}");
        let logger = super::spawn_logger(&udp, &dir.path().join("live.mcap"), &["--view", &url]);
        let names: Vec<String> = ["t", "demand_pos", "pos"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        let opts = fmscope_ingest::live::SenderOptions {
            pace: fmscope_ingest::live::Pace::SamplesPerSec(20_000.0),
            ..Default::default()
        };
        let mut s =
            fmscope_ingest::live::Sender::connect(udp.parse().unwrap(), "inner", &names, opts)
                .unwrap();
        for k in 0..4000 {
            let t = k as f64 / 4000.0;
            s.send_row(&[t, t.sin(), t.sin()]).unwrap();
        }
        s.finish().unwrap();
        let o = logger.wait_with_output().unwrap();
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(o.status.success(), "{text}");
        let written: u64 = fmscope_ingest::read(&dir.path().join("live.mcap"), None)
            .unwrap()
            .len() as u64;
        assert!(
            text.contains(&format!("live view: {written} samples sent")),
            "{text}"
        );
        std::thread::sleep(Duration::from_millis(500));
        stop(server);
        let v = super::read_rrd(&dir.path().join("live.rrd"));
        assert_eq!(
            v["entities"]["/runs/live_inner/signals/pos"]["scalars"]["n"],
            written
        );
    }
}

/// `fmscope serve`: the service over HTTP (`serve/mod.rs`).
mod serve;

/// `fmscope trend` on logs written by `fmscope simulate`.
mod trend_command {
    use std::process::Command;

    fn fmscope(args: &[&str]) -> (i32, String, String) {
        let out = Command::new(env!("CARGO_BIN_EXE_fmscope"))
            .args(args)
            .output()
            .expect("run fmscope");
        (
            out.status.code().unwrap_or(-1),
            String::from_utf8_lossy(&out.stdout).into_owned(),
            String::from_utf8_lossy(&out.stderr).into_owned(),
        )
    }

    /// Simulate one 2 s run of `test` on table `table` with stiction `s`
    /// started on `date`, as CSV.
    fn simulate(
        dir: &std::path::Path,
        name: &str,
        test: &str,
        s: f64,
        date: &str,
        table: &str,
    ) -> String {
        let path = dir.join(name);
        let p = path.to_str().unwrap().to_string();
        let (code, _, err) = fmscope(&[
            "simulate",
            "--test",
            test,
            "--duration",
            "2",
            "--effect",
            "valve_stiction",
            "--set",
            &format!("effects.valve_stiction.static_frac={s}"),
            "--set",
            &format!("effects.valve_stiction.coulomb_frac={}", s / 2.0),
            "--set",
            &format!("run.started_at={date}"),
            "--set",
            &format!("run.table={table}"),
            "--set",
            "controller.dither_amp_v=0.2",
            "--out",
            &p,
        ]);
        assert_eq!(code, 0, "{err}");
        p
    }

    /// Six monthly multisines with the stiction growing 0.004 → 0.024,
    /// written in shuffled order, and a step (no reversals): the JSON has
    /// the documented keys, the runs in `started_at` order, the step left out
    /// with its reason, the estimates rising (each within 0.004 of the
    /// truth: the interval floor is 10 % and the year's test reads the
    /// multisine closely, docs/measurements.md), the alert on a run over
    /// the threshold 0.015, and the text and the recording are written.
    #[test]
    fn trend_orders_estimates_alerts_and_records() {
        let dir = tempfile::tempdir().unwrap();
        let levels = [0.004, 0.008, 0.012, 0.016, 0.02, 0.024];
        let mut logs = Vec::new();
        for k in [3usize, 0, 5, 1, 4, 2] {
            logs.push(simulate(
                dir.path(),
                &format!("m{k}.csv"),
                "multisine 1 60 1.5 2",
                levels[k],
                &format!("2026-{:02}-10T09:00:00Z", k + 1),
                "fms-7",
            ));
        }
        logs.push(simulate(
            dir.path(),
            "step.csv",
            "step 10",
            0.01,
            "2026-03-20T09:00:00Z",
            "fms-7",
        ));
        let mut args = vec!["trend", "--json", "--threshold", "0.015"];
        args.extend(logs.iter().map(String::as_str));
        let (code, out, err) = fmscope(&args);
        assert_eq!(code, 0, "{err}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        for key in [
            "table",
            "axis",
            "threshold",
            "runs",
            "fit",
            "change_points",
            "alert",
            "forecast",
        ] {
            assert!(v.get(key).is_some(), "no {key}: {out}");
        }
        assert_eq!(v["table"], "fms-7");
        let runs = v["runs"].as_array().unwrap();
        assert_eq!(runs.len(), 7);
        let dates: Vec<&str> = runs
            .iter()
            .map(|r| r["started_at"].as_str().unwrap())
            .collect();
        let mut sorted = dates.clone();
        sorted.sort();
        assert_eq!(dates, sorted);
        let step = runs
            .iter()
            .find(|r| r["run"].as_str().unwrap().ends_with("step.csv"))
            .unwrap();
        assert_eq!(step["used"], false);
        assert!(
            step["reason"].as_str().unwrap().contains("reversals"),
            "{step}"
        );
        let est: Vec<f64> = runs
            .iter()
            .filter(|r| r["used"] == true)
            .map(|r| r["estimate"].as_f64().unwrap())
            .collect();
        assert_eq!(est.len(), 6, "{out}");
        for (e, s) in est.iter().zip(levels) {
            assert!((e - s).abs() < 0.004, "estimate {e} for {s}");
        }
        let alert = &v["alert"];
        assert_eq!(alert["kind"], "threshold", "{alert}");
        assert!(v["fit"]["slope_per_day"].as_f64().unwrap() > 0.0);

        let rrd = dir.path().join("trend.rrd");
        let mut args = vec![
            "trend",
            "--threshold",
            "0.015",
            "--save",
            rrd.to_str().unwrap(),
        ];
        args.extend(logs.iter().map(String::as_str));
        let (code, out, err) = fmscope(&args);
        assert_eq!(code, 0, "{err}");
        assert!(out.contains("ALERT") && out.contains("left out"), "{out}");
        assert!(
            out.chars().any(|c| ('▁'..='█').contains(&c)),
            "no sparkline: {out}"
        );
        assert!(std::fs::metadata(&rrd).unwrap().len() > 0);
    }

    /// Logs of two tables without `--table`: refused, naming both.
    #[test]
    fn trend_refuses_two_tables_without_table() {
        let dir = tempfile::tempdir().unwrap();
        let a = simulate(
            dir.path(),
            "a.csv",
            "sine 2 2",
            0.0,
            "2026-01-01T00:00:00Z",
            "fms-1",
        );
        let b = simulate(
            dir.path(),
            "b.csv",
            "sine 2 2",
            0.0,
            "2026-02-01T00:00:00Z",
            "fms-2",
        );
        let (code, _, err) = fmscope(&["trend", &a, &b]);
        assert_eq!(code, 2);
        assert!(
            err.contains("--table") && err.contains("fms-1") && err.contains("fms-2"),
            "{err}"
        );
        let (code, out, err) = fmscope(&["trend", "--table", "fms-2", "--json", &a, &b]);
        assert_eq!(code, 0, "{err}");
        let v: serde_json::Value = serde_json::from_str(&out).unwrap();
        let left = v["runs"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["run"].as_str().unwrap().ends_with("a.csv"))
            .unwrap()
            .clone();
        assert!(left["reason"].as_str().unwrap().contains("fms-1"), "{left}");
    }
}

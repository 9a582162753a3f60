//! Integration tests of the `fmscope` binary, one module per topic.

/// `fmscope inspect` and `fmscope log` (the ingest commands).
mod ingest_commands {
    use std::collections::BTreeMap;
    use std::process::Command;

    fn bin() -> Command {
        Command::new(env!("CARGO_BIN_EXE_fmscope"))
    }

    fn small_log(n: usize) -> ingest::RunLog {
        let t: Vec<f64> = (0..n).map(|i| i as f64 / 4000.0).collect();
        let d: Vec<f64> = t.iter().map(|t| (10.0 * t).sin()).collect();
        ingest::RunLog::from_columns(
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
        ingest::write(&p, &[small_log(4001)]).unwrap();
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
        ingest::write(&p, &[small_log(10)]).unwrap();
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
        let port = std::net::UdpSocket::bind("127.0.0.1:0")
            .unwrap()
            .local_addr()
            .unwrap()
            .port();
        let addr = format!("127.0.0.1:{port}");
        let child = bin()
            .args([
                "log",
                "--listen",
                &addr,
                "--out",
                out_path.to_str().unwrap(),
                "--meta",
                "test=cli",
                "--max-duration-s",
                "60",
            ])
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        std::thread::sleep(std::time::Duration::from_millis(300));
        let log = small_log(4000);
        let opts = ingest::live::SenderOptions {
            pace: ingest::live::Pace::SamplesPerSec(100_000.0),
            ..Default::default()
        };
        let mut s =
            ingest::live::Sender::connect(addr.parse().unwrap(), "inner", &log.signals(), opts)
                .unwrap();
        s.send_log(&log).unwrap();
        assert_eq!(s.finish().unwrap(), 4000);
        let out = child.wait_with_output().unwrap();
        assert!(out.status.success());
        let text = String::from_utf8_lossy(&out.stdout);
        let back = ingest::read(&out_path, None).unwrap();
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

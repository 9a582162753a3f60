//! Live capture: codec, logger accounting, and recovery after kill -9.

use std::net::{SocketAddr, UdpSocket};
use std::path::{Path, PathBuf};
use std::time::Duration;

use fmscope_ingest::live::{
    Logger, LoggerOptions, LoggerReport, Pace, Packet, Sender, SenderOptions, Tapped, decode,
    encode,
};

fn signals() -> Vec<String> {
    ["t", "demand_pos", "pos", "dp", "spool_pos"]
        .iter()
        .map(|s| s.to_string())
        .collect()
}

/// Sample i of the test run: every value distinct and exactly representable.
fn row(i: u64) -> Vec<f64> {
    let t = i as f64 / 4000.0;
    vec![
        t,
        (i as f64).sin(),
        i as f64 * 0.5,
        -(i as f64),
        1.0 / (1.0 + i as f64),
    ]
}

fn start_logger(
    dir: &Path,
    opts: LoggerOptions,
) -> (SocketAddr, PathBuf, std::thread::JoinHandle<LoggerReport>) {
    let logger = Logger::bind("127.0.0.1:0".parse().unwrap(), opts).unwrap();
    let addr = logger.local_addr().unwrap();
    let out = dir.join("live.mcap");
    let o = out.clone();
    let h = std::thread::spawn(move || logger.run(&o, |_| {}).unwrap());
    (addr, out, h)
}

/// Every row in the file is exactly the row sent with that time.
fn check_rows_exact(path: &Path) -> fmscope_ingest::RunLog {
    let log = fmscope_ingest::read(path, Some("inner")).unwrap();
    let names = signals();
    for (c, name) in names.iter().enumerate() {
        let col = log.column(name).unwrap();
        for (r, &t) in log.t_s().iter().enumerate() {
            let i = (t * 4000.0).round() as u64;
            assert_eq!(
                col[r].to_bits(),
                row(i)[c].to_bits(),
                "{name} at sample {i}"
            );
        }
    }
    log
}

#[test]
fn inv_codec_roundtrip_and_rejects_damage() {
    let p = Packet::Samples {
        sequence: 7,
        first_sample: 40,
        n_signals: 2,
        t_ns: vec![10, 20],
        values: vec![1.5, -2.0, f64::MIN_POSITIVE, 3e300],
    };
    let mut b = Vec::new();
    encode(&p, &mut b);
    // 12 header + 8 first + 2 + 2 + 2 × (8 + 16) + 4 CRC
    assert_eq!(b.len(), 12 + 12 + 48 + 4);
    assert_eq!(decode(&b).unwrap(), p);
    let a = Packet::Announce {
        sequence: 0,
        axis: "inner".into(),
        signals: vec!["pos".into(), "dp".into()],
    };
    encode(&a, &mut b);
    assert_eq!(decode(&b).unwrap(), a);
    let mut bad = b.clone();
    bad[14] ^= 1;
    assert!(decode(&bad).unwrap_err().detail.contains("CRC mismatch"));
    bad = b.clone();
    bad[0] = b'X';
    assert_eq!(decode(&bad).unwrap_err().offset, 0);
    for cut in 0..b.len() {
        assert!(decode(&b[..cut]).is_err(), "cut {cut}");
    }
}

#[test]
fn inv_logger_reads_back_every_sample_sent_or_reports_the_exact_gap() {
    let dir = tempfile::tempdir().unwrap();
    let (addr, out, h) = start_logger(dir.path(), LoggerOptions::default());
    let n = 40_000u64;
    let mut s = Sender::connect(
        addr,
        "inner",
        &signals(),
        SenderOptions {
            pace: Pace::SamplesPerSec(200_000.0),
            ..Default::default()
        },
    )
    .unwrap();
    for i in 0..n {
        s.send_row(&row(i)).unwrap();
    }
    assert_eq!(s.finish().unwrap(), n);
    let rep = h.join().unwrap();
    let log = check_rows_exact(&out);
    assert_eq!(rep.total_announced, Some(n));
    assert_eq!(rep.stats.samples_written + rep.stats.samples_missing, n);
    assert_eq!(log.len() as u64, rep.stats.samples_written);
    // The gaps reported are exactly the sample indices absent from the file.
    let mut present = vec![false; n as usize];
    for &t in log.t_s() {
        present[(t * 4000.0).round() as usize] = true;
    }
    let mut absent = Vec::new();
    for (i, p) in present.iter().enumerate() {
        if !p {
            match absent.last_mut() {
                Some((_, e)) if *e == i as u64 => *e += 1,
                _ => absent.push((i as u64, i as u64 + 1)),
            }
        }
    }
    assert_eq!(rep.gaps, absent);
}

/// The tap (a live viewer's feed) gets the announce once and exactly the
/// samples the file holds, in the announced signal order.
#[test]
fn inv_tap_hands_on_exactly_what_is_written() {
    let dir = tempfile::tempdir().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    let opts = LoggerOptions {
        tap: Some(tx),
        ..Default::default()
    };
    let (addr, out, h) = start_logger(dir.path(), opts);
    let n = 5_000u64;
    let mut s = Sender::connect(
        addr,
        "inner",
        &signals(),
        SenderOptions {
            pace: Pace::SamplesPerSec(100_000.0),
            ..Default::default()
        },
    )
    .unwrap();
    for i in 0..n {
        s.send_row(&row(i)).unwrap();
    }
    s.finish().unwrap();
    let rep = h.join().unwrap();
    let log = check_rows_exact(&out);
    let (mut announces, mut t_all, mut v_all) = (Vec::new(), Vec::new(), Vec::new());
    for m in rx.try_iter() {
        match m {
            Tapped::Announce { axis, signals } => announces.push((axis, signals)),
            Tapped::Samples { t_ns, values } => {
                t_all.extend(t_ns);
                v_all.extend(values);
            }
        }
    }
    // `t` travels as each sample's time, not as a value.
    let announced: Vec<String> = signals().into_iter().filter(|s| s != "t").collect();
    assert_eq!(announces, vec![("inner".to_string(), announced.clone())]);
    assert_eq!(t_all.len() as u64, rep.stats.samples_written);
    assert_eq!(t_all.len(), log.len());
    let w = announced.len();
    assert_eq!(v_all.len(), t_all.len() * w);
    // Every tapped sample is the row the sender sent at that time.
    for (k, &t) in t_all.iter().enumerate() {
        let i = (t as f64 * 1e-9 * 4000.0).round() as u64;
        for c in 0..w {
            assert_eq!(
                v_all[k * w + c].to_bits(),
                row(i)[c + 1].to_bits(),
                "sample {i}"
            );
        }
    }
}

#[test]
fn inv_logger_counts_drops_reorders_and_duplicates_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let (addr, out, h) = start_logger(dir.path(), LoggerOptions::default());
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut b = Vec::new();
    let send = |p: &Packet, b: &mut Vec<u8>| {
        encode(p, b);
        sock.send_to(b, addr).unwrap();
        std::thread::sleep(Duration::from_millis(2));
    };
    let names: Vec<String> = signals()[1..].to_vec();
    send(
        &Packet::Announce {
            sequence: 0,
            axis: "inner".into(),
            signals: names,
        },
        &mut b,
    );
    let batch = |k: u64| {
        let idx: Vec<u64> = (k * 10..k * 10 + 10).collect();
        Packet::Samples {
            sequence: k as u32 + 1,
            first_sample: k * 10,
            n_signals: 4,
            t_ns: idx.iter().map(|&i| i * 250_000).collect(),
            values: idx.iter().flat_map(|&i| row(i)[1..].to_vec()).collect(),
        }
    };
    // Batches 0..10; 3 and 7 lost, 5 arrives after 6, 2 arrives twice, one garbage datagram.
    for k in [0, 1, 2, 2, 4, 6, 5, 8, 9] {
        send(&batch(k), &mut b);
    }
    sock.send_to(b"FMSL garbage", addr).unwrap();
    send(
        &Packet::End {
            sequence: 99,
            total_samples: 110,
        },
        &mut b,
    );
    let rep = h.join().unwrap();
    assert_eq!(rep.gaps, vec![(30, 40), (70, 80), (100, 110)]);
    assert_eq!(rep.stats.samples_written, 80);
    assert_eq!(rep.stats.samples_missing, 30);
    assert_eq!(rep.stats.out_of_order, 1);
    assert_eq!(rep.stats.duplicates, 1);
    assert_eq!(rep.stats.bad_packets, 1);
    let log = check_rows_exact(&out);
    assert_eq!(log.len(), 80);
    // The reader says where the time base jumps (the two inner gaps).
    let w = log
        .warnings
        .iter()
        .map(|w| w.to_string())
        .collect::<Vec<_>>()
        .join("\n");
    assert!(w.contains("column t: 2 gaps longer than 1.5× the median interval of 0.00025 s (0.00725 s..0.01 s, 0.01725 s..0.02 s)"), "{w}");
    assert_eq!(log.meta["capture_samples_missing"], "30");
}

/// Run as a child process by `inv_logger_killed_mid_run_reads_back_to_last_chunk`.
#[test]
#[ignore = "helper: the logger process that the kill -9 test starts and kills"]
fn helper_logger_child() {
    let dir = PathBuf::from(std::env::var("FMSCOPE_TEST_DIR").expect("run by the kill test"));
    let opts = LoggerOptions {
        flush_samples: 1000,
        flush_ms: 100,
        ..Default::default()
    };
    let logger = Logger::bind("127.0.0.1:0".parse().unwrap(), opts).unwrap();
    let port = logger.local_addr().unwrap().port();
    std::fs::write(dir.join("port.tmp"), port.to_string()).unwrap();
    std::fs::rename(dir.join("port.tmp"), dir.join("port")).unwrap();
    logger.run(&dir.join("live.mcap"), |_| {}).unwrap();
}

#[test]
fn inv_logger_killed_mid_run_reads_back_to_last_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let mut child = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "--ignored",
            "--exact",
            "live::helper_logger_child",
            "--nocapture",
        ])
        .env("FMSCOPE_TEST_DIR", dir.path())
        .stdout(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let port_file = dir.path().join("port");
    let mut waited = 0;
    while !port_file.exists() {
        std::thread::sleep(Duration::from_millis(20));
        waited += 1;
        assert!(waited < 500, "logger child did not start");
    }
    let port: u16 = std::fs::read_to_string(&port_file)
        .unwrap()
        .parse()
        .unwrap();
    let addr: SocketAddr = format!("127.0.0.1:{port}").parse().unwrap();
    let mut s = Sender::connect(
        addr,
        "inner",
        &signals(),
        SenderOptions {
            pace: Pace::SamplesPerSec(100_000.0),
            ..Default::default()
        },
    )
    .unwrap();
    // Phase 1: 5000 samples, then a pause longer than flush_ms: all flushed.
    let n1 = 5000u64;
    for i in 0..n1 {
        s.send_row(&row(i)).unwrap();
    }
    std::thread::sleep(Duration::from_millis(400));
    // Phase 2: 500 more (< flush_samples) then kill at once: in the open chunk.
    for i in n1..n1 + 500 {
        s.send_row(&row(i)).unwrap();
    }
    std::thread::sleep(Duration::from_millis(20));
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let log = check_rows_exact(&dir.path().join("live.mcap"));
    let got = log.len() as u64;
    // Everything before the pause was flushed; of the last 500 at most the
    // open chunk (< 1000 samples) is lost, and the file reads without error.
    assert!(got >= n1 && got <= n1 + 500, "read back {got}");
    let t = log.t_s();
    assert_eq!(t.len() as u64, got);
    assert!(
        (0..n1 as usize).all(|i| (t[i] * 4000.0).round() as usize == i),
        "the first {n1} samples are contiguous"
    );
    let w = log
        .warnings
        .iter()
        .map(|w| w.to_string())
        .collect::<Vec<_>>()
        .join("\n");
    assert!(
        w.contains("no Footer record") || w.contains("truncated at byte offset"),
        "{w}"
    );
}

#[test]
fn inv_realtime_sender_takes_the_run_duration() {
    let dir = tempfile::tempdir().unwrap();
    let (addr, out, h) = start_logger(dir.path(), LoggerOptions::default());
    let start = std::time::Instant::now();
    let mut s = Sender::connect(
        addr,
        "inner",
        &signals(),
        SenderOptions {
            pace: Pace::Realtime,
            ..Default::default()
        },
    )
    .unwrap();
    // 0.5 s of samples at 4 kHz.
    for i in 0..2000 {
        s.send_row(&row(i)).unwrap();
    }
    s.finish().unwrap();
    let took = start.elapsed().as_secs_f64();
    // The last batch may leave no earlier than t = 0.49975 s (an unpaced
    // sender takes milliseconds); up to 1 s more is allowed for a loaded CI.
    assert!((0.4997..1.5).contains(&took), "took {took} s");
    let rep = h.join().unwrap();
    assert_eq!(rep.stats.samples_written + rep.stats.samples_missing, 2000);
    check_rows_exact(&out);
}

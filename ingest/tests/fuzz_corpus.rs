//! The fuzz harness (`fmscope_ingest::fuzzing`, also behind the cargo-fuzz
//! targets) over the committed corpus plus deterministic random mutations,
//! bounded in count and time, as part of the normal test suite.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use crate::common::make_log;

fn corpus_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/corpus")
}

/// xorshift64*: a fixed seed gives the same mutations on every run.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

fn mutate(rng: &mut Rng, seed: &[u8]) -> Vec<u8> {
    let mut d = seed.to_vec();
    for _ in 0..1 + rng.below(4) {
        match rng.below(5) {
            0 if !d.is_empty() => {
                let i = rng.below(d.len());
                d[i] ^= 1 << rng.below(8);
            }
            1 if !d.is_empty() => {
                let i = rng.below(d.len());
                d[i] = rng.next() as u8;
            }
            2 => d.truncate(rng.below(d.len() + 1)),
            3 if !d.is_empty() => {
                // Overwrite 8 bytes with an extreme length-like value.
                let i = rng.below(d.len());
                let v = [u64::MAX, 1 << 40, 0, u32::MAX as u64][rng.below(4)].to_le_bytes();
                for (k, b) in v.iter().enumerate() {
                    if let Some(x) = d.get_mut(i + k) {
                        *x = *b;
                    }
                }
            }
            _ if !d.is_empty() => {
                let i = rng.below(d.len());
                let n = rng.below(64).min(d.len() - i);
                let chunk = d[i..i + n].to_vec();
                d.splice(i..i, chunk);
            }
            _ => {}
        }
    }
    d
}

fn run_target(name: &str, f: fn(&[u8]), mutations_per_seed: usize) {
    let dir = corpus_dir().join(name);
    let mut seeds: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .collect();
    seeds.sort();
    assert!(seeds.len() >= 2, "{name}: committed corpus has seeds");
    let mut rng = Rng(0x9E37_79B9_7F4A_7C15);
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut runs = 0;
    for s in &seeds {
        let seed = std::fs::read(s).unwrap();
        f(&seed);
        for _ in 0..mutations_per_seed {
            f(&mutate(&mut rng, &seed));
            runs += 1;
            if Instant::now() > deadline {
                break;
            }
        }
    }
    assert!(runs >= seeds.len(), "{name}: ran {runs}");
}

#[test]
fn inv_fuzz_harness_mcap_corpus_and_mutations() {
    run_target("mcap", fmscope_ingest::fuzzing::mcap, 300);
}

#[test]
fn inv_fuzz_harness_csv_corpus_and_mutations() {
    run_target("csv", fmscope_ingest::fuzzing::csv, 300);
}

#[test]
fn inv_fuzz_harness_parquet_corpus_and_mutations() {
    run_target("parquet", fmscope_ingest::fuzzing::parquet, 300);
}

#[test]
fn inv_fuzz_harness_packet_corpus_and_mutations() {
    run_target("packet", fmscope_ingest::fuzzing::packet, 2000);
}

/// Regenerates the committed seeds:
/// `cargo test -p fmscope-ingest --test tests -- --ignored helper_write_fuzz_seeds`.
#[test]
#[ignore = "helper: rewrites ingest/fuzz/corpus"]
fn helper_write_fuzz_seeds() {
    let c = corpus_dir();
    let small = make_log("inner", 40);
    let mut other = make_log("outer", 25);
    other.meta.insert("notes".into(), "second axis".into());
    fmscope_ingest::write(&c.join("mcap/one_axis.mcap"), std::slice::from_ref(&small)).unwrap();
    fmscope_ingest::write(&c.join("mcap/two_axes.mcap"), &[small.clone(), other]).unwrap();
    let full = std::fs::read(c.join("mcap/one_axis.mcap")).unwrap();
    std::fs::write(c.join("mcap/truncated.mcap"), &full[..full.len() * 2 / 3]).unwrap();
    fmscope_ingest::write(&c.join("csv/one_axis.csv"), std::slice::from_ref(&small)).unwrap();
    std::fs::write(
        c.join("csv/damaged.csv"),
        "# axis: inner\n# test: step\nt,demand_pos,pos,vel\n0,0,0,\n0.1,1,NaN,2\n0.1,1,1,1\n0.05,2,2,inf\n0.3,3,3,3\n0.4,4,",
    )
    .unwrap();
    fmscope_ingest::write(
        &c.join("parquet/one_axis.parquet"),
        std::slice::from_ref(&make_log("inner", 20)),
    )
    .unwrap();
    let pq = std::fs::read(c.join("parquet/one_axis.parquet")).unwrap();
    std::fs::write(c.join("parquet/truncated.parquet"), &pq[..pq.len() - 10]).unwrap();
    let mut b = Vec::new();
    use fmscope_ingest::live::{Packet, encode};
    encode(
        &Packet::Announce {
            sequence: 0,
            axis: "inner".into(),
            signals: vec!["demand_pos".into(), "pos".into()],
        },
        &mut b,
    );
    std::fs::write(c.join("packet/announce.bin"), &b).unwrap();
    encode(
        &Packet::Samples {
            sequence: 1,
            first_sample: 0,
            n_signals: 2,
            t_ns: vec![0, 250_000],
            values: vec![0.0, 0.1, 0.2, 0.3],
        },
        &mut b,
    );
    std::fs::write(c.join("packet/samples.bin"), &b).unwrap();
    encode(
        &Packet::End {
            sequence: 2,
            total_samples: 2,
        },
        &mut b,
    );
    std::fs::write(c.join("packet/end.bin"), &b).unwrap();
}

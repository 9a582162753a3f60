//! Segmentation of a run from its demand.

use fmscope_analysis::measures::segment::{
    SegmentKind, SegmentOptions, TimeWindow, WindowKind, detect_segments, segments_from_windows,
};

use crate::support::{TWO_PI, time_grid};

/// A composite test demand at `fs`: hold, +10° step, −15° step, a 2 Hz 1°
/// dwell (6 periods), hold, a 10 Hz 0.5° dwell (30 periods), hold, a linear
/// chirp 1→20 Hz over 5 s, hold. Returns (t, demand, expected boundaries).
pub fn composite_demand(fs: f64) -> (Vec<f64>, Vec<f64>) {
    let t = time_grid((fs * 17.0) as usize, fs);
    let d = t
        .iter()
        .map(|&ti| match ti {
            x if x < 0.5 => 0.0,
            x if x < 1.5 => 10.0,
            x if x < 2.5 => -5.0,
            x if x < 5.5 => (TWO_PI * 2.0 * (x - 2.5)).sin() - 5.0,
            x if x < 6.0 => -5.0,
            x if x < 9.0 => -5.0 + 0.5 * (TWO_PI * 10.0 * (x - 6.0)).sin(),
            x if x < 10.0 => -5.0,
            x if x < 15.0 => {
                let tau = x - 10.0;
                -5.0 + 2.0 * (TWO_PI * (1.0 * tau + 0.5 * (19.0 / 5.0) * tau * tau)).sin()
            }
            _ => -5.0,
        })
        .collect();
    (t, d)
}

#[test]
fn inv_composite_demand_splits_into_its_tests() {
    let fs = 1000.0;
    let (t, d) = composite_demand(fs);
    let segs = detect_segments(&t, &d, &SegmentOptions::default()).unwrap();
    let kinds: Vec<&str> = segs
        .iter()
        .map(|s| match s.kind {
            SegmentKind::Step { .. } => "step",
            SegmentKind::SineDwell { .. } => "dwell",
            SegmentKind::Sweep { .. } => "sweep",
        })
        .collect();
    // The chirp must not be mistaken for dwells (its half-periods drift by
    // more than 0.2 % per half-cycle everywhere).
    assert_eq!(
        kinds,
        vec!["step", "step", "dwell", "dwell", "sweep"],
        "{segs:#?}"
    );
    // Steps start at the first sample of the new demand.
    assert_eq!(segs[0].start, 500);
    assert_eq!(segs[1].start, 1500);
    match segs[1].kind {
        SegmentKind::Step {
            demand_before_deg,
            demand_after_deg,
        } => {
            assert_eq!((demand_before_deg, demand_after_deg), (10.0, -5.0))
        }
        _ => unreachable!(),
    }
    // Dwells: frequency from the crossing rate to 1e-3, amplitude to 1e-3
    // (sampled peaks at 1 kHz miss the true peak by < (π f/fs)²/2).
    for (s, f, a) in [(&segs[2], 2.0, 1.0), (&segs[3], 10.0, 0.5)] {
        match s.kind {
            SegmentKind::SineDwell {
                freq_hz,
                amplitude_deg,
            } => {
                assert!((freq_hz - f).abs() < 1e-3 * f, "{freq_hz}");
                assert!((amplitude_deg - a).abs() < 1e-3 * a, "{amplitude_deg}");
            }
            _ => unreachable!(),
        }
        // Whole periods, at least 3 (the default), inside the dwell's span.
        let periods = (s.t_end_s - s.t_start_s) * f;
        assert!(periods >= 2.9, "{periods}");
    }
    assert!(segs[4].t_start_s >= 9.99 && segs[4].t_end_s <= 15.01);
}

#[test]
fn inv_given_windows_become_those_segments() {
    let fs = 1000.0;
    let (t, d) = composite_demand(fs);
    let w = [
        TimeWindow {
            t_start_s: 1.2,
            t_end_s: 2.4,
            kind: WindowKind::Step,
        },
        TimeWindow {
            t_start_s: 6.2,
            t_end_s: 8.8,
            kind: WindowKind::SineDwell,
        },
        TimeWindow {
            t_start_s: 10.0,
            t_end_s: 15.0,
            kind: WindowKind::Sweep,
        },
        TimeWindow {
            t_start_s: 40.0,
            t_end_s: 41.0,
            kind: WindowKind::Auto,
        },
        TimeWindow {
            t_start_s: 0.0,
            t_end_s: 3.0,
            kind: WindowKind::Auto,
        },
    ];
    let (segs, warnings) = segments_from_windows(&t, &d, &w, &SegmentOptions::default()).unwrap();
    assert_eq!(
        segs[0].start, 1500,
        "step at the largest jump in the window"
    );
    match segs[1].kind {
        SegmentKind::SineDwell { freq_hz, .. } => assert!((freq_hz - 10.0).abs() < 1e-6),
        _ => panic!("dwell expected"),
    }
    assert!(matches!(segs[2].kind, SegmentKind::Sweep { .. }));
    assert_eq!(warnings.len(), 1, "the window past the run is named");
    // A sine-dwell window over a hold has no frequency: skipped, with why.
    let w = [TimeWindow {
        t_start_s: 0.0,
        t_end_s: 0.4,
        kind: WindowKind::SineDwell,
    }];
    let (none, warnings) = segments_from_windows(&t, &d, &w, &SegmentOptions::default()).unwrap();
    assert!(
        none.is_empty() && warnings[0].contains("mean crossings"),
        "{warnings:?}"
    );
    // The Auto window over 0–3 s holds both steps; its one period of the
    // 2 Hz sine is neither a dwell (< 3 periods) nor a sweep (< 1 s).
    assert_eq!(segs.len(), 3 + 2, "{segs:#?}");
    assert_eq!((segs[3].start, segs[4].start), (500, 1500));
}

#[test]
fn inv_segmentation_rejects_bad_input_and_finds_nothing_in_a_hold() {
    let t = time_grid(100, 100.0);
    assert!(detect_segments(&t, &t[..5], &SegmentOptions::default()).is_err());
    let mut d = vec![0.0; 100];
    assert!(
        detect_segments(&t, &d, &SegmentOptions::default())
            .unwrap()
            .is_empty()
    );
    d[50] = f64::NAN;
    assert!(detect_segments(&t, &d, &SegmentOptions::default()).is_err());
    assert!(detect_segments(&[], &[], &SegmentOptions::default()).is_err());
}

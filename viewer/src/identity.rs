//! Which recording is which. rerun keeps one layout (blueprint) per
//! application id, so each kind of recording fmscope writes has its own
//! ([`App`]): a run's view opened beside a diagnosis keeps its tabs. A
//! scene is written under a recording id made from what it shows
//! ([`Scene::recording_id`]): the same runs and models give the same id,
//! so a viewer shown the same view twice holds one recording, not two.
//! And every scene's recording says what it holds in its properties
//! ([`Scene::send_properties`]): each run's name, test and length, each
//! model's structure, effects, fitting runs and a hash of its file.

use rerun::components::Text;
use rerun::{AnyValues, RecordingStream};

use crate::error::Result;
use crate::scene::Scene;

/// The kind of a recording: its rerun application id.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum App {
    /// Runs with their models (`fmscope view`, replay, a validation).
    Runs,
    /// A diagnosis: the runs, the baseline and the fixed model, the ranking.
    Diagnosis,
    /// A stiction trend over months of runs.
    Trend,
    /// A table streamed live (`fmscope log --view`).
    Live,
}

impl App {
    /// The rerun application id.
    pub fn id(self) -> &'static str {
        match self {
            App::Runs => "fmscope-runs",
            App::Diagnosis => "fmscope-diagnosis",
            App::Trend => "fmscope-trend",
            App::Live => "fmscope-live",
        }
    }
}

/// A 64-bit FNV-1a-style hash fed eight bytes at a time (the values of a
/// long run are tens of millions of doubles).
pub(crate) struct Hasher(u64);

impl Hasher {
    pub(crate) fn new() -> Self {
        Hasher(0xcbf2_9ce4_8422_2325)
    }

    pub(crate) fn word(&mut self, w: u64) {
        self.0 = (self.0 ^ w).wrapping_mul(0x0100_0000_01b3);
    }

    pub(crate) fn text(&mut self, s: &str) {
        self.word(s.len() as u64);
        for chunk in s.as_bytes().chunks(8) {
            let mut b = [0u8; 8];
            b[..chunk.len()].copy_from_slice(chunk);
            self.word(u64::from_le_bytes(b));
        }
    }

    pub(crate) fn finish(&self) -> u64 {
        self.0
    }
}

impl Scene<'_> {
    /// The kind of recording this scene makes: a diagnosis when it carries
    /// one, else runs.
    pub fn app(&self) -> App {
        if self.documents.diagnosis.is_some() {
            App::Diagnosis
        } else {
            App::Runs
        }
    }

    /// The recording id of this scene: a hash of each run's name, test,
    /// sample times and every signal's values, and of each model's label
    /// and file (`fmscope-` and 16 hex digits). Equal scenes share it; a
    /// run or a model that differs in one value does not.
    pub fn recording_id(&self) -> String {
        let mut h = Hasher::new();
        h.text(self.app().id());
        for r in &self.runs {
            h.text(&r.data.name);
            h.text(&r.data.test);
            h.word(r.data.t.len() as u64);
            for t in &r.data.t {
                h.word(t.to_bits());
            }
            for (name, values) in &r.data.signals {
                h.text(name);
                for v in values {
                    h.word(v.to_bits());
                }
            }
        }
        for m in &self.model_summaries {
            h.text(&m.label);
            h.text(&m.file_hash);
        }
        format!("fmscope-{:016x}", h.finish())
    }

    /// What the recording holds, as its properties: `runs/<key>` (name,
    /// test, samples, duration) and `models/<label>` (structure, effects,
    /// fitted on, the hash of its file), and the recording's name.
    pub fn send_properties(&self, rec: &RecordingStream) -> Result<()> {
        for r in &self.runs {
            let d = r.data;
            let span = match (d.t.first(), d.t.last()) {
                (Some(a), Some(b)) => b - a,
                _ => 0.0,
            };
            rec.send_property(
                format!("runs/{}", r.key),
                &AnyValues::default()
                    .with_component::<Text>("name", [d.name.as_str()])
                    .with_component::<Text>("test", [d.test.as_str()])
                    .with_component::<Text>("samples", [d.t.len().to_string()])
                    .with_component::<Text>("duration_s", [format!("{span}")]),
            )?;
        }
        for m in &self.model_summaries {
            rec.send_property(
                format!("models/{}", crate::entity_key(&m.label)),
                &AnyValues::default()
                    .with_component::<Text>("label", [m.label.as_str()])
                    .with_component::<Text>("structure", [m.structure.as_str()])
                    .with_component::<Text>("effects", [m.effects.join(",")])
                    .with_component::<Text>("fitted_on", [m.fitted_on.join(",")])
                    .with_component::<Text>("file_hash", [m.file_hash.as_str()]),
            )?;
        }
        let names: Vec<&str> = self.runs.iter().map(|r| r.data.name.as_str()).collect();
        rec.send_recording_name(format!("{}: {}", self.app().id(), names.join(", ")))?;
        Ok(())
    }
}

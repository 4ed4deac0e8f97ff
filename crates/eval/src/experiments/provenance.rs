//! How a saved NCA was trained, read back from its file's metadata: the training protocol,
//! the fault-aware training rates and the motion training, so that `ncasense eval` says what
//! kind of model it scored beside the figures (a fault-aware or motion-trained model is a
//! normal model file; only its metadata tells it apart).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use ncasense_train::faults::FAULTS_METADATA_KEY;
use ncasense_train::motion::{MotionError, MotionMetadata};
use ncasense_train::{FaultRates, FaultRatesError, TrainProtocol};

/// The metadata key of the training protocol (`paper`, `improved`).
pub const PROTOCOL_METADATA_KEY: &str = "ncasense_protocol";

/// Why a model file's training metadata could not be read.
#[derive(Debug, Error)]
pub enum ProvenanceError {
    /// `ncasense_faults` is not valid fault rates.
    #[error("metadata key {FAULTS_METADATA_KEY}: {0}")]
    Faults(#[from] FaultRatesError),
    /// `ncasense_motion` is not valid motion metadata.
    #[error(transparent)]
    Motion(#[from] MotionError),
    /// The model file could not be read.
    #[error(transparent)]
    File(#[from] ncasense_model::io::ModelFileError),
}

/// How a model was trained, as far as its file says.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    /// The training protocol (`None`: a file without it, e.g. the reference kit's).
    pub protocol: Option<String>,
    /// The fault-aware training rates (`None`: trained without faults).
    pub faults: Option<FaultRates>,
    /// The motion training (`None`: trained on objects lying still).
    pub motion: Option<MotionMetadata>,
}

impl Provenance {
    /// Read it from a model file's metadata entries.
    pub fn of_metadata(metadata: &BTreeMap<String, String>) -> Result<Self, ProvenanceError> {
        let faults = match metadata.get(FAULTS_METADATA_KEY) {
            Some(json) => Some(json.parse::<FaultRates>()?),
            None => None,
        };
        Ok(Provenance {
            protocol: metadata.get(PROTOCOL_METADATA_KEY).cloned(),
            faults,
            motion: MotionMetadata::from_metadata(metadata)?,
        })
    }

    /// Read it from an NCA model file.
    pub fn of_file(path: &std::path::Path) -> Result<Self, ProvenanceError> {
        let loaded = ncasense_model::io::load(path, &Default::default())?;
        Self::of_metadata(&loaded.info.metadata)
    }

    /// One line for the text report: `trained: protocol improved; faults dead=0.25,...; for
    /// motion, 2 steps per frame, windows of 8 frames`.
    pub fn to_text(&self) -> String {
        if *self == Provenance::default() {
            // A file ncasense did not train (the reference kit's): nothing is known.
            return "trained: not recorded in the file\n".into();
        }
        let mut parts = vec![format!("protocol {}", self.protocol.as_deref().unwrap_or("not recorded"))];
        // The improved protocol draws dead agents of its own; say so rather than call a default
        // training fault-aware.
        let own = (self.protocol.as_deref() == Some(TrainProtocol::Improved.name()))
            .then(|| TrainProtocol::Improved.plan(0).config.faults);
        match &self.faults {
            Some(f) if Some(*f) == own => parts.push(format!("with the protocol's own dead agents ({f})")),
            Some(f) => parts.push(format!("fault-aware ({f})")),
            None => parts.push("without faults".into()),
        }
        if let Some(m) = &self.motion {
            parts.push(format!("for motion, {} steps per frame, windows of {} frames", m.steps_per_frame, m.window));
        }
        format!("trained: {}\n", parts.join("; "))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_metadata_says_protocol_faults_and_motion_and_bad_entries_are_named() {
        let plain = Provenance::of_metadata(&BTreeMap::new()).unwrap();
        assert_eq!(plain, Provenance::default());
        assert_eq!(plain.to_text(), "trained: not recorded in the file\n");
        let rates: FaultRates = "dead=0.25".parse().unwrap();
        let meta: BTreeMap<String, String> = [
            (PROTOCOL_METADATA_KEY.to_string(), "improved".to_string()),
            (FAULTS_METADATA_KEY.to_string(), rates.to_json()),
        ]
        .into();
        let p = Provenance::of_metadata(&meta).unwrap();
        assert_eq!((p.protocol.as_deref(), p.faults), (Some("improved"), Some(rates)));
        assert!(p.to_text().contains("fault-aware (dead=0.25,zeroed=0"), "{}", p.to_text());
        // The improved protocol's own dead agents are not called fault-aware training.
        let own = TrainProtocol::Improved.plan(0).config.faults;
        let p = Provenance { faults: Some(own), ..p };
        assert!(p.to_text().contains("with the protocol's own dead agents (dead=0.1,"), "{}", p.to_text());
        let p = Provenance { protocol: Some("paper".into()), ..p };
        assert!(p.to_text().contains("fault-aware (dead=0.1,"), "{}", p.to_text());
        let bad: BTreeMap<String, String> = [(FAULTS_METADATA_KEY.to_string(), "{\"dead\": 2}".to_string())].into();
        let e = Provenance::of_metadata(&bad).unwrap_err();
        assert!(e.to_string().contains(FAULTS_METADATA_KEY), "{e}");
    }
}

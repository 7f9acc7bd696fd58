//! The one error type of mission parsing and validation: a JSON path and what is wrong there.

/// A mission document that cannot be accepted. `path` names the place in the document
/// (`keyframes[2].t`, `easing.look_from[0].progress`, `vehicle.mass_kg`, `origin.lat`,
/// `(document)` for the document as a whole); `reason` says what was expected.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{path}: {reason}")]
pub struct MissionError {
    /// JSON path of the offending value.
    pub path: String,
    /// What is wrong and what would be accepted.
    pub reason: String,
}

impl MissionError {
    /// An error at `path`.
    pub fn new(path: impl Into<String>, reason: impl Into<String>) -> Self {
        let path = path.into();
        let path = if path.is_empty() || path == "." {
            ROOT.to_string()
        } else {
            path
        };
        MissionError {
            path,
            reason: reason.into(),
        }
    }

    /// A serde error with the path `serde_path_to_error` tracked for it.
    pub(crate) fn from_serde(e: serde_path_to_error::Error<serde_json::Error>) -> Self {
        // The crate writes `?` for a segment it could not name (e.g. after a trailing comma).
        let path = e.path().to_string();
        let path = path
            .trim_end_matches(".?")
            .trim_end_matches('?')
            .to_string();
        MissionError::new(path, e.into_inner().to_string())
    }
}

/// The path used for errors about the document as a whole.
pub(crate) const ROOT: &str = "(document)";

/// Errors collected in document order; the first is the one reported.
#[derive(Debug, Default)]
pub(crate) struct Errors(pub(crate) Vec<MissionError>);

impl Errors {
    pub(crate) fn push(&mut self, path: impl Into<String>, reason: impl Into<String>) {
        self.0.push(MissionError::new(path, reason));
    }

    pub(crate) fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
}

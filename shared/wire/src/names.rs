//! The names of the four iceoryx2 services of one plant/controller pair (SPEC §5):
//! `{prefix}/state`, `{prefix}/torque` and their event services.

/// Longest accepted service prefix, bytes.
pub const MAX_PREFIX_LEN: usize = 200;
/// Default prefix of the `plant`/`controller` pair.
pub const DEFAULT_PREFIX: &str = "rbfst";

/// A service prefix that cannot be used.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid service prefix {prefix:?}: {reason}")]
pub struct PrefixError {
    /// The prefix as given.
    pub prefix: String,
    /// What is wrong with it.
    pub reason: &'static str,
}

/// The names of the four services of one plant/controller pair.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceNames {
    prefix: String,
    state: String,
    torque: String,
    state_event: String,
    torque_event: String,
}

impl ServiceNames {
    /// Names under `prefix`. The prefix must be 1 to [`MAX_PREFIX_LEN`] bytes of ASCII letters,
    /// digits, `_`, `-`, `.` and `/`, must not start or end with `/` and must not contain `//`.
    pub fn new(prefix: &str) -> Result<Self, PrefixError> {
        let invalid = |reason| PrefixError { prefix: prefix.to_owned(), reason };
        if prefix.is_empty() {
            return Err(invalid("it is empty"));
        }
        if prefix.len() > MAX_PREFIX_LEN {
            return Err(invalid("it is longer than 200 bytes"));
        }
        if !prefix.bytes().all(|b| b.is_ascii_alphanumeric() || matches!(b, b'_' | b'-' | b'.' | b'/')) {
            return Err(invalid("only ASCII letters, digits, '_', '-', '.' and '/' are allowed"));
        }
        if prefix.starts_with('/') || prefix.ends_with('/') {
            return Err(invalid("it must not start or end with '/'"));
        }
        if prefix.contains("//") {
            return Err(invalid("it must not contain an empty segment '//'"));
        }
        Ok(Self {
            prefix: prefix.to_owned(),
            state: format!("{prefix}/state"),
            torque: format!("{prefix}/torque"),
            state_event: format!("{prefix}/state/event"),
            torque_event: format!("{prefix}/torque/event"),
        })
    }

    /// The prefix.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }
    /// `{prefix}/state`: publish-subscribe, `StateSample`, plant → controller.
    pub fn state(&self) -> &str {
        &self.state
    }
    /// `{prefix}/torque`: publish-subscribe, `TorqueSample`, controller → plant.
    pub fn torque(&self) -> &str {
        &self.torque
    }
    /// `{prefix}/state/event`: event, notified by the plant after each state.
    pub fn state_event(&self) -> &str {
        &self.state_event
    }
    /// `{prefix}/torque/event`: event, notified by the controller after each torque.
    pub fn torque_event(&self) -> &str {
        &self.torque_event
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_under_prefix() {
        let n = ServiceNames::new("rbfst/test-1").unwrap();
        assert_eq!(n.state(), "rbfst/test-1/state");
        assert_eq!(n.torque(), "rbfst/test-1/torque");
        assert_eq!(n.state_event(), "rbfst/test-1/state/event");
        assert_eq!(n.torque_event(), "rbfst/test-1/torque/event");
    }

    #[test]
    fn bad_prefixes_are_refused_with_reason() {
        for (p, needle) in [("", "empty"), ("a b", "only ASCII"), ("/abs", "start or end"), ("x/", "start or end"), ("a//b", "empty segment"), ("ä", "only ASCII")] {
            let msg = ServiceNames::new(p).unwrap_err().to_string();
            assert!(msg.contains(needle), "{p:?}: {msg}");
        }
        assert!(ServiceNames::new(&"a".repeat(MAX_PREFIX_LEN)).is_ok());
        assert!(ServiceNames::new(&"a".repeat(MAX_PREFIX_LEN + 1)).is_err());
    }
}

//! Helpers for the end-to-end tests (tests/tests/*.rs): they start the real binaries.

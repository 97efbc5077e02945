//! Scenario and controller files (in progress).

//! Metrics over the scenario window (in progress).

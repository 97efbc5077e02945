//! Recorded trajectory, columnar. Rows are written at every sample instant and at
//! every mode switch (event), so piecewise quantities (stuck time) are exact between
//! rows: the modes of a row hold until the next row.
//!
//! A run on the n-element string also records the speeds of its N + 1 nodes on every
//! row (one flat vector, [`Trace::node_speeds`]); two-inertia runs record none and pay
//! nothing for it.

use crate::plant::drillstring::ix;
use crate::plant::{Mode, Modes, NY};

/// One recorded row, as handed to [`Trace::push`].
#[derive(Debug, Clone, Copy)]
pub struct Row {
    /// Time, s.
    pub t: f64,
    /// Integrated vector (phi_r, w_r, phi_b, w_b, E_in, E_visc, E_fric).
    pub y: [f64; NY],
    /// Motor input u held from this row on (N·m when k_m = 1).
    pub u: f64,
    /// Weight on bit in force, N.
    pub wob: f64,
    /// String torque k(phi_r - phi_b) + c(w_r - w_b), N·m.
    pub string_torque: f64,
    /// Modes from this row on.
    pub modes: Modes,
    /// Energy stored in the plant (kinetic + elastic), J.
    pub e_stored: f64,
}

/// Columnar trajectory. All per-row columns have the same length; a string run's
/// `w_nodes` holds `nodes` entries per row (`len()·nodes`).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Trace {
    /// Time, s (non-decreasing; an event row may share its time with a sample row).
    pub t: Vec<f64>,
    /// Rotary-table angle, rad.
    pub phi_r: Vec<f64>,
    /// Rotary-table speed, rad/s.
    pub w_r: Vec<f64>,
    /// Bit angle, rad.
    pub phi_b: Vec<f64>,
    /// Bit speed, rad/s.
    pub w_b: Vec<f64>,
    /// Motor input u held from this row on.
    pub u: Vec<f64>,
    /// Motor torque T_m = k_m u held from this row on, N·m.
    pub t_m: Vec<f64>,
    /// Weight on bit, N.
    pub wob: Vec<f64>,
    /// String torque, N·m.
    pub string_torque: Vec<f64>,
    /// Rotary mode code (1 forward, -1 backward, 0 stuck) from this row on.
    pub mode_r: Vec<i8>,
    /// Bit mode code from this row on.
    pub mode_b: Vec<i8>,
    /// Input work ∫ T_m w_r dt since t0, J.
    pub e_in: Vec<f64>,
    /// Viscous dissipation since t0, J.
    pub e_visc: Vec<f64>,
    /// Friction dissipation since t0, J.
    pub e_fric: Vec<f64>,
    /// Energy stored in the plant (kinetic + elastic) at the row, J. Recorded by the
    /// loop from the plant solver, so that the balance closes for any plant model.
    pub e_stored: Vec<f64>,
    /// True for rows written between sample instants: at a mode switch, or at a local
    /// extremum of the bit speed (so that speed extrema are exact, not sampled).
    pub is_event: Vec<bool>,
    /// Number of nodes N + 1 whose speeds are recorded in `w_nodes` (string runs); 0 for
    /// the two-inertia model.
    pub nodes: usize,
    /// Node speeds w_0..w_N of every row, rad/s, row after row: row i is
    /// `w_nodes[i * nodes..(i + 1) * nodes]` ([`Trace::node_speeds`]). Node 0 equals
    /// `w_r` and node N equals `w_b`, bit for bit. Empty when `nodes` is 0.
    pub w_nodes: Vec<f64>,
}

impl Trace {
    /// An empty trace with room for `n` rows.
    pub fn with_capacity(n: usize) -> Self {
        let v = || Vec::with_capacity(n);
        Trace {
            t: v(),
            phi_r: v(),
            w_r: v(),
            phi_b: v(),
            w_b: v(),
            u: v(),
            t_m: v(),
            wob: v(),
            string_torque: v(),
            mode_r: Vec::with_capacity(n),
            mode_b: Vec::with_capacity(n),
            e_in: v(),
            e_visc: v(),
            e_fric: v(),
            e_stored: v(),
            is_event: Vec::with_capacity(n),
            nodes: 0,
            w_nodes: Vec::new(),
        }
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// True when no row was recorded.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Appends a row. `k_m` converts u to motor torque.
    #[inline]
    pub fn push(&mut self, row: &Row, k_m: f64, is_event: bool) {
        assert!(self.nodes == 0, "a row without node speeds in a string trace");
        self.push_row(row, k_m, is_event);
    }

    /// Appends a row of a string run with its node speeds w_0..w_N, rad/s. Every row of
    /// a string trace goes through here, with the same number of nodes.
    #[inline]
    pub fn push_with_nodes(&mut self, row: &Row, k_m: f64, is_event: bool, w_nodes: &[f64]) {
        if self.is_empty() {
            // First row: the stride, and room for as many rows as the other columns.
            self.nodes = w_nodes.len();
            self.w_nodes.reserve(self.t.capacity() * w_nodes.len());
        }
        assert!(
            w_nodes.len() == self.nodes && self.w_nodes.len() == self.len() * self.nodes,
            "node speeds of a string row"
        );
        self.w_nodes.extend_from_slice(w_nodes);
        self.push_row(row, k_m, is_event);
    }

    #[inline]
    fn push_row(&mut self, row: &Row, k_m: f64, is_event: bool) {
        let y = &row.y;
        self.t.push(row.t);
        self.phi_r.push(y[ix::PHI_R]);
        self.w_r.push(y[ix::W_R]);
        self.phi_b.push(y[ix::PHI_B]);
        self.w_b.push(y[ix::W_B]);
        self.u.push(row.u);
        self.t_m.push(k_m * row.u);
        self.wob.push(row.wob);
        self.string_torque.push(row.string_torque);
        self.mode_r.push(row.modes.r.code());
        self.mode_b.push(row.modes.b.code());
        self.e_in.push(y[ix::E_IN]);
        self.e_visc.push(y[ix::E_VISC]);
        self.e_fric.push(y[ix::E_FRIC]);
        self.e_stored.push(row.e_stored);
        self.is_event.push(is_event);
    }

    /// Node speeds w_0..w_N of row `i`, rad/s (string runs); `None` for the two-inertia
    /// model.
    pub fn node_speeds(&self, i: usize) -> Option<&[f64]> {
        (self.nodes > 0).then(|| &self.w_nodes[i * self.nodes..(i + 1) * self.nodes])
    }

    /// Bit mode of row `i`.
    pub fn bit_mode(&self, i: usize) -> Mode {
        match self.mode_b[i] {
            0 => Mode::Stuck,
            1 => Mode::Forward,
            _ => Mode::Backward,
        }
    }
}

//! Recorded trajectory, columnar. Rows are written at every sample instant and at
//! every mode switch (event), so piecewise quantities (stuck time) are exact between
//! rows: the modes of a row hold until the next row.
//!
//! A run on the n-element string also records the speeds of its N + 1 nodes on every
//! row (one flat vector, [`Trace::node_speeds`]); two-inertia runs record none and pay
//! nothing for it.
//!
//! The closed loop writes its trace through [`TraceWriter`] (crate-internal): all
//! columns reserved together for the run's samples plus room for events, a row written
//! by index with one capacity check per row (16 `Vec::push` with their own checks cost
//! ~160 instructions per row; the writer ~50).

use super::solver::{MotorLog, Snapshot};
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
    /// Motor torque T_m applied from this row on, N·m: k_m·u, or with the top drive's
    /// inner loop (`[drive]`) the torque the drive applies (set every drive sub-step, so
    /// between rows it changes; its exact integrals are `t_m_integral`, ...).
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
    /// With the top drive's inner loop only (else empty): ∫ T_m dt since t0 over the
    /// drive's sub-steps at every row, N·m·s.
    pub t_m_integral: Vec<f64>,
    /// With the drive's inner loop only (else empty): ∫ T_m² dt since t0, N²·m²·s.
    pub t_m_square_integral: Vec<f64>,
    /// With the drive's inner loop only (else empty): max |T_m| over the sub-step torques
    /// applied between the previous row and this one, N·m (0 at the first row): the peak
    /// of the hold interval of row i is `t_m_peak[i + 1]`.
    pub t_m_peak: Vec<f64>,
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
            t_m_integral: Vec::new(),
            t_m_square_integral: Vec::new(),
            t_m_peak: Vec::new(),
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

    /// Capacity every column has at least (rows that fit without reallocating).
    fn room(&self) -> usize {
        let c = [
            self.t.capacity(),
            self.phi_r.capacity(),
            self.w_r.capacity(),
            self.phi_b.capacity(),
            self.w_b.capacity(),
            self.u.capacity(),
            self.t_m.capacity(),
            self.wob.capacity(),
            self.string_torque.capacity(),
            self.mode_r.capacity(),
            self.mode_b.capacity(),
            self.e_in.capacity(),
            self.e_visc.capacity(),
            self.e_fric.capacity(),
            self.e_stored.capacity(),
            self.is_event.capacity(),
        ];
        c.into_iter().min().unwrap_or(0)
    }

    /// True when every column has `len()` rows (and `w_nodes` `len()·nodes`).
    fn is_rectangular(&self) -> bool {
        let n = self.len();
        [
            self.phi_r.len(),
            self.w_r.len(),
            self.phi_b.len(),
            self.w_b.len(),
            self.u.len(),
            self.t_m.len(),
            self.wob.len(),
            self.string_torque.len(),
            self.mode_r.len(),
            self.mode_b.len(),
            self.e_in.len(),
            self.e_visc.len(),
            self.e_fric.len(),
            self.e_stored.len(),
            self.is_event.len(),
        ]
        .iter()
        .all(|&l| l == n)
            && self.w_nodes.len() == n * self.nodes
            && [self.t_m_integral.len(), self.t_m_square_integral.len(), self.t_m_peak.len()]
                .iter()
                .all(|&l| l == n || l == 0)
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

/// What the loop holds over a row's interval, beside the plant's [`Snapshot`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Held {
    /// Motor input u (the command after the actuator limits).
    pub u: f64,
    /// Motor torque T_m applied from the row on, N·m.
    pub t_m: f64,
    /// Weight on bit in force, N.
    pub wob: f64,
}

/// The closed loop's writer of its [`Trace`]: rows go into capacity reserved for every
/// column at once (the run's samples plus room for events, grown for all columns
/// together when the events exceed it), written by index with one capacity check per
/// row instead of one per column and push. Owning the trace privately keeps the
/// invariant this relies on: every column has the same length and at least `room`
/// capacity.
#[derive(Debug, Clone, Default)]
pub(crate) struct TraceWriter {
    trace: Trace,
    /// Rows every column can hold without reallocating.
    room: usize,
}

/// Writes `v` as element `i` of `col`. Safety: `i == col.len() < col.capacity()`.
#[inline(always)]
unsafe fn put<T>(col: &mut Vec<T>, i: usize, v: T) {
    col.as_mut_ptr().add(i).write(v);
    col.set_len(i + 1);
}

impl TraceWriter {
    /// An empty trace with room for `n` rows in every column.
    pub fn with_capacity(n: usize) -> Self {
        let trace = Trace::with_capacity(n);
        TraceWriter { room: trace.room(), trace }
    }

    /// The rows written so far.
    pub fn trace(&self) -> &Trace {
        &self.trace
    }

    /// The trace, leaving an empty one.
    pub fn take(&mut self) -> Trace {
        self.room = 0;
        std::mem::take(&mut self.trace)
    }

    /// Appends a row: the plant at `p`, the held inputs `h`, (string runs that record
    /// them) the node speeds w_0..w_N, rad/s, and (runs with the drive's inner loop) the
    /// motor torque's log, of every row.
    #[inline]
    pub fn push(&mut self, p: &Snapshot, h: Held, is_event: bool, w_nodes: Option<&[f64]>, motor: Option<&MotorLog>) {
        let tr = &mut self.trace;
        let i = tr.t.len();
        if i >= self.room {
            self.grow();
        }
        let tr = &mut self.trace;
        debug_assert!(tr.is_rectangular() && i < tr.room());
        if let Some(w) = w_nodes {
            if i == 0 {
                tr.nodes = w.len();
                tr.w_nodes.reserve(tr.t.capacity() * w.len());
            }
            assert!(w.len() == tr.nodes, "node speeds of a string row");
            tr.w_nodes.extend_from_slice(w);
        }
        if let Some(m) = motor {
            tr.t_m_integral.push(m.integral);
            tr.t_m_square_integral.push(m.square_integral);
            tr.t_m_peak.push(m.peak);
        }
        let y = &p.y;
        // SAFETY: every column has length i (rectangular, only this writer appends) and
        // capacity >= room > i.
        unsafe {
            put(&mut tr.t, i, p.t);
            put(&mut tr.phi_r, i, y[ix::PHI_R]);
            put(&mut tr.w_r, i, y[ix::W_R]);
            put(&mut tr.phi_b, i, y[ix::PHI_B]);
            put(&mut tr.w_b, i, y[ix::W_B]);
            put(&mut tr.u, i, h.u);
            put(&mut tr.t_m, i, h.t_m);
            put(&mut tr.wob, i, h.wob);
            put(&mut tr.string_torque, i, p.string_torque);
            put(&mut tr.mode_r, i, p.modes.r.code());
            put(&mut tr.mode_b, i, p.modes.b.code());
            put(&mut tr.e_in, i, y[ix::E_IN]);
            put(&mut tr.e_visc, i, y[ix::E_VISC]);
            put(&mut tr.e_fric, i, y[ix::E_FRIC]);
            put(&mut tr.e_stored, i, p.e_stored);
            put(&mut tr.is_event, i, is_event);
        }
    }

    /// Room for as many rows again (at least 64 more) in every column.
    #[cold]
    #[inline(never)]
    fn grow(&mut self) {
        let tr = &mut self.trace;
        let more = tr.len().max(64);
        macro_rules! reserve {
            ($($c:ident),*) => {$(tr.$c.reserve(more);)*};
        }
        reserve!(
            t,
            phi_r,
            w_r,
            phi_b,
            w_b,
            u,
            t_m,
            wob,
            string_torque,
            mode_r,
            mode_b,
            e_in,
            e_visc,
            e_fric,
            e_stored,
            is_event
        );
        tr.w_nodes.reserve(more * tr.nodes);
        self.room = tr.room();
    }
}

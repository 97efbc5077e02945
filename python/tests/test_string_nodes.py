"""String runs: `r.trace["w_nodes"]` holds the node speeds, the CSV's w_node_j columns."""

import csv
import io

import numpy as np

import stickslip as ss

SC = "scenarios/string-field-3000m.toml"
SHORT = {"sim.duration": 40.0, "sim.window": [0.0, 40.0]}


def test_string_trace_has_the_node_speeds_of_the_csv(cli, tmp_path):
    r = ss.run(ss.load_scenario(SC, overrides=SHORT))
    w = r.trace["w_nodes"]
    assert isinstance(w, np.ndarray) and w.shape == (len(r.trace["t"]), 61)
    # Node 0 is the top drive, node N the bit: the same f64 as w_r and w_b on every row.
    np.testing.assert_array_equal(w[:, 0], r.trace["w_r"])
    np.testing.assert_array_equal(w[:, -1], r.trace["w_b"])
    cli("run", SC, "--set", "sim.duration=40", "--set", "sim.window=[0, 40]", "--out", tmp_path)
    (f,) = tmp_path.glob("*.csv")
    rows = list(csv.reader(io.StringIO(f.read_text())))
    header, body = rows[0], np.array([[float(x) for x in row] for row in rows[1:]])
    names = [f"w_node_{j}" for j in range(61)]
    assert header[-61:] == names and header[:-61][:3] == ["t", "phi_r", "w_r"]
    np.testing.assert_array_equal(body[:, -61:], w)


def test_two_inertia_trace_has_no_node_speeds():
    r = ss.run(ss.load_scenario("scenarios/paper-fig3-u7.4.toml"))
    assert "w_nodes" not in r.trace

"""Bad input raises ValueError with the CLI's message; a Python controller's exception
stops the run and propagates with its traceback; nothing panics across the boundary."""

import math
import traceback

import pytest

import stickslip as ss

SC = "scenarios/lab-exp-speed12.toml"
SHORT = {"sim.duration": 2.0, "sim.window": [0.0, 2.0]}


def cli_error(cli, *args):
    p = cli(*args, check=False)
    assert p.returncode == 2, p.stderr
    line = p.stderr.strip().splitlines()[-1]
    assert line.startswith("error: ")
    return line[len("error: "):]


def test_bad_value_is_a_value_error_with_the_cli_message(cli):
    """The CLI's message, with the override blamed on the Python argument, not `--set`."""
    with pytest.raises(ValueError) as e:
        ss.load_scenario(SC, overrides={"plant.k": -1.0})
    msg = cli_error(cli, "run", SC, "--set", "plant.k=-1.0")
    assert msg.startswith("--set")
    assert str(e.value) == "load_scenario(overrides)" + msg[len("--set"):]
    assert "plant.k" in str(e.value)


@pytest.mark.parametrize("jobs", [0, -1, 2.5, True, "2"])
def test_bad_jobs_is_a_value_error_naming_the_argument(jobs):
    with pytest.raises(ValueError, match=r"bench\(jobs=.*\): jobs must be an integer >= 1"):
        ss.bench([SC], [], jobs=jobs)


def test_unknown_key_and_broken_file_match_the_cli(cli, tmp_path):
    with pytest.raises(ValueError) as e:
        ss.load_scenario(SC, overrides={"plant.kk": 1.0})
    assert str(e.value) == cli_error(cli, "run", SC, "--set", "plant.kk=1.0").replace("--set", "load_scenario(overrides)", 1)
    bad = tmp_path / "bad.toml"
    bad.write_text(open(SC).read().replace("k = 0.073", "k = \"stiff\""))
    with pytest.raises(ValueError) as e:
        ss.load_scenario(bad)
    msg = str(e.value)
    assert msg == cli_error(cli, "run", bad)
    assert str(bad) in msg and "plant.k" in msg and "line" in msg
    with pytest.raises(ValueError) as e:
        ss.load_scenario(tmp_path / "missing.toml")
    assert str(e.value) == cli_error(cli, "run", tmp_path / "missing.toml")


def test_bad_controller_file_and_missing_signal_match_the_cli(cli, tmp_path):
    sc = ss.load_scenario(SC)
    f = tmp_path / "bad-pid.toml"
    f.write_text('kind = "pid"\nbandwidth = -2.0\n')
    with pytest.raises(ValueError) as e:
        ss.run(sc, controller=str(f))
    assert str(e.value) == cli_error(cli, "run", SC, "--controller", f)
    # mpc-downhole needs a bit-speed sensor this scenario lacks.
    with pytest.raises(ValueError) as e:
        ss.run(sc, controller="controllers/mpc-downhole.toml")
    assert str(e.value) == cli_error(cli, "run", SC, "--controller", "controllers/mpc-downhole.toml")
    assert "sensors.bit_speed" in str(e.value)


class Boom:
    def __init__(self, at):
        self.at = at

    def reset(self, ctx):
        pass

    def update(self, tick, meas):
        if tick.k == self.at:
            return self.explode(tick)
        return 9.5

    def explode(self, tick):
        raise ZeroDivisionError(f"boom at k = {tick.k}")


def test_exception_in_update_propagates_with_its_traceback():
    sc = ss.load_scenario(SC, overrides=SHORT)
    with pytest.raises(ZeroDivisionError, match="boom at k = 7") as e:
        ss.run(sc, controller=Boom(7))
    frames = [f.name for f in e.traceback]
    assert "update" in frames and "explode" in frames
    text = "".join(traceback.format_exception(e.type, e.value, e.tb))
    assert "raise ZeroDivisionError" in text
    # Where it happened, as a note (Python >= 3.11).
    if hasattr(e.value, "__notes__"):
        assert "update() at k = 7, t = 0.07 s" in e.value.__notes__[0]
    # The library is still usable afterwards.
    assert ss.run(sc).metrics["status"] == "ok"


def test_exception_in_reset_propagates():
    class BadReset:
        def reset(self, ctx):
            raise KeyError("no gains")

        def update(self, tick, meas):
            return 0.0

    with pytest.raises(KeyError, match="no gains"):
        ss.run(ss.load_scenario(SC, overrides=SHORT), controller=BadReset())


def test_bad_return_values():
    class Text:
        def update(self, tick, meas):
            return "seven"

    class Nan:
        def update(self, tick, meas):
            return math.nan

    sc = ss.load_scenario(SC, overrides=SHORT)
    with pytest.raises(TypeError, match="must return a number u or a pair"):
        ss.run(sc, controller=Text())
    with pytest.raises(ss.SimulationError, match="non-finite"):
        ss.run(sc, controller=Nan())
    with pytest.raises(TypeError, match="update"):
        ss.run(sc, controller=object())


def test_failed_python_run_is_a_failed_bench_row():
    sc = ss.load_scenario(SC, overrides=SHORT)
    boom = Boom(3)
    boom.name = "boom"
    rows = ss.bench([sc], [boom])
    assert [r["status"] for r in rows] == ["ok", "failed"]
    assert "ZeroDivisionError: boom at k = 3" in rows[1]["reason"] and "update() at k = 3" in rows[1]["reason"]
    assert rows[1]["ssi"] is None


def test_bad_overrides_type():
    with pytest.raises(TypeError, match="operation.wob"):
        ss.load_scenario(SC, overrides={"operation.wob": object()})


def test_requirements_of_a_python_controller():
    class NeedsBitSpeed:
        name = "needs-bit-speed"
        requires = ["bit_speed"]

        def update(self, tick, meas):
            return 9.5

    sc = ss.load_scenario(SC, overrides=SHORT)
    with pytest.raises(ValueError, match="sensors.bit_speed"):
        ss.run(sc, controller=NeedsBitSpeed())
    rows = ss.bench([sc], [NeedsBitSpeed()])
    assert rows[1]["status"] == "n/a" and "bit-speed sensor" in rows[1]["reason"]
    downhole = ss.load_scenario("scenarios/field-downhole-delay.toml", overrides=SHORT)
    assert ss.run(downhole, controller=NeedsBitSpeed()).metrics["status"] == "ok"
    NeedsBitSpeed.requires = ["telepathy"]
    with pytest.raises(ValueError, match="telepathy"):
        ss.run(sc, controller=NeedsBitSpeed())

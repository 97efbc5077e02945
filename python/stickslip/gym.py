"""A Gymnasium environment on the exact stickslip plant (needs ``pip install gymnasium``).

One ``step`` is one controller sample: the action is the motor command u held over
the next interval ``[t_k, t_k + Ts)`` (zero-order hold), applied through the
scenario's actuator limits (range, rate), and the observation is what the scenario's
sensors measure at the next sample (delays and seeded noise included). The Rust loop
runs on a worker thread and waits at each sample for the action (no Python in the
plant integration); ``reset`` and ``close`` stop that thread and join it.

Observation (float32, unbounded Box), in ``env.observation_names`` order:
``surface_speed`` (rad/s), ``surface_torque`` (N·m), ``motor_torque`` (N·m, applied
during the last interval), ``wob`` (N), then ``bit_speed`` (rad/s) only where the
scenario has a downhole sensor, and ``speed_ref`` (rad/s) where the scenario sets one.

Action (float32 Box, shape (1,)): u within ``[u_min, u_max]`` of the scenario. Where a
bound is infinite the box is finite all the same: ``u_max = 2 (T_s,r + T_s,b +
(c_r + c_b) Ω) / k_m`` (twice the torque that breaks both ends free and holds the
slip equilibrium at Ω, nominal plant) and ``u_min = 0``; ``action_range=(lo, hi)``
overrides it. The loop applies its own limits on top.

Reward after each step, evaluated at the new sample with the bit speed w_b read by the
downhole sensor (where the scenario has none, a hidden noiseless undelayed one, used
only for the reward; it changes nothing else in the run)::

    r = -( tracking_weight * ((w_b - Ω) / Ω)**2
           + stick_weight * [|w_b| < stick_speed]
           + effort_weight * (u / u_scale)**2 )

with Ω the speed reference in force (``target_speed`` where the scenario has none),
``stick_speed`` default 0.05 |Ω| and u_scale the action box's upper bound. At the end of
the scenario's duration the episode is *truncated* (a time limit; the last observation
is the true state at t = duration, and ``info["metrics"]`` has the run's metrics, the
keys of ``stickslip run --json``). A run that fails (diverged state) is *terminated*
with reward ``-failure_penalty`` and ``info["reason"]``.

Seeding: ``reset(seed=s)`` seeds ``self.np_random``, from which each episode draws the
sensor-noise seed; the same seed gives the same episode bit for bit.
"""

from __future__ import annotations

import math
import os
from typing import Any, Optional, Sequence, Tuple

import gymnasium
import numpy as np
from gymnasium import spaces

from . import Scenario, Stepper, load_scenario

__all__ = ["StickSlipEnv"]


class StickSlipEnv(gymnasium.Env):
    """One episode = one run of ``scenario`` (a Scenario or a path; ``overrides`` as for
    ``load_scenario``), one step = one controller sample. See the module docs for the
    observation, action, reward and episode end."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        scenario: Any,
        overrides: Optional[Any] = None,
        tracking_weight: float = 1.0,
        stick_weight: float = 1.0,
        effort_weight: float = 0.0,
        stick_speed: Optional[float] = None,
        target_speed: Optional[float] = None,
        action_range: Optional[Tuple[float, float]] = None,
        failure_penalty: float = 100.0,
    ):
        super().__init__()
        if isinstance(scenario, Scenario):
            if overrides:
                raise ValueError("overrides apply to a scenario path; load the Scenario with them instead")
            self.scenario = scenario
        else:
            self.scenario = load_scenario(os.fspath(scenario), overrides)
        sc = self.scenario
        omega = sc.speed_ref if sc.speed_ref is not None else target_speed
        if omega is None or not math.isfinite(omega) or omega == 0.0:
            raise ValueError(
                f"{sc.file}: StickSlipEnv needs a non-zero speed reference for the tracking reward: "
                "set operation.speed_ref in the scenario or pass target_speed (rad/s)"
            )
        self._target = float(target_speed) if target_speed is not None else None
        self.tracking_weight = float(tracking_weight)
        self.stick_weight = float(stick_weight)
        self.effort_weight = float(effort_weight)
        self.failure_penalty = float(failure_penalty)
        self.stick_speed = float(stick_speed) if stick_speed is not None else 0.05 * abs(omega)

        ctx = sc.control_context()
        lo, hi = sc.u_range
        if action_range is not None:
            lo, hi = float(action_range[0]), float(action_range[1])
        else:
            hold = ctx.rotary_friction[0] + ctx.bit_friction[0] + (ctx.c_r + ctx.c_b) * abs(omega)
            if not math.isfinite(hi):
                hi = 2.0 * hold / ctx.k_m
            if not math.isfinite(lo):
                lo = 0.0
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(f"action range ({lo}, {hi}) must be finite with lo < hi")
        self.action_space = spaces.Box(low=np.float32(lo), high=np.float32(hi), shape=(1,), dtype=np.float32)
        self._u_scale = max(abs(lo), abs(hi))

        names = ["surface_speed", "surface_torque", "motor_torque", "wob"]
        self._sensor = sc.has_bit_speed_sensor
        if self._sensor:
            names.append("bit_speed")
        self._has_ref = sc.speed_ref is not None
        if self._has_ref:
            names.append("speed_ref")
        self.observation_names: Sequence[str] = tuple(names)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(len(names),), dtype=np.float32)

        self._stepper: Optional[Stepper] = None
        self._obs: Optional[np.ndarray] = None
        self._done = True

    # -- helpers ---------------------------------------------------------------------
    def _omega(self, speed_ref: Optional[float]) -> float:
        return speed_ref if speed_ref is not None else self._target

    def _observe(self, surface_speed, surface_torque, motor_torque, wob, bit_speed, speed_ref) -> np.ndarray:
        v = [surface_speed, surface_torque, motor_torque, wob]
        if self._sensor:
            v.append(bit_speed)
        if self._has_ref:
            v.append(speed_ref)
        return np.asarray(v, dtype=np.float32)

    def _reward(self, w_b: float, omega: float, u: float) -> float:
        e = (w_b - omega) / omega
        stuck = 1.0 if abs(w_b) < self.stick_speed else 0.0
        return -(self.tracking_weight * e * e + self.stick_weight * stuck + self.effort_weight * (u / self._u_scale) ** 2)

    # -- gymnasium API ---------------------------------------------------------------
    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        self._close_stepper()
        sensor_seed = int(self.np_random.integers(0, 2**63 - 1))
        self._stepper = Stepper(self.scenario, seed=sensor_seed, ideal_bit_sensor=True)
        ev = self._stepper.next()
        if ev[0] != "obs":
            raise RuntimeError(f"{self.scenario.file}: the run ended before its first sample: {ev[2]}")
        _, tick, m = ev
        self._tick = tick
        self._done = False
        self._obs = self._observe(
            m.surface_speed, m.surface_torque, m.motor_torque, m.wob, m.bit_speed, tick.speed_ref
        )
        return self._obs.copy(), {"t": tick.t, "k": tick.k}

    def step(self, action):
        if self._done or self._stepper is None:
            raise RuntimeError("step() called on a finished episode: call reset() first")
        u = float(np.asarray(action, dtype=np.float64).reshape(-1)[0])
        self._stepper.act(u)
        ev = self._stepper.next()
        if ev[0] == "obs":
            _, tick, m = ev
            self._tick = tick
            self._obs = self._observe(
                m.surface_speed, m.surface_torque, m.motor_torque, m.wob, m.bit_speed, tick.speed_ref
            )
            r = self._reward(m.bit_speed, self._omega(tick.speed_ref), u)
            return self._obs.copy(), r, False, False, {"t": tick.t, "k": tick.k}
        _, status, reason, metrics, last = ev
        self._done = True
        self._close_stepper()
        if status == "ok":
            ref = self._tick.speed_ref
            obs = self._observe(last["w_r"], last["string_torque"], last["t_m"], last["wob"], last["w_b"], ref)
            self._obs = obs
            r = self._reward(last["w_b"], self._omega(ref), u)
            return obs.copy(), r, False, True, {"t": last["t"], "metrics": metrics}
        return self._obs.copy(), -self.failure_penalty, True, False, {"t": self._tick.t, "reason": reason}

    def _close_stepper(self):
        if self._stepper is not None:
            self._stepper.close()
            self._stepper = None

    def close(self):
        self._close_stepper()
        super().close()

"""A Gymnasium environment on the exact stickslip plant (needs ``pip install gymnasium``).

One ``step`` is one controller sample: the environment steps the engine's
:class:`stickslip.Simulation` directly (no thread, no channel); the action is held over
the next interval ``[t_k, t_k + Ts)`` (zero-order hold) through the scenario's actuator
limits (range, rate), and the observation is what the scenario's sensors measure at the
next sample (delays and seeded noise included).

Registered ids (``import stickslip.gym`` registers them; the scenarios are built into
the package)::

    gymnasium.make("stickslip/LabExp12-v0")          # lab-exp-speed12, 20 s, Ts 0.1 s
    gymnasium.make("stickslip/FieldDownhole-v0")     # field-downhole-delay, 60 s, Ts 0.05 s
    gymnasium.make("stickslip/StickSlip-v0", scenario="scenarios/my.toml")  # any scenario

Action (float32 Box [-1, 1], shape (1,)), normalised around the holding input: the motor
command is ``u = u_hold + a * u_scale`` with ``u_hold`` the input that holds the slip
equilibrium at the speed reference Ω on the nominal plant
(``Scenario.holding_input()``: k_m^-1 [(c_r + c_b) Ω + f_r(Ω) + f_b(Ω)]) and ``u_scale``
default ``u_hold`` (so a in [-1, 1] spans u in [0, 2 u_hold]); the loop applies the
actuator's own limits on top.

Observation (float32 Box [-bound, bound], default bound 10), scaled by the plant, in
``env.observation_names`` order: ``surface_speed / Ω``, ``surface_torque / T_hold``,
``motor_torque / T_hold`` (T_hold = k_m u_hold, the holding torque), ``wob / WOB_0``
(the scenario's initial WOB), then ``bit_speed / Ω`` only where the scenario has a
downhole sensor, and ``speed_ref / Ω`` where the scenario sets one; values beyond the
bound are clipped (a run 10 times off its scales is far from any useful state).

Reward after each step, from the true plant over the step (the simulation knows it;
the agent sees only the sensors)::

    r = -( tracking_weight * e**2 + stick_weight * stuck + effort_weight * a**2 ),
    e = clip((w_b - Ω) / Ω, -error_clip, error_clip)     (error_clip default 1)

with w_b the true bit speed at the new sample and ``stuck`` the fraction of the step
during which the bit was stuck (exact, from the solver's mode switches). A bit that is
stuck costs 2 per step (e = -1 plus the stick term); one that slips slowly just above
zero costs only about 1: the reward tells "stuck" from "slipping slowly". With the
error clipped at ±1 no slipping bit costs more than 1, so a stuck bit is the worst
state; with ±2 the slip phase of stick-slip (up to 3.6 Ω on lab-exp-speed12) cost up to
4, and PPO learned to hold the bit stuck (examples/python/ppo_labexp12.py).

At the end of the scenario's duration the episode is *truncated* (a time limit) and
``info["metrics"]`` has the run's metrics (the keys of ``stickslip run --json``). A run
that fails (diverged) is *terminated* with reward ``-failure_penalty`` and
``info["reason"]``.

Seeding: ``reset(seed=s)`` seeds ``self.np_random``, from which each episode draws the
sensor-noise seed; the same seed gives the same episode bit for bit.
"""

from __future__ import annotations

import math
import os
from typing import Any, Optional, Sequence

import gymnasium
import numpy as np
from gymnasium import spaces

from . import Scenario, Simulation, SimulationError, builtin_scenario, load_scenario

__all__ = ["StickSlipEnv", "ENV_IDS"]


class StickSlipEnv(gymnasium.Env):
    """One episode = one run of ``scenario`` (a Scenario, a path, or with ``builtin`` the
    name of a scenario built into the package; ``overrides`` as for ``load_scenario``),
    one step = one controller sample. See the module docs for the observation, action,
    reward and episode end."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        scenario: Any = None,
        overrides: Optional[Any] = None,
        builtin: Optional[str] = None,
        tracking_weight: float = 1.0,
        stick_weight: float = 1.0,
        effort_weight: float = 0.0,
        target_speed: Optional[float] = None,
        action_scale: Optional[float] = None,
        observation_bound: float = 10.0,
        failure_penalty: float = 100.0,
        error_clip: float = 1.0,
    ):
        super().__init__()
        if builtin is not None:
            if scenario is not None:
                raise ValueError("StickSlipEnv: pass either scenario or builtin, not both")
            self.scenario = builtin_scenario(builtin, overrides)
        elif isinstance(scenario, Scenario):
            if overrides:
                raise ValueError("StickSlipEnv(overrides): overrides apply to a scenario path; load the Scenario with them instead")
            self.scenario = scenario
        elif scenario is None:
            raise ValueError("StickSlipEnv(scenario): give a Scenario, a path, or builtin=NAME")
        else:
            self.scenario = load_scenario(os.fspath(scenario), overrides)
        sc = self.scenario
        omega = sc.speed_ref if sc.speed_ref is not None else target_speed
        if omega is None or not math.isfinite(omega) or omega == 0.0:
            raise ValueError(
                f"{sc.file}: StickSlipEnv needs a non-zero speed reference for the tracking reward: "
                "set operation.speed_ref in the scenario or pass target_speed (rad/s)"
            )
        self._omega0 = abs(float(omega))
        self._target = float(target_speed) if target_speed is not None else None
        self.tracking_weight = float(tracking_weight)
        self.stick_weight = float(stick_weight)
        self.effort_weight = float(effort_weight)
        self.failure_penalty = float(failure_penalty)
        self.error_clip = float(error_clip)
        if not (math.isfinite(self.error_clip) and self.error_clip > 0.0):
            raise ValueError(f"StickSlipEnv(error_clip): {error_clip} must be finite and > 0")

        ctx = sc.control_context()
        self.u_hold = float(sc.holding_input(self._omega0))
        self.u_scale = float(action_scale) if action_scale is not None else self.u_hold
        if not (math.isfinite(self.u_scale) and self.u_scale > 0.0):
            raise ValueError(f"StickSlipEnv(action_scale): {self.u_scale} must be finite and > 0")
        self.action_space = spaces.Box(low=-1.0, high=1.0, shape=(1,), dtype=np.float32)

        self._t_scale = ctx.k_m * self.u_hold
        self._wob_scale = sc.wob if sc.wob > 0.0 else 1.0
        self._bound = float(observation_bound)
        names = ["surface_speed", "surface_torque", "motor_torque", "wob"]
        self._sensor = sc.has_bit_speed_sensor
        if self._sensor:
            names.append("bit_speed")
        self._has_ref = sc.speed_ref is not None
        if self._has_ref:
            names.append("speed_ref")
        self.observation_names: Sequence[str] = tuple(names)
        self._obs_args = (self._omega0, self._t_scale, self._wob_scale, self._bound)
        self.observation_space = spaces.Box(-self._bound, self._bound, shape=(len(names),), dtype=np.float32)

        self._sim: Optional[Simulation] = None
        self._obs: Optional[np.ndarray] = None
        self._done = True

    # -- helpers ---------------------------------------------------------------------
    def _reward(self, w_b: float, omega: float, stuck: float, a: float) -> float:
        e = min(max((w_b - omega) / abs(omega), -self.error_clip), self.error_clip)
        return -(self.tracking_weight * e * e + self.stick_weight * stuck + self.effort_weight * a * a)

    def command(self, action) -> float:
        """The motor input u an action stands for: u_hold + a * u_scale (a clipped to [-1, 1])."""
        a = float(np.asarray(action, dtype=np.float64).reshape(-1)[0])
        return self.u_hold + min(max(a, -1.0), 1.0) * self.u_scale

    # -- gymnasium API ---------------------------------------------------------------
    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None):
        super().reset(seed=seed)
        sensor_seed = int(self.np_random.integers(0, 2**63 - 1))
        self._sim = Simulation(self.scenario, seed=sensor_seed)
        self._done = False
        self._obs = self._sim.gym_observation_at(*self._obs_args)
        return self._obs.copy(), {"t": 0.0}

    def step(self, action):
        if self._done or self._sim is None:
            raise RuntimeError("step() called on a finished episode: call reset() first")
        a = min(max(float(action[0]), -1.0), 1.0)
        try:
            obs, ref, t, w_b, stuck = self._sim.gym_step(self.u_hold + a * self.u_scale, *self._obs_args)
        except SimulationError as e:
            self._done = True
            return self._obs.copy(), -self.failure_penalty, True, False, {"t": self._sim.t, "reason": str(e)}
        self._obs = obs
        r = self._reward(w_b, ref if ref == ref else self._target, stuck, a)
        if self._sim.done:
            self._done = True
            return obs.copy(), r, False, True, {"t": t, "metrics": self._sim.metrics()}
        return obs.copy(), r, False, False, {"t": t}

    @property
    def simulation(self) -> Optional[Simulation]:
        """The episode's Simulation (its trace, truth and metrics)."""
        return self._sim

    def close(self):
        self._sim = None
        super().close()


#: The registered environment ids and what they run.
ENV_IDS = {
    # Ts = 0.1 s (the scenario's 10 ms is the rig's own loop): acting every 10 ms, an
    # action's effect on the bit shows hundreds of steps later (stick-slip period 8.5 s),
    # beyond PPO's discount horizon (gamma 0.99: ~100 steps); at 0.1 s it spans the period.
    # 20 s = 200 steps.
    "stickslip/LabExp12-v0": dict(
        builtin="lab-exp-speed12",
        overrides={"sim.duration": 20.0, "sim.window": [0.0, 20.0], "sim.sample_time": 0.1},
    ),
    "stickslip/FieldDownhole-v0": dict(
        builtin="field-downhole-delay", overrides={"sim.duration": 60.0, "sim.window": [0.0, 60.0]}
    ),
    "stickslip/StickSlip-v0": dict(),
}


def _register() -> None:
    for env_id, kwargs in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(id=env_id, entry_point="stickslip.gym:StickSlipEnv", kwargs=kwargs)


_register()

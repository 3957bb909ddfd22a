"""The simulated vehicle: a kinematic bicycle on the rear axle with actuator limits.

State ``(x, y, yaw, v, δ, a, gear)``: the rear-axle pose (m, m, rad; DESIGN §1 frame), the
signed speed ``v`` (m/s, negative when backing up), the front-wheel angle ``δ`` (rad, positive
turns left), the actual longitudinal acceleration ``a = dv/dt`` (m/s², signed like ``v``) and
the gear (+1 forward, −1 reverse). Controls: an acceleration command (m/s², signed) and a
front-wheel angle command (rad). The motion is

    ẋ = v cos ψ,   ẏ = v sin ψ,   ψ̇ = v tan δ / L

with ``L`` the wheelbase. The actuators are rate limited: the wheel angle moves towards its
command at most at ``max_steer_rate`` and stays within ``±max_steer`` (``tan δ_max = L / R_min``:
the vehicle's own turning limit), and the acceleration moves towards its command at most at
``max_jerk`` and stays within ``±max_accel``. The drive train cannot push against its gear: in
forward gear ``v ∈ [0, max_speed]``, in reverse ``v ∈ [−max_speed, 0]`` (a governor limits the
pull along the gear to ``sqrt(max_jerk · (max_speed − |v|))`` so the acceleration ramps to
zero as the speed reaches ``max_speed``; a hard cap backs it up); speed that would cross
zero stops at zero and the brake holds the car there (``a = 0``) until the command pulls along
the gear again. So the sign of ``v`` only changes through a stop, and the gear only changes at
standstill (:class:`VehicleSimulator` refuses a shift while moving).

Each step of ``dt`` holds the commands and integrates ``substeps`` sub-steps: the actuators
follow their rate limits exactly at the sub-step ends, the speed is the trapezoid of the
acceleration, and the pose moves along the exact arc (:func:`multipark.geometry.exact_arc`) of
the sub-step's driven length at the curvature of its mean wheel angle. With constant inputs that
is the exact arc, so a constant curvature at constant speed lands on the analytic pose (to
rounding) and on the RK2 chunk integration to its own error.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, replace

import numpy as np

from multipark.vehicle import DEFAULT_VEHICLE, Vehicle


@dataclass(frozen=True)
class SimConfig:
    """Step, actuator limits, delay and noise of the simulated vehicle."""

    dt: float = 0.05  # simulation step [s] (20 Hz)
    substeps: int = 5  # integration sub-steps per step (10 ms each at 20 Hz)
    max_steer: float | None = None  # front-wheel angle limit [rad]; None: atan(wheelbase / R_min) (0.611 rad)
    # Front-wheel angle rate [rad/s]. 0.5 rad/s is an electric power steering in its parking mode:
    # with 35° of lock and about 3 steering-wheel turns lock to lock (ratio ~15) it is ~440°/s at the
    # steering wheel; lock to lock (2 × 0.611 rad) takes 2.4 s.
    max_steer_rate: float = 0.5
    max_accel: float = 2.0  # |a| bound [m/s²]: firm but not emergency braking at parking speed
    max_jerk: float = 4.0  # |da/dt| bound while moving [m/s³]
    max_speed: float = 2.5  # |v| bound [m/s] (9 km/h)
    delay_steps: int = 0  # actuator delay: a command acts this many steps after it is given
    steer_noise: float = 0.0  # std of Gaussian noise added to each wheel-angle command [rad]
    accel_noise: float = 0.0  # std of Gaussian noise added to each acceleration command [m/s²]
    seed: int = 0  # seed of the noise generator

    def steer_limit(self, vehicle: Vehicle) -> float:
        """The front-wheel angle limit [rad] for ``vehicle``."""
        return float(vehicle.max_steer if self.max_steer is None else self.max_steer)


@dataclass(frozen=True)
class VehicleState:
    """The simulated vehicle at time ``t``."""

    t: float = 0.0  # time [s]
    x: float = 0.0  # rear-axle centre [m]
    y: float = 0.0  # rear-axle centre [m]
    yaw: float = 0.0  # heading [rad], continuous (not wrapped)
    v: float = 0.0  # signed speed [m/s]
    steer: float = 0.0  # front-wheel angle [rad]
    accel: float = 0.0  # actual acceleration dv/dt [m/s²]
    gear: int = 1  # +1 forward, -1 reverse

    @classmethod
    def at_rest(cls, pose, gear: int = 1, steer: float = 0.0, t: float = 0.0) -> VehicleState:
        """A vehicle standing at ``pose`` ``(3,)`` in ``gear``."""
        x, y, yaw = (float(p) for p in np.asarray(pose, dtype=float)[:3])
        return cls(t=float(t), x=x, y=y, yaw=yaw, v=0.0, steer=float(steer), accel=0.0, gear=int(gear))

    def pose(self) -> np.ndarray:
        """``(3,)`` rear-axle pose ``[x, y, yaw]``."""
        return np.array([self.x, self.y, self.yaw])

    def row(self) -> list[float]:
        """The drive file's trajectory row ``[t, x, y, yaw, v, steer, gear]`` (DESIGN §2)."""
        return [self.t, self.x, self.y, self.yaw, self.v, self.steer, float(self.gear)]

    @property
    def standstill(self) -> bool:
        """True when the vehicle does not move."""
        return self.v == 0.0


class GearChangeError(ValueError):
    """A gear change was asked for while the vehicle moves."""


def _clip(x: float, lo: float, hi: float) -> float:
    return lo if x < lo else hi if x > hi else x


class BicycleModel:
    """The deterministic vehicle model: limits and integration, no delay, no noise.

    Args:
        vehicle: wheelbase and turning limit.
        config: step and limits (``delay_steps``, the noise and ``seed`` are not used here).
    """

    def __init__(self, vehicle: Vehicle = DEFAULT_VEHICLE, config: SimConfig | None = None):
        self.vehicle = vehicle
        self.config = config or SimConfig()
        self.max_steer = self.config.steer_limit(vehicle)

    def step(self, state: VehicleState, accel_cmd: float, steer_cmd: float, dt: float | None = None) -> VehicleState:
        """Advance ``state`` by one step with the commands held.

        Args:
            state: the vehicle now.
            accel_cmd: acceleration command [m/s²], signed like ``v`` (clipped to ±max_accel).
            steer_cmd: front-wheel angle command [rad] (clipped to ±max_steer).
            dt: step [s]; the config's ``dt`` when None.

        Returns:
            The state after the step (same gear).
        """
        c = self.config
        dt = c.dt if dt is None else float(dt)
        n = max(int(c.substeps), 1)
        h = dt / n
        wb = self.vehicle.wheelbase
        g = 1.0 if state.gear > 0 else -1.0
        dmax, vmax, amax = self.max_steer, c.max_speed, c.max_accel
        steer_cmd = _clip(float(steer_cmd), -dmax, dmax)
        accel_cmd = _clip(float(accel_cmd), -amax, amax)
        dd, da = c.max_steer_rate * h, c.max_jerk * h
        x, y, psi, v, d, a = state.x, state.y, state.yaw, state.v, state.steer, state.accel
        for _ in range(n):
            d_new = d + _clip(steer_cmd - d, -dd, dd)
            if v == 0.0 and g * accel_cmd <= 0.0:  # held by the brake
                a_new, v_new = 0.0, 0.0
            else:
                # governor: pull along the gear no harder than what ramps to 0 at max_speed at half the jerk limit
                room = max(vmax - g * v, 0.0)
                target = g * min(g * accel_cmd, math.sqrt(c.max_jerk * room))
                a_new = _clip(a + _clip(target - a, -da, da), -amax, amax)
                v_new = v + 0.5 * h * (a + a_new)
                if g * v_new <= 0.0:  # the speed reaches zero: stop and hold
                    v_new, a_new = 0.0, 0.0
                elif g * v_new > vmax:
                    v_new, a_new = g * vmax, 0.0 if g * a_new > 0.0 else a_new
            length = 0.5 * h * (v + v_new)
            if length != 0.0:
                kappa = math.tan(0.5 * (d + d_new)) / wb
                half = 0.5 * length * kappa
                chord = length * (math.sin(half) / half if abs(half) > 1e-12 else 1.0)
                x += chord * math.cos(psi + half)
                y += chord * math.sin(psi + half)
                psi += 2.0 * half
            d, v, a = d_new, v_new, a_new
        return VehicleState(t=state.t + dt, x=x, y=y, yaw=psi, v=v, steer=d, accel=a, gear=state.gear)


class VehicleSimulator:
    """The simulated vehicle as a controller sees it: the model plus gear logic, delay and noise.

    Commands pass through a queue of ``delay_steps`` steps (filled at the start with "hold":
    full brake and the wheel angle the car has), then get Gaussian noise (seeded, per
    simulator) and then the model's limits, so the limits hold whatever the noise.

    Args:
        start: the initial state.
        vehicle: the vehicle.
        config: step, limits, delay and noise.
    """

    def __init__(self, start: VehicleState, vehicle: Vehicle = DEFAULT_VEHICLE, config: SimConfig | None = None):
        self.model = BicycleModel(vehicle, config)
        self.config = self.model.config
        self.state = start
        self._rng = np.random.default_rng(self.config.seed)
        hold = (-float(start.gear) * self.config.max_accel, start.steer)  # full brake, the wheels as they are
        self._queue: deque[tuple[float, float]] = deque([hold] * max(int(self.config.delay_steps), 0))

    def pending(self) -> list[tuple[float, float]]:
        """The commands given but not yet acting, oldest first: ``[(accel, steer), ...]``."""
        return list(self._queue)

    def shift(self, gear: int) -> VehicleState:
        """Put the vehicle in ``gear`` (+1 or −1); queued acceleration commands become full brake.

        Raises:
            GearChangeError: the vehicle moves and ``gear`` differs from the current one.
        """
        gear = 1 if gear > 0 else -1
        if gear != self.state.gear:
            if not self.state.standstill:
                raise GearChangeError(f"gear change to {gear:+d} while moving at {self.state.v:.3f} m/s")
            self.state = replace(self.state, gear=gear, accel=0.0)
            # queued acceleration commands of the old gear (their sign meant the old direction)
            # become full brake in the new one, so the car holds; queued wheel angles stay
            hold = -gear * self.config.max_accel
            self._queue = deque((hold, d) for _, d in self._queue)
        return self.state

    def step(self, accel_cmd: float, steer_cmd: float) -> VehicleState:
        """Give one step's commands and advance the vehicle by ``dt``.

        Args:
            accel_cmd: acceleration command [m/s²], signed like the speed.
            steer_cmd: front-wheel angle command [rad].

        Returns:
            The new state.
        """
        cmd = (float(accel_cmd), float(steer_cmd))
        if self._queue:
            self._queue.append(cmd)
            cmd = self._queue.popleft()
        a, d = cmd
        c = self.config
        if c.accel_noise > 0.0:
            a += float(self._rng.normal(0.0, c.accel_noise))
        if c.steer_noise > 0.0:
            d += float(self._rng.normal(0.0, c.steer_noise))
        self.state = self.model.step(self.state, a, d)
        return self.state

"""The synthetic street: ego trajectory, road users with their own motion, parked and standing objects.

World frame: X right, Y down, Z forward along the road, ground at Y = 0 (so heights are negative Y). The ego
vehicle drives along +Z in the right lane; the rectified left event camera (camRect0) is the reference camera.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, cast

import numpy as np
from numpy.typing import NDArray

from dsecmod.synth.linalg import matmul

CAMERA_HEIGHT_M = 1.35
EGO_LANE_X = 1.75
STREET_HALF_WIDTH_M = 12.0  # facades stand at X = +-12 m
MOVING_MIN_SPEED_M_S = 0.5  # a box is labelled moving when its road user moves at least this fast

# class -> (width seen from front/back, length seen from the side, height, speed range m/s)
CLASS_GEOMETRY: dict[str, tuple[float, float, float, tuple[float, float]]] = {
    "car": (1.8, 4.5, 1.5, (6.0, 13.0)),
    "truck": (2.5, 8.0, 3.3, (5.0, 10.0)),
    "bus": (2.55, 12.0, 3.1, (5.0, 10.0)),
    "train": (2.65, 30.0, 3.4, (6.0, 11.0)),
    "pedestrian": (0.55, 0.55, 1.75, (1.0, 1.8)),
    "cyclist": (0.6, 1.8, 1.75, (3.5, 6.5)),
    "motorcyclist": (0.8, 2.1, 1.55, (8.0, 15.0)),
    "others": (0.5, 1.1, 1.6, (2.0, 4.5)),
}


@dataclass(frozen=True)
class RoadUser:
    """A road user moving on a straight line at constant velocity between t_start and t_end (seconds).

    It is drawn as a vertical billboard facing the cameras (a plane of constant Z) of the given width and height,
    centred at (x, z) on the ground; `moving` is False for parked or standing objects.
    """

    track_id: int
    cls: str
    facing: str  # 'front', 'back' or 'side': which face the texture shows
    width_m: float
    height_m: float
    x0: float
    z0: float
    vx: float
    vz: float
    t_start: float
    t_end: float
    moving: bool
    follows_ego: float | None = None  # a lead vehicle: stays this many metres ahead of the ego camera

    def active(self, t: float) -> bool:
        return self.t_start <= t <= self.t_end

    def position(self, t: float, ego: EgoTrajectory) -> tuple[float, float]:
        if self.follows_ego is not None:
            gap = self.follows_ego + 4.0 * np.sin(0.35 * ego.moving_time_at(t) + self.track_id)  # stops with the ego
            return self.x0, float(ego.position(t)[2]) + gap
        dt = t - self.t_start
        return self.x0 + self.vx * dt, self.z0 + self.vz * dt

    def speed(self, t: float, ego: EgoTrajectory) -> float:
        """Speed over the ground (m/s) at time t: what decides whether a box of it is labelled moving."""
        if not self.moving:
            return 0.0
        if self.follows_ego is not None:
            dt = 1e-3
            return abs(self.position(t + dt, ego)[1] - self.position(t - dt, ego)[1]) / (2 * dt)
        return float(np.hypot(self.vx, self.vz))

    def corners(self, t: float, ego: EgoTrajectory) -> np.ndarray:
        """World corners of the billboard (4, 3): top-left, top-right, bottom-right, bottom-left."""
        x, z = self.position(t, ego)
        w, h = self.width_m / 2, self.height_m
        return np.array([[x - w, -h, z], [x + w, -h, z], [x + w, 0.0, z], [x - w, 0.0, z]])


MANOEUVRES = ("straight", "stop", "curve", "stop+curve")
STOP_RAMP_S = 2.5  # braking and pulling away each take this long (cosine ramps: at most ~6 m/s2 at 10 m/s)
STOP_HOLD_S = 1.5  # standing still in between: the static world gives no events
STOP_MIN_SECONDS = 8.0
CURVE_SECONDS = 4.5  # the S-bend at the mean speed: the heading sweeps +-CURVE_YAW_DEG and back
CURVE_YAW_DEG = 8.0
CURVE_MIN_SECONDS = 5.0


def auto_manoeuvres(seed: int, seconds: float) -> str:
    """The default drive of a seed: seed mod 4 picks stop+curve, curve, stop or straight, each where it fits."""
    wanted = MANOEUVRES[(3, 2, 1, 0)[seed % 4]]
    stop = "stop" in wanted and seconds >= STOP_MIN_SECONDS
    curve = "curve" in wanted and seconds >= CURVE_MIN_SECONDS
    return {(False, False): "straight", (True, False): "stop", (False, True): "curve", (True, True): "stop+curve"}[
        (stop, curve)
    ]


class EgoTrajectory:
    """Smooth ego motion sampled every millisecond: speed changes, lane keeping, suspension pitch and roll, and
    the manoeuvres that make ego-motion hard: a stop (the world goes still) and an S-bend (the image rotates).

    Sway, yaw wobble and road bumps run on the ego's moving time, so that they freeze while it stands.
    The street itself is straight: the S-bend is the heading sweeping out and back (a lane shift of about 1.5 m),
    which gives the events the rotational flow of a curve.
    """

    def __init__(
        self, rng: np.random.Generator, seconds: float, speed_range: tuple[float, float], manoeuvres: str = "straight"
    ) -> None:
        if manoeuvres not in MANOEUVRES:
            raise ValueError(f"unknown manoeuvres {manoeuvres!r}")
        dt = 1e-3
        n = int(np.ceil((seconds + 1.0) / dt)) + 1
        self.t = np.arange(n) * dt
        lo, hi = speed_range
        knots_t = np.arange(0, seconds + 4.0, 2.0)
        speed = np.interp(self.t, knots_t, rng.uniform(lo, hi, len(knots_t)))
        speed = np.convolve(speed, np.ones(500) / 500, mode="same")
        speed[:250] = speed[250]
        speed[-250:] = speed[-251]
        mean_speed = 0.5 * (lo + hi)
        self.stop_s: tuple[float, float] | None = None
        factor = np.ones_like(self.t)
        if "stop" in manoeuvres:  # brake from 20 % of the drive, stand, pull away
            t0 = 0.2 * seconds
            self.stop_s = (t0 + STOP_RAMP_S, t0 + STOP_RAMP_S + STOP_HOLD_S)
            factor = _stop_factor(self.t, t0)
        self.speed = speed * factor
        # the clock of everything that moves with the car (sway, wobble, bumps, the lead car's gap): it stands
        # still while the ego stands, and is the time itself on a drive without a stop
        self.moving_time = self.t if self.stop_s is None else np.concatenate([[0.0], np.cumsum(factor[1:] * dt)])
        tau = self.moving_time
        z = np.concatenate([[0.0], np.cumsum(self.speed[1:] * dt)]) + 5.0
        sway = 0.25 * np.sin(2 * np.pi * tau / rng.uniform(6, 10) + rng.uniform(0, 6.3))
        self.curve_z: tuple[float, float] | None = None
        bend = np.zeros_like(z)
        if "curve" in manoeuvres:  # an S: out to the left by `peak` metres and back over `length` metres
            length = CURVE_SECONDS * mean_speed
            start = float(np.interp(0.1 * seconds, self.t, z))
            self.curve_z = (start, start + length)
            peak = np.tan(np.deg2rad(CURVE_YAW_DEG)) * length / np.pi
            bend = -0.5 * peak * (1 - np.cos(np.clip((z - start) / length, 0.0, 1.0) * 2 * np.pi))
        self.x = EGO_LANE_X + sway + bend
        self.z = z
        driving = self.speed > 1e-6
        index = np.arange(n)
        slope = np.gradient(self.x[driving], z[driving])  # the heading follows the path; standing, it is kept
        slope = slope if driving.all() else np.interp(index, index[driving], slope)
        self.yaw = slope + np.deg2rad(0.6) * np.sin(2 * np.pi * tau / rng.uniform(4, 7))
        bumps = sum(a * np.sin(2 * np.pi * tau * f + rng.uniform(0, 6.3)) for a, f in ((0.25, 1.3), (0.1, 3.1)))
        self.pitch = np.deg2rad(bumps)
        self.roll = np.deg2rad(0.15 * np.sin(2 * np.pi * tau * 0.9 + rng.uniform(0, 6.3)))

    def moving_time_at(self, t: float) -> float:
        return self._at(self.moving_time, t)

    def _at(self, values: np.ndarray, t: float) -> float:
        return float(np.interp(t, self.t, values))

    def position(self, t: float) -> np.ndarray:
        """Camera centre of camRect0 in the world."""
        return np.array([self._at(self.x, t), -CAMERA_HEIGHT_M, self._at(self.z, t)])

    def rotation(self, t: float) -> NDArray[np.float64]:
        """World -> camRect0 rotation at time t (yaw about Y, then pitch about X, then roll about Z)."""
        yaw, pitch, roll = self._at(self.yaw, t), self._at(self.pitch, t), self._at(self.roll, t)
        cy, sy, cp, sp, cr, sr = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
        ry = np.array([[cy, 0, -sy], [0, 1, 0], [sy, 0, cy]], np.float64)
        rx = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]], np.float64)
        rz = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]], np.float64)
        return matmul(matmul(rz, rx), ry)

    def pose(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(R, t) with X_cam = R X_world + t for camRect0."""
        rotation = self.rotation(t)
        return rotation, -matmul(rotation, self.position(t))

    @property
    def max_z(self) -> float:
        return float(self.z[-1])


def plan_road_users(rng: np.random.Generator, seconds: float, ego: EgoTrajectory) -> list[RoadUser]:
    """Who is on the street: moving road users of every DSEC-MOD class arriving at random, each entering and
    leaving the view, and static ones (parked cars, standing people) labelled as not moving."""
    users: list[RoadUser] = []
    classes = list(CLASS_GEOMETRY)
    first = list(rng.permutation(classes))  # the first arrivals cover distinct classes (>= 3 types per sequence)

    def next_class() -> str:
        if first:
            return str(first.pop())
        return str(rng.choice(classes, p=[0.36, 0.08, 0.07, 0.03, 0.2, 0.13, 0.07, 0.06]))

    def add(**fields: Any) -> None:  # RoadUser's fields but track_id, which numbers them in order of arrival
        users.append(RoadUser(track_id=len(users) + 1, **fields))

    add(
        cls="car",
        facing="back",
        width_m=1.8,
        height_m=1.5,
        x0=EGO_LANE_X,
        z0=0.0,
        vx=0.0,
        vz=0.0,
        t_start=0.0,
        t_end=seconds + 1.0,
        moving=True,
        follows_ego=float(rng.uniform(14, 25)),
    )
    t = 0.0
    while t < seconds:
        already_there = len(first) > len(classes) - 3  # the first three are on their way when recording starts
        cls = next_class()
        lead = float(rng.uniform(0.3, 0.6)) if already_there else 0.0  # fraction of the crossing already done
        width, length, height, (v_lo, v_hi) = CLASS_GEOMETRY[cls]
        speed = float(rng.uniform(v_lo, v_hi))
        z_ego = float(ego.position(t)[2])
        scenario = rng.random()
        if already_there or cls in ("pedestrian", "others") and scenario < 0.5 or cls == "train" or scenario < 0.3:
            # crossing the street ahead, seen from the side, entering at one facade and leaving at the other
            direction = 1.0 if rng.random() < 0.5 else -1.0
            zc = z_ego + float(rng.uniform(14, 45))
            x_start = -direction * (STREET_HALF_WIDTH_M - 0.5 - length / 2)
            span = 2 * (STREET_HALF_WIDTH_M - 0.5) - length
            duration = max(span, 1.0) / speed
            t0 = t - lead * duration
            add(
                cls=cls,
                facing="side",
                width_m=length,
                height_m=height,
                x0=x_start,
                z0=zc,
                vx=direction * speed,
                vz=0.0,
                t_start=t0,
                t_end=t0 + duration,
                moving=True,
            )
        elif cls in ("pedestrian", "others"):
            side = 1.0 if rng.random() < 0.5 else -1.0
            direction = 1.0 if rng.random() < 0.5 else -1.0
            add(
                cls=cls,
                facing="front" if direction < 0 else "back",
                width_m=width,
                height_m=height,
                x0=side * float(rng.uniform(6.5, 10.5)),
                z0=z_ego + float(rng.uniform(8, 40)),
                vx=0.0,
                vz=direction * speed,
                t_start=t,
                t_end=t + 25.0,
                moving=True,
            )
        elif cls == "cyclist" and scenario < 0.7:
            add(
                cls=cls,
                facing="back",
                width_m=width,
                height_m=height,
                x0=4.5,
                z0=z_ego + float(rng.uniform(30, 60)),
                vx=0.0,
                vz=speed,
                t_start=t,
                t_end=t + 30.0,
                moving=True,
            )
        else:  # oncoming traffic in the left lane, seen from the front, passing the ego on its left
            add(
                cls=cls,
                facing="front",
                width_m=width,
                height_m=height,
                x0=-1.75 + float(rng.uniform(-0.3, 0.3)),
                z0=z_ego + float(rng.uniform(70, 110)),
                vx=0.0,
                vz=-speed,
                t_start=t,
                t_end=t + 12.0,
                moving=True,
            )
        t += 0.0 if already_there else float(rng.exponential(1.1))

    # static objects along the whole drive: parked cars on the left, people standing on the sidewalks
    z = 10.0
    while z < ego.max_z + 120:
        z += float(rng.uniform(6, 30))
        if rng.random() < 0.6:
            cls = "car" if rng.random() < 0.85 else "truck"
            width, _, height, _ = CLASS_GEOMETRY[cls]
            add(
                cls=cls,
                facing="back",
                width_m=width,
                height_m=height,
                x0=-4.5,
                z0=z,
                vx=0.0,
                vz=0.0,
                t_start=0.0,
                t_end=seconds + 1.0,
                moving=False,
            )
        if rng.random() < 0.3:
            width, _, height, _ = CLASS_GEOMETRY["pedestrian"]
            add(
                cls="pedestrian",
                facing="front",
                width_m=width,
                height_m=height,
                x0=float(rng.choice([-1.0, 1.0]) * rng.uniform(6.5, 10)),
                z0=z + 3,
                vx=0.0,
                vz=0.0,
                t_start=0.0,
                t_end=seconds + 1.0,
                moving=False,
            )
    return users


def _stop_factor(t: np.ndarray, start_s: float) -> np.ndarray:
    """1 before `start_s`, a cosine ramp down to 0 over STOP_RAMP_S, 0 for STOP_HOLD_S, a ramp back up to 1."""
    down = np.clip((t - start_s) / STOP_RAMP_S, 0.0, 1.0)
    up = np.clip((t - start_s - STOP_RAMP_S - STOP_HOLD_S) / STOP_RAMP_S, 0.0, 1.0)
    return cast(np.ndarray, 0.5 * (1 + np.cos(np.pi * down)) + 0.5 * (1 - np.cos(np.pi * up)))

"""Robot profiles: which servo drives which URDF joint, and how angles map to encoder ticks.

A profile (YAML under ``configs/robots/``) names the port, baud rate, protocol and, per servo,
the joint, bus ID, model, direction sign, zero offset, limits in degrees and velocity limit.
Loading checks it against itself, the servo model's range and the URDF; any contradiction is a
:class:`~mdot_live.core.errors.ConfigError` naming ``file:line``. An optional ``imu:`` entry names the
IMU device on the bus (``{id: 200, model: OpenCR-OP3}``, the OP3's sub-controller); without one the
robot has no IMU (``RobotProfile.imu`` is None).

Angle convention: ``ticks = center + direction * angle_rad * ticks_per_rad + zero_offset_ticks``,
with ``angle_rad`` the URDF joint angle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import yaml

from mdot_live.core.errors import ConfigError
from mdot_live.core.paths import CONFIG_DIR
from robot.tables import DEVICES, MODELS, DeviceTable, ModelTable

URDF_DIR = Path(__file__).resolve().parent / "urdf"
PROFILE_DIR = CONFIG_DIR / "robots"


@dataclass(frozen=True)
class ServoSpec:
    """One servo of a profile (angles in URDF convention)."""

    joint: str
    id: int
    model: ModelTable
    direction: int
    zero_offset_ticks: int
    min_deg: float
    max_deg: float
    velocity_limit_dps: float
    line: int = 0

    def to_ticks(self, angle_rad: float) -> int:
        t = self.model.center_ticks + self.direction * angle_rad * self.model.ticks_per_rad + self.zero_offset_ticks
        lo, hi = self.model.position_range_ticks
        return int(min(max(round(t), lo), hi))

    def to_rad(self, ticks: int) -> float:
        return (ticks - self.model.center_ticks - self.zero_offset_ticks) / (self.direction * self.model.ticks_per_rad)


@dataclass(frozen=True)
class ImuSpec:
    """The IMU device of a profile: its bus ID and control table (e.g. the OP3's OpenCR, ID 200)."""

    id: int
    model: DeviceTable
    line: int = 0


@dataclass(frozen=True)
class RobotProfile:
    """A robot: its servos in bus order, port settings, URDF and rest pose."""

    name: str
    path: Path
    protocol: float
    port: str
    baud_rate: int
    control_rate_hz: float
    urdf_path: Path
    servos: tuple[ServoSpec, ...]
    rest_pose_deg: dict[str, float] = field(default_factory=dict)
    calibration_path: Path | None = None
    imu: ImuSpec | None = None

    @property
    def joint_names(self) -> list[str]:
        return [s.joint for s in self.servos]

    @property
    def ids(self) -> list[int]:
        return [s.id for s in self.servos]

    @property
    def num_servos(self) -> int:
        return len(self.servos)

    def index(self, joint: str) -> int:
        for i, s in enumerate(self.servos):
            if s.joint == joint:
                return i
        raise KeyError(f"profile {self.name} has no joint {joint!r}")

    @property
    def lower_rad(self) -> np.ndarray:
        return np.radians([s.min_deg for s in self.servos])

    @property
    def upper_rad(self) -> np.ndarray:
        return np.radians([s.max_deg for s in self.servos])

    @property
    def velocity_limit_rad_s(self) -> np.ndarray:
        return np.radians([s.velocity_limit_dps for s in self.servos])

    def rest_pose_rad(self) -> np.ndarray:
        """Rest pose angles ``(n_servos,)`` (zero for joints the profile does not list)."""
        return np.radians([self.rest_pose_deg.get(s.joint, 0.0) for s in self.servos])

    def to_ticks(self, angles_rad: np.ndarray) -> list[int]:
        return [s.to_ticks(float(a)) for s, a in zip(self.servos, angles_rad)]

    def to_rad(self, ticks: list[int]) -> np.ndarray:
        return np.array([s.to_rad(int(t)) for s, t in zip(self.servos, ticks)])


class _LineLoader(yaml.SafeLoader):
    """SafeLoader that records the 1-based line of every mapping under ``__line__``."""


def _construct_mapping(loader: _LineLoader, node: yaml.MappingNode, deep: bool = False) -> dict:
    mapping = yaml.SafeLoader.construct_mapping(loader, node, deep=deep)
    mapping["__line__"] = node.start_mark.line + 1
    return mapping


_LineLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _construct_mapping)


def urdf_joint_limits(urdf_path: Path) -> dict[str, tuple[float, float]]:
    """Revolute joints of a URDF and their limits in degrees."""
    import xml.etree.ElementTree as ET

    try:
        root = ET.parse(urdf_path).getroot()
    except (OSError, ET.ParseError) as exc:
        raise ConfigError(f"{urdf_path}: cannot read URDF ({exc})") from exc
    out = {}
    for j in root.iter("joint"):
        if j.get("type") != "revolute":
            continue
        lim = j.find("limit")
        out[j.get("name")] = (math.degrees(float(lim.get("lower"))), math.degrees(float(lim.get("upper"))))
    return out


def resolve_profile_path(name_or_path: str | Path) -> Path:
    """A profile name (``op3``) or a path to a YAML file."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.exists():
        if not p.is_file():
            raise ConfigError(f"{p}: no such robot profile")
        return p
    cand = PROFILE_DIR / f"{name_or_path}.yaml"
    if not cand.is_file():
        known = ", ".join(sorted(q.stem for q in PROFILE_DIR.glob("*.yaml")))
        raise ConfigError(f"unknown robot profile {name_or_path!r} (known: {known}; or give a path)")
    return cand


def calibration_path_for(profile_path: Path) -> Path:
    """Where ``mdot robot calibrate`` writes the zero offsets: beside the profile."""
    return profile_path.with_name(profile_path.stem + ".calibration.yaml")


def load_profile(name_or_path: str | Path, *, calibration: bool = True) -> RobotProfile:
    """Load and check a robot profile (and its calibration file, if one exists beside it).

    Raises
    ------
    ConfigError
        Naming ``file:line`` for an unknown joint or model, a duplicate ID or joint, limits outside
        the servo's range or the URDF joint's range, a bad velocity limit or rest pose, or an
        ``imu`` entry with an unknown model, the other protocol, or an ID outside the range or
        taken by a servo.
    """
    path = resolve_profile_path(name_or_path)
    try:
        doc = yaml.load(path.read_text(), Loader=_LineLoader)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({exc})") from exc
    if not isinstance(doc, dict):
        raise ConfigError(f"{path}: a robot profile must be a mapping")

    def err(line: int, msg: str) -> ConfigError:
        return ConfigError(f"{path}:{line}: {msg}")

    top = doc["__line__"]
    for key in ("name", "protocol", "baud_rate", "servos"):
        if key not in doc:
            raise err(top, f"missing key {key!r}")
    protocol = float(doc["protocol"])
    if protocol not in (1.0, 2.0):
        raise err(top, f"protocol must be 1.0 or 2.0, got {doc['protocol']}")
    urdf_path = URDF_DIR / doc.get("urdf", "op3_like.urdf")
    if not urdf_path.is_file():
        urdf_path = path.parent / doc.get("urdf", "")
        if not urdf_path.is_file():
            raise err(top, f"URDF {doc.get('urdf')!r} not found in {URDF_DIR} or beside the profile")
    urdf_limits = urdf_joint_limits(urdf_path)
    max_id = 252 if protocol == 2.0 else 253

    servos: list[ServoSpec] = []
    seen_ids: dict[int, int] = {}
    seen_joints: dict[str, int] = {}
    for entry in doc["servos"]:
        line = entry.get("__line__", top) if isinstance(entry, dict) else top
        if not isinstance(entry, dict):
            raise err(line, "each servo must be a mapping")
        for key in ("joint", "id", "model", "min_deg", "max_deg", "velocity_limit_dps"):
            if key not in entry:
                raise err(line, f"servo is missing {key!r}")
        joint = str(entry["joint"])
        if joint not in urdf_limits:
            raise err(line, f"unknown joint {joint!r} (not in {urdf_path.name})")
        if joint in seen_joints:
            raise err(line, f"joint {joint!r} already driven by the servo on line {seen_joints[joint]}")
        sid = int(entry["id"])
        if not 0 <= sid <= max_id:
            raise err(line, f"servo {joint}: ID {sid} outside 0..{max_id}")
        if sid in seen_ids:
            raise err(line, f"servo {joint}: duplicate ID {sid} (also on line {seen_ids[sid]})")
        if entry["model"] not in MODELS:
            raise err(line, f"servo {joint}: unknown model {entry['model']!r} (known: {', '.join(MODELS)})")
        mdl = MODELS[entry["model"]]
        if mdl.protocol != protocol:
            raise err(line, f"servo {joint}: {mdl.name} speaks Protocol {mdl.protocol}, profile says {protocol}")
        direction = int(entry.get("direction", 1))
        if direction not in (1, -1):
            raise err(line, f"servo {joint}: direction must be 1 or -1, got {entry.get('direction')}")
        lo, hi = float(entry["min_deg"]), float(entry["max_deg"])
        if not lo < hi:
            raise err(line, f"servo {joint}: min_deg {lo} is not below max_deg {hi}")
        ulo, uhi = urdf_limits[joint]
        if lo < ulo - 1e-6 or hi > uhi + 1e-6:
            raise err(line, f"servo {joint}: limits [{lo}, {hi}] deg outside the URDF range [{ulo:.1f}, {uhi:.1f}]")
        spec = ServoSpec(joint, sid, mdl, direction, int(entry.get("zero_offset_ticks", 0)), lo, hi,
                         float(entry["velocity_limit_dps"]), line)
        _check_ticks(spec, err)
        if not 0 < spec.velocity_limit_dps <= mdl.max_speed_dps:
            raise err(line, f"servo {joint}: velocity_limit_dps {spec.velocity_limit_dps} outside "
                            f"(0, {mdl.max_speed_dps:.0f}] for {mdl.name}")
        seen_ids[sid] = line
        seen_joints[joint] = line
        servos.append(spec)
    if not servos:
        raise err(top, "no servos")

    rest = doc.get("rest_pose_deg") or {}
    rest_line = rest.get("__line__", top) if isinstance(rest, dict) else top
    rest = {k: float(v) for k, v in rest.items() if k != "__line__"}
    by_joint = {s.joint: s for s in servos}
    for j, a in rest.items():
        if j not in by_joint:
            raise err(rest_line, f"rest pose names joint {j!r}, which no servo drives")
        if not by_joint[j].min_deg <= a <= by_joint[j].max_deg:
            raise err(rest_line, f"rest pose {j} = {a} deg outside its limits")

    imu = _parse_imu(doc.get("imu"), top, protocol, max_id, seen_ids, err)

    profile = RobotProfile(
        name=str(doc["name"]), path=path, protocol=protocol, port=str(doc.get("port", "/dev/ttyUSB0")),
        baud_rate=int(doc["baud_rate"]), control_rate_hz=float(doc.get("control_rate_hz", 50.0)),
        urdf_path=urdf_path, servos=tuple(servos), rest_pose_deg=rest, imu=imu,
    )
    cal = calibration_path_for(path)
    if calibration and cal.is_file():
        profile = apply_calibration(profile, cal)
    return profile


def _parse_imu(entry, top: int, protocol: float, max_id: int, servo_ids: dict[int, int], err) -> ImuSpec | None:
    """The optional ``imu: {id, model}`` entry (None when absent or null)."""
    if entry is None:
        return None
    if not isinstance(entry, dict):
        raise err(top, "imu must be a mapping {id: ..., model: ...}")
    line = entry.get("__line__", top)
    for key in ("id", "model"):
        if key not in entry:
            raise err(line, f"imu is missing {key!r}")
    name = str(entry["model"])
    if name not in DEVICES:
        raise err(line, f"imu: unknown model {name!r} (known: {', '.join(DEVICES)})")
    dev = DEVICES[name]
    if dev.protocol != protocol:
        raise err(line, f"imu: {dev.name} speaks Protocol {dev.protocol}, profile says {protocol}")
    try:
        dxl_id = int(entry["id"])
    except (TypeError, ValueError):
        raise err(line, f"imu: ID must be an integer, got {entry['id']!r}") from None
    if not 0 <= dxl_id <= max_id:
        raise err(line, f"imu: ID {dxl_id} outside 0..{max_id}")
    if dxl_id in servo_ids:
        raise err(line, f"imu: ID {dxl_id} is also the servo on line {servo_ids[dxl_id]}")
    return ImuSpec(dxl_id, dev, line)


def _check_ticks(spec: ServoSpec, err) -> None:
    lo_t, hi_t = spec.model.position_range_ticks
    for a in (spec.min_deg, spec.max_deg):
        t = spec.model.center_ticks + spec.direction * math.radians(a) * spec.model.ticks_per_rad + spec.zero_offset_ticks
        if not lo_t - 0.5 <= t <= hi_t + 0.5:
            raise err(spec.line, f"servo {spec.joint}: limit {a} deg is tick {t:.0f}, outside the "
                                 f"{spec.model.name} range {lo_t}..{hi_t}")


def apply_calibration(profile: RobotProfile, cal_path: Path) -> RobotProfile:
    """Replace zero offsets by those of a calibration file (``zero_offset_ticks: {joint: ticks}``)."""
    try:
        doc = yaml.load(cal_path.read_text(), Loader=_LineLoader) or {}
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"{cal_path}: cannot read calibration ({exc})") from exc
    offsets = doc.get("zero_offset_ticks") or {}
    line = offsets.get("__line__", 1) if isinstance(offsets, dict) else 1
    by_joint = {s.joint: s for s in profile.servos}
    servos = list(profile.servos)
    for joint, ticks in offsets.items():
        if joint == "__line__":
            continue
        if joint not in by_joint:
            raise ConfigError(f"{cal_path}:{line}: calibration names joint {joint!r}, not in profile {profile.name}")
        i = profile.index(joint)
        servos[i] = replace(servos[i], zero_offset_ticks=int(ticks))
        _check_ticks(servos[i], lambda _l, m: ConfigError(f"{cal_path}:{line}: {m}"))
    return replace(profile, servos=tuple(servos), calibration_path=cal_path)


def save_calibration(profile: RobotProfile, offsets_ticks: dict[str, int]) -> Path:
    """Write zero offsets beside the profile; later loads pick them up."""
    path = calibration_path_for(profile.path)
    doc = {"profile": profile.name, "zero_offset_ticks": {k: int(v) for k, v in offsets_ticks.items()}}
    tmp = path.with_name(path.name + ".part")
    tmp.write_text("# written by `mdot robot calibrate`: encoder ticks at the zero pose minus the centre\n"
                   + yaml.safe_dump(doc, sort_keys=False))
    tmp.replace(path)
    return path

"""Rig files: TOML validated against one pydantic schema, the single place where defaults are written down.

What must hold:
- Unknown keys and wrong types fail with :class:`ConfigError`, whose message names the file, the dotted key and
  the expected type (the CLI prints it on one line and exits with status 2). So does a file that cannot be read
  as UTF-8 TOML (a directory, binary data).
- What ``config check`` accepts starts (the environment aside: ports free, devices plugged in): the schema
  bounds every safety-relevant key (:mod:`.daemons`; no NaN or infinity anywhere), and :func:`parse_rig` checks
  what spans sections: every task rate divides the base rate, the watchdog timeout lies between one command
  period and 1000 ms. Which daemons a file can start is :func:`startable_roles`: a daemon with a device of
  each kind it needs that its section names (a file with no device of a kind a daemon needs is simply not for
  that daemon; one with a device of the kind that the section does not name is an error, which ``config
  check`` reports and :func:`check_role` raises before a daemon opens anything). :func:`load_rig` also checks
  what needs the file's folder: each ``zenoh_config`` file and the EMG calibration exist, every section's
  endpoints and ``[transport] overrides`` make a valid zenoh configuration, and a client-mode daemon has a
  router to connect to.
- Every field has a default and a description; ``teleimpedance config defaults`` prints them as TOML and
  ``docs/config.md`` is generated from the same schema (a test keeps it in sync).
- Device tables are ``[devices.<name>]`` with ``kind``, ``driver`` and a ``[devices.<name>.settings]`` table that
  the driver's own ``Settings`` model validates (every driver declares one: docs/hal.md).
"""

from __future__ import annotations

import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from teleimpedance.runtime.apps.config.daemons import MAX_COMMAND_TIMEOUT_MS, FollowerConfig, MasterConfig
from teleimpedance.runtime.apps.config.rates import rate_problem
from teleimpedance.runtime.apps.usage import UsageError
from teleimpedance.runtime.hal.registry import KINDS
from teleimpedance.runtime.transport.config import TransportConfig


class ConfigError(UsageError):
    """An invalid rig file; ``str()`` is the one-line message for the user (a usage error: exit status 2)."""

    def __init__(self, path: str | Path, key: str, message: str) -> None:
        self.path, self.key = str(path), key
        super().__init__(f"{path}: {key}: {message}" if key else f"{path}: {message}")


class Section(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, validate_default=True, allow_inf_nan=False)


class RigInfo(Section):
    name: str = Field(
        "demo", description="Rig name; the zenoh key space is teleimpedance/<name>/...", pattern=r"^[A-Za-z0-9_\-]+$"
    )
    description: str = Field("", description="Free text shown in status lines and reports.")


class SchedulerConfig(Section):
    rate_hz: int = Field(1000, gt=0, le=20000, description="Base rate of the control loop, Hz.")
    clock: Literal["real", "virtual"] = Field(
        "real", description='"real" = CLOCK_MONOTONIC; "virtual" = lockstep simulation as fast as possible.'
    )
    spin_us: int = Field(
        50,
        ge=0,
        le=1000,
        description="Wake this early and busy-wait to the deadline (0 = off); measured in docs/scheduler.md.",
    )
    warn_lateness_us: float = Field(
        200.0, gt=0, description="Wake-up lateness p99 above this is reported as a warning."
    )
    warn_execution_us: float = Field(300.0, gt=0, description="Tick execution p99 above this is reported as a warning.")
    status_hz: float = Field(2.0, ge=0.1, le=50, description="Rate of the status line printed by daemons.")
    phase_align: bool = Field(
        True,
        description="Followers move their tick grid (a few µs a tick) so commands arrive just before a tick "
        "instead of waiting up to a period (docs/scheduler.md); real clock only. On the demo it takes the "
        "one-way p50 from 0.43 to 0.30 ms and makes it independent of the start-up phase, for 2 % of commands "
        "one tick later by design (docs/benchmarks.md).",
    )


class RtConfig(Section):
    sched_fifo_priority: int = Field(0, ge=0, le=99, description="SCHED_FIFO priority for the loop thread; 0 = off.")
    cpu_affinity: list[Annotated[int, Field(ge=0, le=4095)]] | Literal["auto"] = Field(
        default_factory=list,
        description='CPUs to pin the loop thread to; [] = off; "auto" = the placement policy for the machine\'s '
        "core count (docs/rt.md).",
    )
    mlockall: bool = Field(False, description="Lock all pages in RAM (needs CAP_IPC_LOCK / LimitMEMLOCK).")
    timer_slack_ns: int = Field(1, ge=0, description="Timer slack of the loop thread in ns; 0 = leave the default.")
    gc: Literal["slack", "disabled", "normal"] = Field(
        "slack",
        description='"slack": gc.freeze(), then the generation that is due collected only in slack time '
        '(an overrun it causes is counted); "disabled": never; "normal": as Python does.',
    )
    cpu_latency_us: int = Field(
        -1,
        ge=-1,
        le=1000,
        description="CPU latency request held on /dev/cpu_dma_latency while the daemon runs (0 = no deep idle "
        "states); -1 = none.",
    )
    zenoh_fifo_priority: int = Field(
        0,
        ge=0,
        le=98,
        description="SCHED_FIFO priority for zenoh's own threads (set after the session opens, and for threads "
        "it starts later); 0 = leave them alone. Must be below sched_fifo_priority.",
    )


class RtSection(RtConfig):
    """``[rt]``: the keys for every daemon of the file; ``[rt.follower]``/``[rt.master]``: the same keys for
    that daemon only. Rule: a key in ``[rt.<role>]`` wins over the same key in ``[rt]``, which wins over the
    default (an old file with only ``[rt]`` gives both daemons the same setup, as before)."""

    follower: RtConfig = Field(default_factory=RtConfig, description="any [rt] key, for the follower only")
    master: RtConfig = Field(default_factory=RtConfig, description="any [rt] key, for the master only")

    def for_role(self, role: str) -> RtConfig:
        """The resolved ``[rt]`` of the ``role`` daemon: its own table's keys over the shared ones."""
        own: RtConfig = getattr(self, role)
        merged = {k: getattr(self, k) for k in RtConfig.model_fields}
        merged.update({k: getattr(own, k) for k in own.model_fields_set})
        return RtConfig.model_validate(merged)

    def shared(self) -> RtConfig:
        """The ``[rt]`` keys alone (what a caller without a daemon role gets)."""
        return RtConfig.model_validate({k: getattr(self, k) for k in RtConfig.model_fields})

    def key_of(self, role: str, key: str) -> str:
        """The dotted key a resolved value came from (for error messages)."""
        return f"rt.{role}.{key}" if key in getattr(self, role).model_fields_set else f"rt.{key}"


class DeviceConfig(Section):
    kind: Literal["hand", "emg", "stylus", "glove", "arm", "dual_arm", "skeleton"] = Field(
        description="Device kind (HAL contract)."
    )
    driver: str = Field(description='Driver type name, e.g. "sim", "inspire-serial" (see `teleimpedance devices`).')
    settings: dict[str, Any] = Field(default_factory=dict, description="Driver settings (validated by the driver).")


class RigConfig(Section):
    rig: RigInfo = Field(default_factory=RigInfo)
    scheduler: SchedulerConfig = Field(default_factory=SchedulerConfig)
    rt: RtSection = Field(default_factory=RtSection)
    transport: TransportConfig = Field(default_factory=TransportConfig)
    follower: FollowerConfig = Field(default_factory=FollowerConfig)
    master: MasterConfig = Field(default_factory=MasterConfig)
    devices: dict[str, DeviceConfig] = Field(default_factory=dict, description="Devices by name.")


assert set(KINDS) == {"hand", "emg", "stylus", "glove", "arm", "dual_arm", "skeleton"}


def _type_name(err: dict) -> str:
    kind = err.get("type", "")
    return {
        "int_type": "an integer",
        "int_parsing": "an integer",
        "float_type": "a number",
        "float_parsing": "a number",
        "bool_type": "true or false",
        "bool_parsing": "true or false",
        "string_type": "a string",
        "list_type": "a list",
        "dict_type": "a table",
        "model_type": "a table",
        "extra_forbidden": "no such key",
        "missing": "a value (required)",
        "literal_error": "one of the listed values",
        "finite_number": "a finite number",
    }.get(kind, "")


def _loc(err: dict) -> str:
    """The dotted key of an error, without pydantic's union-member tags (``list[constrained-int]``)."""
    return ".".join(str(p) for p in err.get("loc", ()) if not (isinstance(p, str) and ("[" in p or "'" in p)))


def _union_detail(errors: list[dict]) -> str | None:
    """One detail for a value that matched no member of a union: ``expected a list or "auto", got 'all'``."""
    first = _loc(errors[0])
    same = [e for e in errors if _loc(e) == first]
    if len(same) < 2:
        return None
    expected = []
    for e in same:
        ctx = e.get("ctx") or {}
        expected.append(ctx.get("expected") if e.get("type") == "literal_error" else _type_name(e) or e.get("msg"))
    return f"expected {' or '.join(str(x) for x in expected)}, got {same[0].get('input')!r}"


def _format(err: dict) -> tuple[str, str]:
    key = _loc(err)
    kind = err.get("type", "")
    got = err.get("input")
    if kind == "extra_forbidden":
        return key, "unknown key (check the spelling; `teleimpedance config defaults` lists every key)"
    expected = _type_name(err)
    msg = err.get("msg", "invalid")
    detail = f"expected {expected}, got {got!r}" if expected and kind != "missing" else msg
    if kind == "literal_error" or not expected:
        detail = f"{msg}, got {got!r}"
    if kind == "value_error":  # a validator's own message says what is wrong and with which values
        detail = msg.removeprefix("Value error, ")
    if kind == "missing":
        detail = "required key is missing"
    return key, detail


def parse_rig(data: dict, path: str | Path = "<rig>", model: type[RigConfig] = RigConfig) -> RigConfig:
    """Validate an already-parsed TOML table; device settings are validated by their drivers."""
    try:
        rig = model.model_validate(data)
    except ValidationError as exc:
        key, detail = _format(exc.errors()[0])
        detail = _union_detail(exc.errors()) or detail
        raise ConfigError(path, key, detail) from None
    for name, dev in rig.devices.items():
        _validate_device_settings(path, name, dev)
    _check_across_sections(rig, path)
    return rig


#: The task rates of a rig file by key (``section.key`` → rate in Hz); each must divide ``[scheduler] rate_hz``.
def _rates(rig: RigConfig) -> dict[str, float]:
    tc = rig.transport
    return {
        "transport.command_rate_hz": tc.command_rate_hz,
        "transport.state_rate_hz": tc.state_rate_hz,
        "transport.feedback_rate_hz": tc.feedback_rate_hz,
        "transport.ping_rate_hz": tc.ping_rate_hz,
        "scheduler.status_hz": rig.scheduler.status_hz,
    }


def _check_rt(rig: RigConfig, path) -> None:
    """Per daemon the file can start (or both, for a file with no devices yet): zenoh's threads run below the loop
    (at or above it, a burst of network work would delay the tick that runs the watchdog and the safe mode)."""
    for role in startable_roles(rig, path, strict=False) or ROLES:
        rt = rig.rt.for_role(role)
        if rt.zenoh_fifo_priority and rt.zenoh_fifo_priority >= max(rt.sched_fifo_priority, 1):
            loop = (
                f"the loop's SCHED_FIFO {rt.sched_fifo_priority}" if rt.sched_fifo_priority else "the loop (not FIFO)"
            )
            raise ConfigError(
                path,
                rig.rt.key_of(role, "zenoh_fifo_priority"),
                f"the {role}'s zenoh threads at SCHED_FIFO {rt.zenoh_fifo_priority} would preempt {loop}; give them "
                f"a priority below {rig.rt.key_of(role, 'sched_fifo_priority')} (e.g. 50 under 80) or 0",
            )


def _check_across_sections(rig: RigConfig, path) -> None:
    _check_rt(rig, path)
    base = rig.scheduler.rate_hz
    for key, rate in _rates(rig).items():
        problem = rate_problem(base, rate)
        if problem is not None:
            raise ConfigError(path, key, problem)
    f, period_ms = rig.follower, 1000.0 / rig.transport.command_rate_hz
    timeout_ms = f.command_timeout_ms or f.command_timeout_periods * period_ms
    key = "follower.command_timeout_ms" if f.command_timeout_ms > 0 else "follower.command_timeout_periods"
    if not period_ms <= timeout_ms <= MAX_COMMAND_TIMEOUT_MS:
        raise ConfigError(
            path,
            key,
            f"the watchdog timeout would be {timeout_ms:g} ms; it must lie between one command period "
            f"({period_ms:g} ms at transport.command_rate_hz = {rig.transport.command_rate_hz:g}) and "
            f"{MAX_COMMAND_TIMEOUT_MS:g} ms",
        )


#: Which ``[devices]`` kinds each daemon needs, by the section key that names each, for each ``device`` value.
ROLE_DEVICES: dict[tuple[str, str], tuple[tuple[str, str], ...]] = {
    ("follower", "hand"): (("hand", "hand"),),
    ("follower", "arm"): (("arm", "arm"),),
    ("master", "hand"): (("glove", "glove"),),
    ("master", "arm"): (("emg", "emg"), ("stylus", "stylus")),
    ("follower", "dual_arm"): (("dual_arm", "dual_arm"),),
    ("master", "myoelectric"): (("emg_left", "emg"), ("emg_right", "emg")),
    ("follower", "skeleton"): (("skeleton_right_arm", "arm"), ("skeleton_left_arm", "arm")),
    ("master", "skeleton"): (("skeleton", "skeleton"),),
}
ROLES = ("follower", "master")


def startable_roles(rig: RigConfig, path: str | Path = "<rig>", *, strict: bool = True) -> list[str]:
    """The daemons this rig file can start: those whose section names a device of the right kind for each one it
    needs. A daemon none of whose device kinds is in ``[devices]`` is not for this file (a master PC's file has no
    hand); one with a device of its kind that it does not name is a :class:`ConfigError` naming the key (with
    ``strict``; else it is just not startable)."""
    roles = []
    for role in ROLES:
        section = getattr(rig, role)
        needed = ROLE_DEVICES[(role, section.device)]
        kinds = {dev.kind for dev in rig.devices.values()}
        if not any(kind in kinds for _, kind in needed):
            continue
        for key, kind in needed:
            name = getattr(section, key)
            dev = rig.devices.get(name)
            if (dev is None or dev.kind != kind) and not strict:
                break
            if dev is None or dev.kind != kind:
                have = ", ".join(sorted(n for n, d in rig.devices.items() if d.kind == kind)) or "none"
                raise ConfigError(
                    path,
                    f"{role}.{key}",
                    f"{name!r} is not a {kind} in [devices] ({kind} devices: {have}); name one of them or add "
                    f'[devices.{name}] with kind = "{kind}"',
                )
        else:
            roles.append(role)
    return roles


def check_role(rig: RigConfig, role: str, path: str | Path = "<rig>") -> None:
    """:class:`ConfigError` if this rig file cannot start the ``role`` daemon (before anything is opened)."""
    if role in startable_roles(rig, path):
        return
    section = getattr(rig, role)
    needed = " and ".join(
        f"a {kind} device named by [{role}] {key} (now {getattr(section, key)!r})"
        for key, kind in ROLE_DEVICES[(role, section.device)]
    )
    raise ConfigError(
        path,
        f"{role}.device",
        f"this file cannot start the {role} (device = {section.device!r}): it needs {needed}, and [devices] has none",
    )


def _check_files(rig: RigConfig, path: Path) -> None:
    """What needs the rig file's folder: the zenoh configuration of each daemon and the EMG calibration."""
    from teleimpedance.runtime.transport.config import TransportConfigError, zenoh_config

    base = path.resolve().parent
    tc = rig.transport
    for role in startable_roles(rig, path, strict=False):
        if tc.mode == "client" and not getattr(rig, role).connect and not tc.multicast_scouting:
            raise ConfigError(
                path,
                f"{role}.connect",
                'transport.mode = "client" needs the router to connect to (or multicast_scouting = true)',
            )
    for role in ROLES:
        section = getattr(rig, role)
        try:
            zenoh_config(rig.transport, section, base_dir=base, section=role)
        except TransportConfigError as exc:
            key = f"{role}.zenoh_config" if "zenoh config file" in str(exc) else "transport.overrides"
            raise ConfigError(path, key, str(exc)) from None
    cal = rig.master.emg_calibration
    if rig.master.device == "arm" and cal and not (base / cal).is_file():
        raise ConfigError(
            path, "master.emg_calibration", f"{base / cal} is not a file; write one with 'teleimpedance calibrate emg'"
        )


def _validate_device_settings(path, name: str, dev: DeviceConfig) -> None:
    from teleimpedance.runtime.hal.errors import UnknownDriver
    from teleimpedance.runtime.hal.registry import settings_model

    try:
        model = settings_model(dev.kind, dev.driver)  # the model create() validates with
    except UnknownDriver as exc:  # BrokenDriver too: the message names the distribution
        raise ConfigError(path, f"devices.{name}.driver", str(exc)) from None
    try:
        model.model_validate(dev.settings)
    except ValidationError as exc:
        key, detail = _format(exc.errors()[0])
        raise ConfigError(path, f"devices.{name}.settings.{key}", detail) from None


def load_rig(path: str | Path, model: type[RigConfig] = RigConfig) -> RigConfig:
    """Read and validate a rig file; :class:`ConfigError` (one line, names file and key) on any problem."""
    p = Path(path)
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise ConfigError(p, "", "file not found (see deploy/*.toml for examples)") from None
    except IsADirectoryError:
        raise ConfigError(p, "", "is a directory; give the rig file (TOML) in it") from None
    except UnicodeDecodeError as exc:
        raise ConfigError(p, "", f"not a UTF-8 text file (byte {exc.start}): is it the rig file (TOML)?") from None
    except OSError as exc:
        raise ConfigError(p, "", f"cannot be read: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(p, "", f"not valid TOML: {exc}") from None
    rig = parse_rig(data, p, model)
    _check_files(rig, p)
    return rig


def defaults_toml(model: type[BaseModel] = RigConfig) -> str:
    """Every section and key with its default and description, as a commented TOML document."""
    lines = ["# teleimpedance rig file: every key with its default (generated from runtime/apps/config/)", ""]
    for name, field in model.model_fields.items():
        sub = field.annotation
        if isinstance(sub, type) and issubclass(sub, BaseModel):
            lines.append(f"[{name}]")
            nested = []
            for key, f in sub.model_fields.items():
                if isinstance(f.annotation, type) and issubclass(f.annotation, BaseModel):
                    nested.append(f"# [{name}.{key}]  {f.description or ''}".rstrip())
                    continue
                default = f.get_default(call_default_factory=True)
                lines.append(f"# {f.description or ''}".rstrip())
                lines.append(f"{key} = {toml_value(default)}")
            lines += ["", *nested, ""] if nested else [""]
    lines += [
        "# Devices: one table per device.",
        "# [devices.hand]",
        '# kind = "hand"          # hand | emg | stylus | glove | arm | dual_arm',
        '# driver = "sim"         # see `teleimpedance devices`',
        "# [devices.hand.settings] # validated by the driver's Settings model",
        "",
    ]
    return "\n".join(lines)


def toml_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, list):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    return repr(v)

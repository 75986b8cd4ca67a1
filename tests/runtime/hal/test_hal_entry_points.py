"""Drivers register themselves through ``teleimpedance.drivers`` entry points, and every driver follows one
settings convention. A third-party distribution (a ``*.dist-info`` on ``sys.path``, as pip would install it) adds a
hand driver without touching runtime/; a broken entry point is a one-line ``BrokenDriver`` naming its distribution
and breaks nothing else."""

from __future__ import annotations

import ast
import importlib.metadata
import inspect
import json
import os
import subprocess
import sys
import textwrap
import tomllib
import typing
from pathlib import Path

import pytest
from pydantic import BaseModel

from teleimpedance.runtime.hal import BUILTIN_DRIVERS, KINDS, DriverSettings, registry
from tests.conftest import REPO_ROOT

#: In-process objects of some driver: never a setting of any (a rig file cannot express them).
IN_PROCESS_NAMES = {"clock", "world", "transport", "bus_kwargs", "activation", "trajectory"}


def declared_in_pyproject() -> dict[str, str]:
    data = tomllib.loads((REPO_ROOT / "pyproject.toml").read_text())
    return data["project"]["entry-points"][registry.ENTRY_POINT_GROUP]


def test_the_installed_metadata_declares_exactly_the_drivers_of_pyproject():
    installed = {
        ep.name: ep.value
        for ep in importlib.metadata.entry_points(group=registry.ENTRY_POINT_GROUP)
        if ep.dist is not None and ep.dist.name == "teleimpedance"
    }
    assert installed == declared_in_pyproject(), "pyproject.toml's entry points changed: run `make sync`"
    table = {f"{kind}.{name}": target for kind, names in BUILTIN_DRIVERS.items() for name, target in names.items()}
    assert table == installed


def test_the_registry_names_no_driver():
    """No import of, and no string naming, a driver module anywhere in runtime/hal (docstrings aside)."""
    for path in (REPO_ROOT / "runtime" / "hal").glob("*.py"):
        tree = ast.parse(path.read_text())
        docstrings = {
            id(node.body[0].value)
            for node in ast.walk(tree)
            if isinstance(node, ast.Module | ast.ClassDef | ast.FunctionDef)
            and node.body
            and isinstance(node.body[0], ast.Expr)
            and isinstance(node.body[0].value, ast.Constant)
        }
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom | ast.Import):
                names = [node.module or ""] if isinstance(node, ast.ImportFrom) else [a.name for a in node.names]
                assert not any("hal_sim" in n or "drivers" in n for n in names), f"{path.name} imports {names}"
            if isinstance(node, ast.Constant) and isinstance(node.value, str) and id(node) not in docstrings:
                assert "hal_sim" not in node.value and "teleimpedance.drivers." not in node.value, (
                    path.name,
                    node.value,
                )


def _annotation_parts(annotation) -> list:
    out = [annotation]
    for arg in typing.get_args(annotation):
        out += _annotation_parts(arg)
    return out


@pytest.mark.parametrize("name", sorted(declared_in_pyproject()))
def test_every_builtin_driver_follows_the_settings_convention(name):
    kind, driver = name.split(".", 1)
    cls = registry.driver_class(kind, driver)
    model = cls.Settings
    assert issubclass(model, DriverSettings), "Settings derives from DriverSettings"
    assert model.model_config["extra"] == "forbid" and model.model_config["frozen"]
    models = [model] + [
        a
        for f in model.model_fields.values()
        for a in _annotation_parts(f.annotation)
        if isinstance(a, type) and issubclass(a, BaseModel)
    ]
    for m in models:
        for key, field in m.model_fields.items():
            assert field.description, f"{m.__qualname__}.{key} has no description"
            assert field.annotation is not typing.Any, f"{m.__qualname__}.{key} has no type"
            assert key not in IN_PROCESS_NAMES, f"{m.__qualname__}.{key} is an in-process object, not a setting"
    assert not set(registry.object_names(cls)) & set(model.model_fields), "a name is a setting or an object"
    params = list(inspect.signature(cls).parameters.values())
    assert params[0].name == "settings" and params[0].kind is params[0].POSITIONAL_OR_KEYWORD
    assert all(p.kind is p.KEYWORD_ONLY for p in params[1:]), "in-process objects are keyword-only"
    required = any(f.is_required() for f in model.model_fields.values())
    assert (params[0].default is inspect.Parameter.empty) == required, "settings defaults to None iff none is required"


def _run(code: str, *args: str, path: Path | None = None) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    if path is not None:
        env["PYTHONPATH"] = os.pathsep.join([str(path), env.get("PYTHONPATH", "")]).rstrip(os.pathsep)
    cmd = [sys.executable, "-c", code] if code else [sys.executable, *args]
    return subprocess.run(cmd, capture_output=True, text=True, env=env, cwd=path or REPO_ROOT, timeout=120)


def test_choosing_sim_drivers_imports_no_serial_can_or_ble_stack():
    code = textwrap.dedent("""
        import json, sys
        from teleimpedance.runtime.clock import VirtualClock
        from teleimpedance.runtime.apps.config import parse_rig
        from teleimpedance.runtime.hal import create
        clock = VirtualClock()
        for kind in ("hand", "emg", "stylus", "glove", "arm", "skeleton"):
            create(kind, "sim", clock=clock).configure()
            create(kind, "memory")
        parse_rig({"devices": {"h": {"kind": "hand", "driver": "sim", "settings": {"object": "sponge"}}}})
        heavy = ("serial", "can", "bleak", "teleimpedance.drivers.inspire.serial_hand",
                 "teleimpedance.drivers.inspire.can_hand", "teleimpedance.drivers.myo.sensor",
                 "teleimpedance.drivers.touchx.device", "teleimpedance.drivers.senseglove.glove")
        print(json.dumps(sorted(m for m in heavy if m in sys.modules)))
    """)
    res = _run(code)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout) == []


THIRD_PARTY_MODULE = '''
"""A hand driver from another distribution: it follows the settings convention and nothing else."""
import numpy as np
from pydantic import Field

from teleimpedance.runtime.hal import DexterousHand, DriverSettings, HandState, JointLimits, StrictSetting


class ThirdPartyHand(DexterousHand):
    class Settings(DriverSettings):
        address: str = Field(description="where the hand is")
        gain: float = Field(2.0, gt=0, description="reading = gain * commanded position")
        strict: StrictSetting = False

    def __init__(self, settings: Settings, *, clock=None) -> None:
        super().__init__(limits=JointLimits(np.zeros(6), np.ones(6)), max_force=5.0, max_torque=0.0,
                         max_speed=1.0, force_range=(0.0, 10.0), strict=settings.strict)
        self.settings, self._clock, self._q = settings, clock, np.zeros(6)

    def _read_raw(self):
        return HandState(self._q * self.settings.gain, np.zeros(6), np.zeros(6), self._clock())

    def _send(self, cmd):
        self._q = cmd.positions.copy()


class NotADevice:
    pass
'''


@pytest.fixture
def third_party(tmp_path):
    """A distribution ``thirdparty-hand 1.2`` as an installer leaves it: a dist-info with entry points, and modules."""
    dist = tmp_path / "thirdparty_hand-1.2.dist-info"
    dist.mkdir()
    (dist / "METADATA").write_text("Metadata-Version: 2.1\nName: thirdparty-hand\nVersion: 1.2\n")
    (dist / "entry_points.txt").write_text(
        "[teleimpedance.drivers]\n"
        "hand.thirdparty = thirdparty_hand:ThirdPartyHand\n"
        "hand.broken = thirdparty_missing:Hand\n"
        "emg.crashing = thirdparty_crash:Sensor\n"
        "glove.not-a-device = thirdparty_hand:NotADevice\n"
        "stylus.wrong-kind = thirdparty_hand:ThirdPartyHand\n"
        "thirdparty = thirdparty_hand:ThirdPartyHand\n"
        "hand.sim = thirdparty_hand:ThirdPartyHand\n"
    )
    (tmp_path / "thirdparty_hand.py").write_text(THIRD_PARTY_MODULE)
    (tmp_path / "thirdparty_crash.py").write_text("raise RuntimeError('the vendor SDK is not installed')\n")
    return tmp_path


def test_a_third_party_distribution_adds_a_hand_driver_without_touching_runtime(third_party):
    code = textwrap.dedent("""
        import json
        import numpy as np
        from teleimpedance.runtime.hal import HandCommand, create, registry
        from teleimpedance.hal_sim.hand import SimHand
        hand = create("hand", "thirdparty", {"address": "bus0", "gain": 0.5}, clock=lambda: 7)
        hand.configure(); hand.activate()
        hand.write(HandCommand(np.full(6, 0.8)))
        state = hand.read()
        entry = next(e for e in registry.entries("hand") if e.name == "thirdparty")
        errors = {}
        for kind, name in (("hand", "broken"), ("emg", "crashing"), ("glove", "not-a-device"),
                           ("stylus", "wrong-kind")):
            try:
                create(kind, name)
            except registry.UnknownDriver as exc:
                errors[name] = [type(exc).__name__, str(exc)]
        try:
            create("hand", "thirdparty", {"address": "bus0", "gian": 1.0})
        except registry.InvalidSettings as exc:
            errors["bad setting"] = [type(exc).__name__, str(exc)]
        print(json.dumps({
            "type": type(hand).__name__, "driver": hand.driver, "positions": state.positions.tolist(),
            "stamp": state.stamp_ns, "distribution": entry.distribution, "target": entry.target,
            "available": registry.available_drivers("hand"), "names": registry.driver_names("hand"),
            "sim_is_ours": type(create("hand", "sim")) is SimHand, "errors": errors,
            "ignored": registry.ignored_entry_points(),
        }))
    """)
    res = _run(code, path=third_party)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert (out["type"], out["driver"], out["stamp"]) == ("ThirdPartyHand", "thirdparty", 7)
    assert out["positions"] == pytest.approx([0.4] * 6)  # the driver's own behaviour: gain * command
    assert (out["distribution"], out["target"]) == ("thirdparty-hand 1.2", "thirdparty_hand:ThirdPartyHand")
    assert "thirdparty" in out["available"] and "broken" not in out["available"] and "broken" in out["names"]
    assert out["sim_is_ours"], "a second declaration of hand.sim does not shadow teleimpedance's, first on sys.path"
    errors = out["errors"]
    assert {name: kind for name, (kind, _) in errors.items()} == {
        "broken": "BrokenDriver",
        "crashing": "BrokenDriver",
        "not-a-device": "BrokenDriver",
        "wrong-kind": "BrokenDriver",
        "bad setting": "InvalidSettings",
    }
    assert all("\n" not in message for _, message in errors.values())
    assert errors["broken"][1] == (
        "hand driver 'broken' (thirdparty_missing:Hand, declared by thirdparty-hand 1.2) cannot be loaded: "
        "ModuleNotFoundError: No module named 'thirdparty_missing'; reinstall or uninstall thirdparty-hand"
    )
    assert "RuntimeError: the vendor SDK is not installed" in errors["crashing"][1]
    assert "thirdparty-hand 1.2" in errors["crashing"][1]
    assert "is not a Device class" in errors["not-a-device"][1]
    assert "ThirdPartyHand is of kind 'hand', not 'stylus'" in errors["wrong-kind"][1]
    assert errors["bad setting"][1].startswith("hand driver 'thirdparty': setting 'gian': unknown setting")
    assert errors["bad setting"][1].endswith("valid settings: address, gain, strict")
    assert any("entry point 'thirdparty' of thirdparty-hand 1.2 ignored" in line for line in out["ignored"])
    assert any("hand driver 'sim' of thirdparty-hand 1.2 ignored: teleimpedance" in line for line in out["ignored"])


def test_teleimpedance_devices_lists_the_third_party_driver_its_distribution_and_the_broken_ones(third_party):
    res = _run("", "-m", "teleimpedance.runtime.apps.cli", "devices", path=third_party)
    assert res.returncode == 0, res.stderr
    lines = res.stdout.splitlines()
    i = lines.index("  thirdparty  (thirdparty-hand 1.2: thirdparty_hand:ThirdPartyHand)")
    assert lines[i + 1] == "      settings: address (required), gain=2.0, strict=false"
    assert lines[i + 2] == "      in-process: clock"
    broken = lines[lines.index("  broken  (thirdparty-hand 1.2: thirdparty_missing:Hand)") + 1]
    assert broken.startswith("      BROKEN: hand driver 'broken'") and "ModuleNotFoundError" in res.stdout
    assert "  sim  (teleimpedance 0.1.0: teleimpedance.hal_sim.hand:SimHand)" in lines  # the others still listed
    assert any(line.startswith("warning: entry point 'thirdparty' of thirdparty-hand 1.2 ignored") for line in lines)


def test_config_check_validates_a_third_party_driver_with_its_own_model(third_party):
    def check(driver: str, settings: str) -> subprocess.CompletedProcess:
        rig = third_party / f"{driver}.toml"
        rig.write_text(f'[devices.hand]\nkind = "hand"\ndriver = "{driver}"\n[devices.hand.settings]\n{settings}\n')
        return _run("", "-m", "teleimpedance.runtime.apps.cli", "config", "check", str(rig), path=third_party)

    ok = check("thirdparty", 'address = "bus0"')
    assert ok.returncode == 0 and "hand=hand/thirdparty" in ok.stdout, ok.stderr
    bad = check("thirdparty", 'address = "bus0"\ngain = -1.0')
    assert bad.returncode == 2 and "devices.hand.settings.gain" in bad.stderr
    broken = check("broken", "")
    message = broken.stderr.strip()
    assert broken.returncode == 2 and "\n" not in message
    assert "devices.hand.driver: hand driver 'broken'" in message and "thirdparty-hand" in message


def test_an_unknown_kind_or_driver_lists_what_exists():
    with pytest.raises(registry.UnknownDriver, match=f"kinds: {', '.join(KINDS)}"):
        registry.create("tail", "sim")
    with pytest.raises(registry.UnknownDriver, match=r"unknown glove driver 'nope'; registered glove drivers: .*sim"):
        registry.create("glove", "nope")

"""Rig files cannot disable safety, and what ``config check`` accepts starts (issue #11, item 1).

Before: ``command_timeout_ms = 1e300`` with ``safe_on_master_gone = false`` left a follower active 5 s after its
master was SIGKILLed, and ``config check`` said ok; so did it for ``resume_commands = 1e11``, an all-NaN
``glove_closed_rad`` and ``inf`` in ``hand_upper_rad``. It also accepted files that then failed at start (exit
1, some with a numpy message or a traceback): rates that do not divide the base rate, an unknown hand name, a
2-value ``glove_closed_rad``, a missing ``zenoh_config``, ``command_timeout_periods = inf``. What must hold: each
is refused by ``load_rig`` with a :class:`ConfigError` naming file and key, which ``config check`` prints on
one line with exit status 2.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from teleimpedance.runtime.apps.cli import main
from teleimpedance.runtime.apps.config import ConfigError, load_rig

from ....faults.harness import record

ROOT = Path(__file__).resolve().parents[4]
DEVICES = """
[devices.hand]
kind = "hand"
driver = "memory"
[devices.glove]
kind = "glove"
driver = "memory"
"""

REFUSED = {
    "watchdog switched off": (
        "[follower]\ncommand_timeout_ms = 1e300\nsafe_on_master_gone = false\n",
        "command_timeout_ms",
    ),
    "resume never": ("[follower]\nresume_commands = 100000000000\n", "resume_commands"),
    "all-NaN glove": ("[master]\nglove_closed_rad = [nan, nan, nan, nan, nan, nan]\n", "glove_closed_rad"),
    "inf hand limit": ("[master]\nhand_upper_rad = [2.7, 2.7, 2.7, 2.7, 1.1, inf]\n", "hand_upper_rad"),
    "rate not dividing": ("[transport]\ncommand_rate_hz = 300.0\n", "command_rate_hz"),
    "state rate not dividing": ("[transport]\nstate_rate_hz = 333.0\n", "state_rate_hz"),
    "status rate not dividing": ("[scheduler]\nstatus_hz = 3.0\n", "status_hz"),
    "2-value glove": ("[master]\nglove_closed_rad = [1.0, 2.0]\n", "glove_closed_rad"),
    "missing zenoh config": ('[follower]\nzenoh_config = "missing.json5"\n', "zenoh_config"),
    "inf periods": ("[follower]\ncommand_timeout_periods = inf\n", "command_timeout_periods"),
    "timeout below a period": ("[follower]\ncommand_timeout_ms = 2.0\n", "command_timeout_ms"),
    "open equals closed": ("[master]\nglove_open_rad = [2.8, 0.0, 0.0, 0.0, 0.0, 0.0]\n", "glove_open_rad"),
    "lower above upper": ("[master]\nhand_lower_rad = [3.0, 0.0, 0.0, 0.0, 0.0, 0.0]\n", "hand_lower_rad"),
    "garbage endpoint": ('[follower]\nlisten = ["garbage"]\n', "follower.listen"),
    "unknown zenoh key": ('[transport]\noverrides = {"no/such/key" = 1}\n', "overrides"),
}


@pytest.mark.parametrize("case", REFUSED, ids=list(REFUSED))
def test_what_cannot_start_or_would_disable_safety_is_refused_naming_the_key(tmp_path, case):
    text, key = REFUSED[case]
    path = tmp_path / "rig.toml"
    path.write_text(text + DEVICES)
    with pytest.raises(ConfigError) as info:
        load_rig(path)
    message = str(info.value)
    assert message.startswith(f"{path}: ") and key in message and "\n" not in message, message


def test_config_check_refuses_with_one_line_and_exit_2(tmp_path, capsys):
    for case, (text, key) in REFUSED.items():
        path = tmp_path / f"{case.replace(' ', '_')}.toml"
        path.write_text(text + DEVICES)
        assert main(["config", "check", str(path)]) == 2, case
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and key in err[0], (case, err)
    record(
        "config check of the issue's rig files (watchdog off, NaN, inf, 1e11 resumes, rates, names, lengths, files)",
        "refused with one line naming the key, exit 2",
        f"{len(REFUSED)} of {len(REFUSED)} refused with one line and exit 2",
    )
    # and once as the installed command does it, in a process of its own
    res = subprocess.run(
        [sys.executable, "-m", "teleimpedance.runtime.apps.cli", "config", "check", str(path)],
        capture_output=True,
        text=True,
    )
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, res.stderr


def test_a_daemon_naming_a_device_the_file_lacks_is_refused_by_config_check_and_at_start(tmp_path, capsys):
    from teleimpedance.runtime.apps.daemons.run import run_daemon
    from teleimpedance.runtime.apps.usage import UsageError

    path = tmp_path / "rig.toml"
    path.write_text('[follower]\nhand = "left"\n' + DEVICES)
    assert main(["config", "check", str(path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "follower.hand: 'left' is not a hand in [devices]" in err[0], err
    with pytest.raises(UsageError, match=r"follower\.hand"):  # before any device or session is opened
        run_daemon("follower", str(path), duration_s=1.0)
    assert main(["config", "check", str(path), "--role", "master"]) == 2  # the file as a whole is refused
    # a master PC's file has no hand at all: not an error, it just cannot start a follower
    path.write_text('[devices.glove]\nkind = "glove"\ndriver = "memory"\n')
    assert main(["config", "check", str(path)]) == 0 and "starts master" in capsys.readouterr().out
    assert main(["config", "check", str(path), "--role", "follower"]) == 2
    assert "cannot start the follower" in capsys.readouterr().err


@pytest.mark.parametrize("what", ["non-utf8", "directory", "binary"])
def test_unreadable_rig_files_are_config_errors(tmp_path, what):
    path = tmp_path / "rig.toml"
    if what == "non-utf8":
        path.write_bytes(b'[rig]\nname = "\xff\xfe"\n')
    elif what == "directory":
        path.mkdir()
    else:
        path.write_bytes(bytes(range(256)))
    with pytest.raises(ConfigError) as info:
        load_rig(path)
    assert str(info.value).startswith(str(path)) and "\n" not in str(info.value)


def test_the_watchdog_timeout_is_bounded_whichever_key_sets_it(tmp_path):
    path = tmp_path / "rig.toml"
    path.write_text("[follower]\ncommand_timeout_ms = 1000.0\n" + DEVICES)
    assert load_rig(path).follower.command_timeout_ms == 1000.0
    path.write_text("[follower]\ncommand_timeout_ms = 1000.5\n" + DEVICES)
    with pytest.raises(ConfigError, match="command_timeout_ms"):
        load_rig(path)
    path.write_text("[transport]\ncommand_rate_hz = 10.0\n[follower]\ncommand_timeout_periods = 20.0\n" + DEVICES)
    with pytest.raises(ConfigError, match="command_timeout_periods"):  # 20 periods of 10 Hz = 2 s
        load_rig(path)


@pytest.mark.parametrize("name", ["demo.toml", "follower-pc.toml", "master-pc.toml", "hil-inspire.toml"])
def test_the_shipped_rig_files_pass(name):
    load_rig(ROOT / "deploy" / name)

"""The documented install (docs/deployment.md step 2): the wheel, installed non-editable into a
fresh venv, runs ``sonard sim``, ``sonard replay`` and ``sonard run`` from outside the source
tree; no deprecation warning on build, install or import; the daemon never imports matplotlib.

The dependencies' wheels are downloaded once into ``~/.cache/sonard/wheelhouse`` (kept between
runs and clones, like pip's own cache); the fresh venv installs from there without an index.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
CACHE = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
WHEELHOUSE = CACHE / "sonard" / "wheelhouse"
pytestmark = pytest.mark.timeout(900)


def sh(*cmd: str | Path, timeout: float = 600, **kw: object) -> subprocess.CompletedProcess[str]:
    p = subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=timeout,
                       **kw)  # type: ignore[call-overload]
    assert p.returncode == 0, (cmd, p.stdout[-3000:], p.stderr[-3000:])
    return p  # type: ignore[no-any-return]


def _noise(text: str) -> list[str]:
    """Warning lines of pip/setuptools, without the workplace's absent extra index."""
    return [
        ln for ln in text.splitlines()
        if re.search(r"deprecat", ln, re.I) and "Location 'file://" not in ln
    ]


class Installed:
    def __init__(self, venv: Path, log: str) -> None:
        self.venv = venv
        self.bin = venv / "bin"
        self.log = log

    def sonard(
        self, *args: str | Path, cwd: Path, **kw: object
    ) -> subprocess.CompletedProcess[str]:
        return sh(self.bin / "sonard", *args, cwd=cwd, **kw)


@pytest.fixture(scope="module")
def installed(tmp_path_factory: pytest.TempPathFactory) -> Installed:
    tmp = tmp_path_factory.mktemp("install")
    shutil.rmtree(ROOT / "build", ignore_errors=True)  # no stale modules in the wheel
    build = sh(sys.executable, "-m", "pip", "wheel", "--no-deps", "-w", tmp / "dist", ROOT)
    (wheel,) = (tmp / "dist").glob("sonard-*.whl")
    WHEELHOUSE.mkdir(parents=True, exist_ok=True)
    for old in WHEELHOUSE.glob("sonard-*.whl"):  # pip download would reuse its metadata
        old.unlink()
    sh(sys.executable, "-m", "pip", "download", "-q", "-d", WHEELHOUSE, wheel)
    for copy in WHEELHOUSE.glob("sonard-*.whl"):
        copy.unlink()
    venv = tmp / "venv"
    sh(sys.executable, "-m", "venv", venv)
    inst = sh(venv / "bin" / "python", "-m", "pip", "install", "--no-index", "--find-links",
              WHEELHOUSE, wheel)
    return Installed(venv, build.stdout + build.stderr + inst.stdout + inst.stderr)


def test_build_and_install_print_no_deprecation_warning(installed: Installed) -> None:
    assert _noise(installed.log) == []
    # importing the package and every command module warns of nothing either
    code = (
        "import importlib, sonard.cli as c\n"
        "for _, m in c.SUBCOMMANDS: importlib.import_module('sonard.cli.' + m)\n"
        "import sonard.daemon.service"
    )
    sh(installed.bin / "python", "-W", "error::DeprecationWarning", "-W",
       "error::PendingDeprecationWarning", "-c", code, cwd=installed.venv)


def test_installed_wheel_carries_the_scenarios_docs_and_unit(installed: Installed) -> None:
    p = sh(installed.bin / "python", "-c",
           "import sonard.sim.scenarios as s; print(s.PACKAGED_DIR)", cwd=installed.venv)
    data = Path(p.stdout.strip())
    assert data.is_relative_to(installed.venv)
    assert (data / "office.json").is_file()
    assert (data.parent / "xr4000.toml").is_file()
    assert (installed.venv / "share" / "doc" / "sonard" / "deployment.md").is_file()
    assert (installed.venv / "share" / "sonard" / "systemd" / "sonard.service").is_file()
    req = sh(installed.bin / "python", "-m", "pip", "show", "sonard", cwd=installed.venv).stdout
    assert "filterpy" in req  # declared (the Song & Tang EDKF uses it)


def test_sim_replay_and_run_from_the_installed_wheel(installed: Installed, tmp_path: Path,
                                                      port: int) -> None:
    cycles = tmp_path / "c.jsonl"
    installed.sonard("sim", "--scenario", "office", "--cycles", "8", "--out", cycles,
                     cwd=tmp_path)
    assert len(cycles.read_text().splitlines()) == 8
    cfg_path = sh(installed.bin / "python", "-c",
                  "import sonard.sim.scenarios as s; print(s.PACKAGED_DIR.parent / 'xr4000.toml')",
                  cwd=tmp_path).stdout.strip()
    out = tmp_path / "r.jsonl"
    installed.sonard("replay", cycles, "--config", cfg_path, "--out", out, "--quiet",
                     cwd=tmp_path)
    assert len(out.read_text().splitlines()) == 8
    cfg = tmp_path / "sonard.toml"
    cfg.write_text(
        f'[daemon]\nfault_db = "{tmp_path / "faults.sqlite3"}"\n[serial]\nport = "emulator"\n'
        f'[zenoh]\nlisten = ["tcp/127.0.0.1:{port}"]\n'
    )
    log = tmp_path / "run.log"
    with log.open("w") as f:
        p = subprocess.Popen([installed.bin / "sonard", "run", "--config", cfg], cwd=tmp_path,
                             stdout=subprocess.DEVNULL, stderr=f)
    end = time.monotonic() + 90
    while time.monotonic() < end and p.poll() is None and "first cycle" not in log.read_text():
        time.sleep(0.2)
    end = time.monotonic() + 10
    while time.monotonic() < end and p.poll() is None:
        time.sleep(0.2)
    alive = p.poll() is None
    p.send_signal(signal.SIGTERM)
    p.wait(20)
    err = log.read_text()
    assert alive, err
    assert p.returncode == 0, err
    m = re.search(r'msg="sonard stopped" processed=(\d+)', err)
    assert m is not None, err
    assert int(m.group(1)) >= 10


DAEMON_IMPORTS = """
import asyncio, json, sys
from sonard.config.load import parse_config
from sonard.daemon.service import Daemon

cfg = parse_config({"daemon": {"fault_db": sys.argv[1], "status_period_s": 0.2},
                    "serial": {"port": "emulator"},
                    "zenoh": {"listen": [sys.argv[2]]}})

async def main() -> None:
    d = Daemon(cfg, install_signals=False)
    task = asyncio.create_task(d.run())
    for _ in range(600):
        if d.counters.processed >= 4:
            break
        await asyncio.sleep(0.1)
    await asyncio.sleep(1.5)  # status and map passes too
    d.stop_event.set()
    assert await task == 0
    assert d.counters.processed >= 4

asyncio.run(main())
print(json.dumps(sorted(m for m in sys.modules if m.split(".")[0] in ("matplotlib", "filterpy"))))
"""


def test_the_daemon_never_imports_matplotlib(installed: Installed, tmp_path: Path,
                                             port: int) -> None:
    p = sh(installed.bin / "python", "-c", DAEMON_IMPORTS, tmp_path / "f.sqlite3",
           f"tcp/127.0.0.1:{port}", cwd=tmp_path, env={**os.environ, "PYTHONWARNINGS": ""})
    loaded = json.loads(p.stdout.strip().splitlines()[-1])
    assert not [m for m in loaded if m.startswith("matplotlib")], loaded

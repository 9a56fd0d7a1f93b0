"""The wheel carries the configuration files and scenarios under ``sonard/data/``.

They live in ``config/`` of the source tree (where the docs, tests and ``make run`` use them);
package data cannot reach outside the package, so ``build_py`` copies them in. An editable
install reads them from ``config/`` directly.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent
DATA = {"": "config/*.toml", "scenarios": "config/scenarios/*.json"}


class BuildPy(build_py):  # type: ignore[misc]
    def run(self) -> None:
        super().run()
        if getattr(self, "editable_mode", False):
            return
        for sub, pattern in DATA.items():
            dest = Path(self.build_lib) / "sonard" / "data" / sub
            dest.mkdir(parents=True, exist_ok=True)
            for src in sorted(ROOT.glob(pattern)):
                shutil.copy2(src, dest / src.name)


setup(cmdclass={"build_py": BuildPy})

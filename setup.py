"""The wheel carries the configuration files and scenarios under ``sonard/data/``, and the
compiled PSC and echo geometry kernels.

They live in ``config/`` of the source tree (where the docs, tests and ``make run`` use them);
package data cannot reach outside the package, so ``build_py`` copies them in. An editable
install reads them from ``config/`` directly.

``sonard.extraction._pscc`` (``sonard/extraction/_pscc.c``, issue 13) is PSC in C (arcs,
votes, filter, labelling, cluster statistics, refinement, split rounds, member fit, corner
rules), the numpy code's operations in the same order (no fused multiply-add:
``-ffp-contract=off``), bit-identical lines; it needs only Python's headers. It is optional: without a compiler the build goes on and PSC runs in numpy.
``sonard.sim._acousticsc`` (``sonard/sim/_acousticsc.c``, issues 11/13) is the simulator's echo
geometry (the fault assessment's simulation model) the same way: the numpy code of
``sonard.sim.acoustics`` operation for operation, bit-identical echoes, optional.
``sonard.faults._faultsc`` (``sonard/faults/_faultsc.c``, issues 11/13) is the fault
assessment's numeric hot spots (model elements within reach, eq. 7.2's closest line elements,
echo matching) the same way, bit-identical, optional (``sonard.faults.kernels`` falls back).
"""

from __future__ import annotations

import shutil
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent
DATA = {"": "config/*.toml", "scenarios": "config/scenarios/*.json"}
# the kernels reach numpy arrays through sonard/_kernel_buffers.h (the buffer protocol)
KERNEL_BUILD = {
    "extra_compile_args": ["-O2", "-ffp-contract=off", "-fno-fast-math"],
    "libraries": ["m"],
    "include_dirs": ["sonard"],
    "depends": ["sonard/_kernel_buffers.h"],
    "optional": True,
}
PSC_KERNEL = Extension("sonard.extraction._pscc", ["sonard/extraction/_pscc.c"], **KERNEL_BUILD)
ACOUSTICS_KERNEL = Extension(  # sonard/sim/_acousticsc.c: the echo geometry, bit-identical
    "sonard.sim._acousticsc", ["sonard/sim/_acousticsc.c"], **KERNEL_BUILD
)
FAULTS_KERNEL = Extension(  # sonard/faults/_faultsc.c: the fault assessment's numerics
    "sonard.faults._faultsc", ["sonard/faults/_faultsc.c"], **KERNEL_BUILD
)
LASER_KERNEL = Extension(  # sonard/extraction/_laserc.c: scan alignment ICP, laser split
    "sonard.extraction._laserc", ["sonard/extraction/_laserc.c"], **KERNEL_BUILD
)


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


setup(cmdclass={"build_py": BuildPy}, ext_modules=[PSC_KERNEL, ACOUSTICS_KERNEL, FAULTS_KERNEL,
                                               LASER_KERNEL])

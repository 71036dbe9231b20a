"""Build hook: `pip install` runs the CMake build of the compiled kernel, as ./gears does.

Everything else about the package is in pyproject.toml. The kernel goes to build/ of the
source tree (where rotor.native looks first, which is what an editable install uses) and,
for a regular install, is copied into rotor/, beside the rotor.native package. A missing
compiler or CMake is not an error: the Python engine still runs, and `gears run` says which engine it used.
"""
import shutil
import subprocess
import sys
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

ROOT = Path(__file__).resolve().parent
LIBRARY = "libgears_kernel.so"


def build_kernel() -> Path | None:
    build = ROOT / "build"
    try:
        for cmd in (["cmake", "-S", str(ROOT), "-B", str(build),
                     f"-DPython3_EXECUTABLE={sys.executable}"],
                    ["cmake", "--build", str(build), "-j", "2"]):
            subprocess.run(cmd, check=True, capture_output=True, text=True)
    except (OSError, subprocess.CalledProcessError) as exc:
        detail = getattr(exc, "stderr", "") or str(exc)
        print(f"gears: the compiled kernel was not built ({detail.strip()[-300:]}); the Python "
              "engine still works", file=sys.stderr)
        return None
    return build / LIBRARY


class BuildPyWithKernel(build_py):
    def run(self):
        lib = build_kernel()
        super().run()
        if lib is not None and lib.exists() and not getattr(self, "editable_mode", False):
            target = Path(self.build_lib) / "rotor" / LIBRARY
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(lib, target)


setup(cmdclass={"build_py": BuildPyWithKernel})

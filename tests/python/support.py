"""Shared pieces of the Python tests: where the repository and bgsim are, and running bgsim.

ctest sets BONDGRAPH_SOURCE_DIR, BGSIM and PYTHONPATH (the build tree's package); see
tests/CMakeLists.txt.
"""

import os
import subprocess
import tempfile

SOURCE_DIR = os.environ.get("BONDGRAPH_SOURCE_DIR",
                            os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
BGSIM = os.environ.get("BGSIM", os.path.join(SOURCE_DIR, "build", "release", "tools", "bgsim", "bgsim"))


def model_path(*parts):
    return os.path.join(SOURCE_DIR, "models", *parts)


def bgsim(*args, check=True):
    """Runs bgsim; returns (exit code, stdout, stderr)."""
    p = subprocess.run([BGSIM, *args], capture_output=True, text=True)
    if check and p.returncode != 0:
        raise AssertionError(f"bgsim {' '.join(args)} exited {p.returncode}:\n{p.stderr}")
    return p.returncode, p.stdout, p.stderr


def read_csv(path):
    """bgsim's CSV: the header row, the '# units:' row, then numbers. Returns (names, units, rows)."""
    with open(path) as f:
        names = f.readline().strip().split(",")
        units_line = f.readline().strip()
        assert units_line.startswith("# units: "), units_line
        units = units_line[len("# units: "):].split(",")
        rows = [[float(x) for x in line.split(",")] for line in f if line.strip()]
    return names, units, rows


class TempDir:
    def __enter__(self):
        self._dir = tempfile.TemporaryDirectory()
        return self._dir.name

    def __exit__(self, *exc):
        self._dir.cleanup()

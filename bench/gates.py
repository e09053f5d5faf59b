"""The gates against a labelled corpus of known defects (``unimo gates bench``, with the machine and commit
printed first): every defect family of ``pipeline.generation.defects`` and good clips, filmed by the sim
generator and judged by every gate with a batch's settings.

    .venv/bin/python bench/gates.py [--clips 340] [--seed 0] [--quick] [--workers 2] [--json out.json]
"""

from __future__ import annotations

import os
import platform
import subprocess
import sys
from importlib.metadata import version

from api.cli.main import app

if __name__ == "__main__":
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True).stdout.strip()
    print(f"{platform.processor() or 'cpu'}, {os.cpu_count()} cores; torch {version('torch')}, mujoco "
          f"{version('mujoco')}; commit {commit}", flush=True)  # fmt: skip
    app(["gates", "bench", *sys.argv[1:]])

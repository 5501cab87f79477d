"""Child processes of the end-to-end tests: find the console scripts, stop them cleanly."""

from __future__ import annotations

import contextlib
import os
from pathlib import Path
import signal
import subprocess
import sys

BIN = Path(sys.executable).parent


def command(name: str) -> list[str]:
    """Run the console script ``name`` of this environment (or a ``python -c`` stand-in)."""
    script = BIN / name
    if script.exists():
        return [str(script)]
    module = {'mapper': 'dyngrid_ros.node', 'dyngrid': 'dyngrid_ros.cli'}[name]
    return [sys.executable, '-c', f'import sys; from {module} import main; sys.exit(main())']


def stop(proc: subprocess.Popen) -> None:
    """Stop a child and its process group: SIGINT, then SIGKILL."""
    if proc.poll() is None:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGINT)
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=5)

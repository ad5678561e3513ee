"""What the network build scripts share: the pinned build tools' versions, and running vpcro.

Not a vpcro module: ``scripts/build_helsinki_network.py`` and ``scripts/build_porto_network.py``
import it from beside them.
"""

from __future__ import annotations

import importlib.metadata
import subprocess
import sys


def check_versions(pinned: dict[str, str]) -> dict[str, str]:
    """The pinned build tools' versions (exits unless each is the pinned one), and vpcro's."""
    found = {}
    for name, want in pinned.items():
        try:
            found[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            sys.exit(f"build needs {name}=={want}: pip install {name}=={want}")
        if found[name] != want:
            sys.exit(f"build is pinned to {name}=={want}, found {found[name]}")
    found["vpcro"] = importlib.metadata.version("vpcro")
    return found


def vpcro(*args: str) -> str:
    """``vpcro ARGS`` run with this Python: its stdout (exits with its stderr if it fails)."""
    proc = subprocess.run([sys.executable, "-m", "vpcro", *args], capture_output=True, text=True)
    if proc.returncode:
        sys.exit(f"vpcro {' '.join(args)} failed: {proc.stderr.strip()}")
    return proc.stdout

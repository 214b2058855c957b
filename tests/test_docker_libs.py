"""The Dockerfile's apt list covers every system library the SUMO wheels need (Docker cannot run here).

`ldd` of sumo, netconvert and libsumo's extension lists what they load. A
library bundled inside the wheel (under site-packages) travels with pip; one
in python:3.11-slim (Debian bookworm) is there already; every other must be
provided by a package the Dockerfile installs, directly or as one of its
apt dependencies.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

DOCKERFILE = Path(__file__).resolve().parents[1] / "Dockerfile"

# Present in python:3.11-slim: libc6, libstdc++6, libgcc-s1, zlib1g, libexpat1 (pyexpat links it).
SLIM_BASE = {
    "linux-vdso.so.1", "ld-linux-x86-64.so.2", "libc.so.6", "libm.so.6", "libdl.so.2", "libpthread.so.0",
    "librt.so.1", "libresolv.so.2", "libstdc++.so.6", "libgcc_s.so.1", "libz.so.1", "libexpat.so.1",
}
# soname -> the Dockerfile package that brings it (itself or through its apt dependencies).
PROVIDED_BY = {
    "libGL.so.1": "libgl1",
    "libGLX.so.0": "libgl1",  # libglx0
    "libGLdispatch.so.0": "libgl1",  # libglvnd0
    "libX11.so.6": "libx11-6",
    "libxcb.so.1": "libx11-6",  # libxcb1
    "libXau.so.6": "libx11-6",  # libxau6
    "libXdmcp.so.6": "libx11-6",  # libxdmcp6
    "libbsd.so.0": "libx11-6",  # libbsd0, via libxdmcp6
    "libmd.so.0": "libx11-6",  # libmd0, via libbsd0
    "libXext.so.6": "libxext6",
    "libXrender.so.1": "libxrender1",
    "libatomic.so.1": "libatomic1",
}
ISSUE_PACKAGES = {"libgl1", "libx11-6", "libxext6", "libxrender1", "libatomic1"}


def dockerfile_apt_packages(text: str) -> set[str]:
    """Package names of every `apt-get install` in the Dockerfile (continuation lines joined)."""
    joined = text.replace("\\\n", " ")
    packages: set[str] = set()
    for match in re.finditer(r"apt-get install ([^&;\n]*)", joined):
        packages |= {word for word in match.group(1).split() if not word.startswith("-")}
    return packages


def sumo_artifacts() -> list[Path]:
    import libsumo
    import sumo
    bin_dir = Path(sumo.SUMO_HOME) / "bin"
    return [bin_dir / "sumo", bin_dir / "netconvert", *Path(libsumo.__file__).parent.glob("_libsumo*.so")]


def system_libraries(path: Path) -> dict[str, str]:
    """soname -> resolved path (or "not found") for everything ldd lists outside site-packages."""
    listing = subprocess.run(["ldd", str(path)], capture_output=True, text=True, check=True).stdout
    found: dict[str, str] = {}
    for line in listing.splitlines():
        parts = line.split()
        if not parts or "statically" in line:
            continue
        soname = Path(parts[0]).name
        target = parts[2] if len(parts) > 2 and parts[1] == "=>" else parts[0]
        if "site-packages" not in target:
            found[soname] = "not found" if "not found" in line else target
    return found


def test_the_dockerfile_installs_the_libraries_the_issue_names():
    text = DOCKERFILE.read_text()
    assert re.search(r"^FROM python:3\.11-slim\b", text, re.MULTILINE)
    assert ISSUE_PACKAGES <= dockerfile_apt_packages(text)
    assert "download.pytorch.org/whl/cpu" in text and "torch==2.13.0" in text
    assert 'ENTRYPOINT ["trustmarl"]' in text


def test_every_system_library_of_sumo_is_in_the_base_or_the_apt_list():
    apt = dockerfile_apt_packages(DOCKERFILE.read_text())
    artifacts = sumo_artifacts()
    assert all(path.is_file() for path in artifacts), artifacts
    problems = []
    for artifact in artifacts:
        for soname, target in system_libraries(artifact).items():
            if target == "not found":
                problems.append(f"{artifact.name}: {soname} not found on this machine")
            elif soname in SLIM_BASE:
                continue
            elif soname not in PROVIDED_BY:
                problems.append(f"{artifact.name}: {soname} ({target}) is in no known package; add it")
            elif PROVIDED_BY[soname] not in apt:
                problems.append(f"{artifact.name}: {soname} needs {PROVIDED_BY[soname]} in the Dockerfile")
    assert not problems, "\n".join(problems)

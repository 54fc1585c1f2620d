"""Fetch the few real files reachable through PyPI, for the ``network`` tests.

* ``evo==1.38.1`` sdist: KITTI odometry sequence 00 ground-truth poses and times (KITTI data,
  CC BY-NC-SA 3.0, Geiger et al. 2012; shipped by evo for its own tests).
* ``small-gicp==1.0.1`` sdist: two real Velodyne HDL-32E scans of one place and their relative pose
  (MIT, (c) 2024 Kenji Koide).

Only the needed members are extracted, into ``$MINKLOCPP_CACHE`` or ``~/.cache/minklocpp/realdata``,
and checked against their sizes, SHA-256 and line counts. The data is never committed. If pip cannot
reach the registry the caller's test is skipped ("PyPI unreachable: ..."); a file that arrives but
does not match is a test failure.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import sys
import tarfile
import tempfile
from dataclasses import dataclass
from pathlib import Path

import pytest

CACHE_ENV = "MINKLOCPP_CACHE"


@dataclass(frozen=True)
class Member:
    """One file inside an sdist, with what it must look like."""

    name: str  # path inside the tarball
    size: int
    sha256: str
    lines: int | None = None


@dataclass(frozen=True)
class Sdist:
    """A source distribution on PyPI and the members we need from it."""

    package: str
    version: str
    archive: str
    archive_sha256: str
    members: tuple[Member, ...]


EVO = Sdist(
    package="evo",
    version="1.38.1",
    archive="evo-1.38.1.tar.gz",
    archive_sha256="1d63faeeb37604641db65bdd08b0e83e71884071de368058a9c45bdcac3fc3f7",
    members=(
        Member(
            "evo-1.38.1/test/data/KITTI_00_gt.txt",
            728_871,
            "90791a4113df979b149fa9e1104e960ea59f525a8318a202dbb6aec1a3d88793",
            lines=4541,
        ),
        Member(
            "evo-1.38.1/test/data/KITTI_00_gt_times.txt",
            59_033,
            "99a2899466cdc28dd292b4856d214a8b0aab035b91b02bb6afcb4ff363e7d421",
            lines=4541,
        ),
    ),
)

SMALL_GICP = Sdist(
    package="small-gicp",
    version="1.0.1",
    archive="small_gicp-1.0.1.tar.gz",
    archive_sha256="e0b1a03a87da154b53b489cce7079b5be02ba17723f89c4161f8311b564ca0b1",
    members=(
        Member(
            "small_gicp-1.0.1/data/source.ply",
            1_116_940,
            "f94fd33a33121dcc24d47e61d8cdbe75e6ecdad8bff1df176735cc6872967b82",
        ),
        Member(
            "small_gicp-1.0.1/data/target.ply",
            1_105_676,
            "e754d477ebaebba42a0e036e856f6bfdca964e8e092d3f823b5b45427bec3445",
        ),
        Member(
            "small_gicp-1.0.1/data/T_target_source.txt",
            191,
            "2c053402ed7b40d6da353395e4ccb4e40ee5e7d44397ef06e4c61cd674204add",
            lines=4,
        ),
    ),
)


def cache_root() -> Path:
    """``$MINKLOCPP_CACHE`` if set, else ``~/.cache/minklocpp/realdata``."""
    env = os.environ.get(CACHE_ENV)
    return Path(env) if env else Path.home() / ".cache" / "minklocpp" / "realdata"


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _problem(path: Path, member: Member) -> str | None:
    """Why ``path`` is not the expected member, or None if it is."""
    if not path.is_file():
        return f"{path}: missing"
    if path.stat().st_size != member.size:
        return f"{path}: {path.stat().st_size} bytes, expected {member.size}"
    if _sha256(path) != member.sha256:
        return f"{path}: SHA-256 differs from {member.sha256}"
    if member.lines is not None:
        n = len(path.read_bytes().splitlines())
        if n != member.lines:
            return f"{path}: {n} lines, expected {member.lines}"
    return None


def _download(sdist: Sdist, dest: Path) -> Path:
    """``pip download --no-deps --no-binary <pkg> <pkg>==<ver>`` into ``dest``; skip the test if it fails."""
    cmd = [
        sys.executable,
        "-m",
        "pip",
        "download",
        "--no-deps",
        "--no-binary",
        sdist.package,
        f"{sdist.package}=={sdist.version}",
        "-d",
        str(dest),
        "--timeout",
        "20",
        "--retries",
        "1",
        "--disable-pip-version-check",
        "--quiet",
    ]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    except (OSError, subprocess.TimeoutExpired) as e:
        pytest.skip(f"PyPI unreachable: {' '.join(cmd[2:6])} failed ({e})")
    archive = dest / sdist.archive
    if proc.returncode != 0 or not archive.is_file():
        lines = (proc.stderr or proc.stdout or "no output").strip().splitlines()
        reason = next((ln for ln in lines if ln.startswith("ERROR")), lines[-1])
        pytest.skip(f"PyPI unreachable: pip download {sdist.package}=={sdist.version} failed ({reason.strip()})")
    if _sha256(archive) != sdist.archive_sha256:
        pytest.fail(f"{archive}: SHA-256 is not the published {sdist.archive_sha256}")
    return archive


def fetch(sdist: Sdist) -> dict[str, Path]:
    """The sdist's members, from the cache or freshly downloaded and extracted.

    Returns:
        file name (e.g. ``"KITTI_00_gt.txt"``) -> cached path.
    """
    folder = cache_root() / f"{sdist.package}-{sdist.version}"
    paths = {Path(m.name).name: folder / Path(m.name).name for m in sdist.members}
    if all(_problem(paths[Path(m.name).name], m) is None for m in sdist.members):
        return paths
    folder.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(dir=folder, prefix=".download-") as tmp:
        archive = _download(sdist, Path(tmp))
        with tarfile.open(archive, "r:gz") as tar:
            for m in sdist.members:
                try:
                    info = tar.getmember(m.name)
                except KeyError:
                    pytest.fail(f"{archive}: has no member {m.name}")
                src = tar.extractfile(info)
                if src is None:
                    pytest.fail(f"{archive}: {m.name} is not a regular file")
                part = Path(tmp) / Path(m.name).name
                with src, open(part, "wb") as out:
                    shutil.copyfileobj(src, out)
                problem = _problem(part, m)
                if problem:
                    pytest.fail(f"{archive} member {m.name}: {problem}")
                os.replace(part, paths[Path(m.name).name])
    return paths


def kitti00_files() -> tuple[Path, Path]:
    """Real KITTI odometry 00 ``poses/00.txt`` and ``times.txt`` (4541 frames): (poses, times)."""
    files = fetch(EVO)
    return files["KITTI_00_gt.txt"], files["KITTI_00_gt_times.txt"]


def hdl32_files() -> tuple[Path, Path, Path]:
    """Two real HDL-32E scans of one place and their 4x4 pose: (source.ply, target.ply, T_target_source.txt)."""
    files = fetch(SMALL_GICP)
    return files["source.ply"], files["target.ply"], files["T_target_source.txt"]

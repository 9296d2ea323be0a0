"""`ros2 run PKG EXE` without the ros2 CLI and without sourcing install/setup.bash.

    .venv/bin/python -m dpo_ros.ros_run INSTALL_PREFIX PKG EXE [ARGS...]

INSTALL_PREFIX is a colcon install base (isolated layout: INSTALL/PKG is the package prefix;
merged layout (--merge-install): INSTALL itself). Like `ros2 run`, the executable is found
through the ament index: get_package_prefix(PKG) + lib/PKG/EXE. The child environment gets
what setup.bash would have added for PKG, read from the package's colcon .dsv hooks
(AMENT_PREFIX_PATH and PYTHONPATH: install/PKG/lib/pythonX.Y/site-packages, or the build dir
for --symlink-install). Without that PYTHONPATH the console script dies with
importlib.metadata.PackageNotFoundError.
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path


def _prepend(env: dict, var: str, value: str) -> None:
    parts = [p for p in env.get(var, "").split(os.pathsep) if p and p != value]
    env[var] = os.pathsep.join([value, *parts])


def _apply_dsv(prefix: Path, dsv: Path, env: dict, seen: set) -> None:
    if dsv in seen or not dsv.is_file():
        return
    seen.add(dsv)
    for line in dsv.read_text().splitlines():
        kind, _, rest = line.partition(";")
        if kind == "source" and rest.endswith(".dsv"):
            _apply_dsv(prefix, (prefix / rest).resolve(), env, seen)
        elif kind in ("prepend-non-duplicate", "prepend-non-duplicate-if-exists"):
            var, _, value = rest.partition(";")
            path = value if os.path.isabs(value) else str(prefix / value) if value else str(prefix)
            if kind.endswith("if-exists") and not os.path.exists(path):
                continue
            _prepend(env, var, path)


def package_env(install_prefix: str, pkg: str, env: dict | None = None) -> dict:
    """Environment in which PKG's executables run, as after `source install/setup.bash`."""
    env = dict(os.environ if env is None else env)
    base = Path(install_prefix).resolve()
    prefix = base / pkg if (base / pkg / "share" / pkg).is_dir() else base
    _prepend(env, "AMENT_PREFIX_PATH", str(prefix))
    _apply_dsv(prefix, prefix / "share" / pkg / "package.dsv", env, set())
    return env


def find_executable(pkg: str, exe: str) -> str:
    """Resolve like ros2 run: ament index lookup under AMENT_PREFIX_PATH, then lib/PKG/EXE."""
    from ament_index_python.packages import get_package_prefix

    path = os.path.join(get_package_prefix(pkg), "lib", pkg, exe)
    if not os.access(path, os.X_OK):
        raise FileNotFoundError(f"no executable {exe!r} in package {pkg!r} ({path})")
    return path


def ros_run(install_prefix: str, pkg: str, exe: str, args=(), **kwargs):
    env = package_env(install_prefix, pkg)
    os.environ["AMENT_PREFIX_PATH"] = env["AMENT_PREFIX_PATH"]  # ament_index reads os.environ
    return subprocess.run([find_executable(pkg, exe), *args], env=env, **kwargs)


if __name__ == "__main__":
    if len(sys.argv) < 4:
        sys.exit(__doc__)
    sys.exit(ros_run(sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4:]).returncode)

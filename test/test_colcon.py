"""What `ros2 run dpo_ros learner` needs: a colcon build puts the executables where the ament index points."""
import os
import shutil
import subprocess
import sys
from pathlib import Path

from dpo_ros.ros_run import find_executable, package_env

ROOT = Path(__file__).resolve().parents[1]
EXECUTABLES = ("sim_bridge", "controller", "learner", "recorder")


def test_colcon_build_installs_the_executables_found_through_the_ament_index(tmp_path):
    colcon = shutil.which("colcon", path=str(Path(sys.executable).parent))
    assert colcon, "colcon not installed (requirements-ros.txt)"
    build = subprocess.run([colcon, "build", "--base-paths", str(ROOT), "--build-base", "build",
                            "--install-base", "install"], cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert build.returncode == 0, build.stdout[-3000:] + build.stderr[-3000:]
    lib = tmp_path / "install" / "dpo_ros" / "lib" / "dpo_ros"
    for exe in EXECUTABLES:
        assert os.access(lib / exe, os.X_OK), f"{exe} missing from {lib}"
    env = package_env(str(tmp_path / "install"), "dpo_ros", {k: v for k, v in os.environ.items()
                                                              if k not in ("AMENT_PREFIX_PATH", "PYTHONPATH")})
    saved = os.environ.get("AMENT_PREFIX_PATH")
    os.environ["AMENT_PREFIX_PATH"] = env["AMENT_PREFIX_PATH"]
    try:
        learner = find_executable("dpo_ros", "learner")  # ament index lookup, as ros2 run does
    finally:
        if saved is None:
            del os.environ["AMENT_PREFIX_PATH"]
        else:
            os.environ["AMENT_PREFIX_PATH"] = saved
    assert Path(learner) == lib / "learner"
    helped = subprocess.run([learner, "--help"], env=env, capture_output=True, text=True, timeout=60,
                            cwd=tmp_path)
    assert helped.returncode == 0, helped.stdout + helped.stderr
    assert "--run-dir" in helped.stdout
    shared = tmp_path / "install" / "dpo_ros" / "share" / "dpo_ros"
    assert (shared / "package.xml").exists() and (shared / "config" / "robot_adaptation.yaml").exists()
    # the task config names its robot interface, which names the factory policy beside the task configs
    assert (shared / "config" / "interfaces" / "point_robot.yaml").exists()

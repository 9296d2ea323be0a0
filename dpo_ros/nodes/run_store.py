"""The learner's run directory: every episode, every θ and the learner state, written atomically.

Layout::

    RUN_DIR/config.json                  resolved experiment config
    RUN_DIR/state.json                   iteration, current θ and version, grid bounds
    RUN_DIR/batches/NNNN/episode_EEEEE.npz   steps, versions, observations, actions, rewards, next observations, alive
    RUN_DIR/thetas/NNNN.json             θ proposed after batch NNNN, accepted or rejected (with the reason)
    RUN_DIR/policy_versions.json         every policy version the controller announced: version -> θ

Each file is written to a temporary name, fsynced and renamed, so a kill at
any moment leaves either the old or the new file, never a torn one.
"""
from __future__ import annotations

import io
import json
import os
from pathlib import Path
from typing import Optional

import numpy as np

VERSIONS_FILE = "policy_versions.json"
EPISODE_KEYS = ("steps", "versions", "observations", "actions", "rewards", "next_observations", "alive")


def _atomic_write(path: Path, payload: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as fh:
        fh.write(payload)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def write_json(path: Path, data) -> None:
    _atomic_write(Path(path), json.dumps(data, indent=1).encode())


def read_json(path: Path, default=None):
    path = Path(path)
    if not path.exists():
        return default
    with open(path) as fh:
        return json.load(fh)


def read_versions(path: Path) -> dict[int, list]:
    """A run's policy-version record (version -> θ); empty if there is none yet."""
    return {int(k): v for k, v in read_json(path, {}).items()}


class RunStore:
    def __init__(self, run_dir: Path) -> None:
        self.root = Path(run_dir)
        self.root.mkdir(parents=True, exist_ok=True)

    # -- config and state -------------------------------------------------
    def load_config(self) -> Optional[dict]:
        return read_json(self.root / "config.json")

    def save_config(self, config: dict) -> None:
        write_json(self.root / "config.json", config)

    def load_state(self) -> Optional[dict]:
        return read_json(self.root / "state.json")

    def save_state(self, state: dict) -> None:
        write_json(self.root / "state.json", state)

    # -- episodes ---------------------------------------------------------
    def episode_path(self, iteration: int, episode: int) -> Path:
        return self.root / "batches" / f"{iteration:04d}" / f"episode_{episode:05d}.npz"

    def save_episode(self, iteration: int, episode: int, arrays: dict) -> None:
        missing = set(EPISODE_KEYS) - set(arrays)
        if missing:
            raise ValueError(f"episode record lacks {sorted(missing)}")
        buffer = io.BytesIO()
        np.savez(buffer, **{k: np.asarray(arrays[k]) for k in EPISODE_KEYS})
        _atomic_write(self.episode_path(iteration, episode), buffer.getvalue())

    def episodes(self, iteration: int) -> dict[int, dict]:
        folder = self.root / "batches" / f"{iteration:04d}"
        out = {}
        for path in sorted(folder.glob("episode_*.npz")):
            with np.load(path) as data:
                out[int(path.stem.split("_")[1])] = {k: data[k] for k in EPISODE_KEYS}
        return out

    def all_episodes(self):
        """(iteration, episode, record) over the whole run, in order."""
        for folder in sorted((self.root / "batches").glob("[0-9]*")):
            for episode, record in sorted(self.episodes(int(folder.name)).items()):
                yield int(folder.name), episode, record

    # -- θ ----------------------------------------------------------------
    def save_theta_record(self, iteration: int, record: dict) -> None:
        write_json(self.root / "thetas" / f"{iteration:04d}.json", record)

    def load_versions(self) -> dict[int, list]:
        return read_versions(self.versions_path)

    @property
    def versions_path(self) -> Path:
        return self.root / VERSIONS_FILE

    def save_versions(self, versions: dict[int, list]) -> None:
        write_json(self.versions_path, {str(k): v for k, v in sorted(versions.items())})

    # -- a run that goes on after a restart of the whole graph --------------
    def resume_point(self) -> dict:
        """Where a restarted graph takes up the run: θ and policy version in force, next episode and step."""
        state = self.load_state() or {}
        stored = [(episode, int(record["steps"][-1])) for _, episode, record in self.all_episodes()]
        return {"theta": state.get("theta"), "version": state.get("version", 0),
                "episode": max([state.get("next_episode", 0), *(e + 1 for e, _ in stored)]),
                "step": max([s for _, s in stored], default=-2) + 2}  # past every step stored, held ones too

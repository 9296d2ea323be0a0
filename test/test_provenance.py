"""The commit a result names: HEAD of the checkout, -dirty only when its code or config differs."""
import subprocess

from dpo_ros.experiments import provenance


def git(repo, *args):
    return subprocess.run(["git", "-C", str(repo), *args], check=True, capture_output=True, text=True).stdout.strip()


def test_the_commit_is_head_and_dirty_only_for_code_or_config(tmp_path, monkeypatch):
    repo = tmp_path / "repo"
    (repo / "dpo_ros").mkdir(parents=True)
    (repo / "docs").mkdir()
    (repo / "dpo_ros" / "x.py").write_text("A = 1\n")
    (repo / "docs" / "results.md").write_text("# Results\n")
    git(repo, "init", "-q")
    git(repo, "add", "-A")
    git(repo, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "first")
    monkeypatch.setattr(provenance, "_SOURCE", repo)
    head = git(repo, "rev-parse", "--short", "HEAD")
    assert provenance.code_commit() == head
    (repo / "docs" / "results.md").write_text("# Results, edited\n")
    (repo / "notes.txt").write_text("untracked\n")
    assert provenance.code_commit() == head  # documentation and untracked files do not make a result dirty
    (repo / "dpo_ros" / "x.py").write_text("A = 2\n")
    assert provenance.code_commit() == head + "-dirty"
    monkeypatch.setattr(provenance, "_SOURCE", tmp_path / "not-a-checkout")
    (tmp_path / "not-a-checkout").mkdir()
    monkeypatch.setenv("GIT_CEILING_DIRECTORIES", str(tmp_path))
    assert provenance.code_commit() == "unknown"

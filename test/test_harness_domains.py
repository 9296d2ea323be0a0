"""The ROS test harness's domain ids: two pytest-xdist workers never put their nodes on one domain."""
import pytest


@pytest.fixture
def harness():
    import ros_harness  # imported here: this file starts no node, and the stress tool looks for top-level imports

    return ros_harness


def domains_of(monkeypatch, harness, worker: str, workers: int, calls: int = 40) -> set[int]:
    monkeypatch.setenv("PYTEST_XDIST_WORKER_COUNT", str(workers))
    monkeypatch.setenv("PYTEST_XDIST_WORKER", worker)
    return {harness.new_domain() for _ in range(calls)}


def test_two_workers_take_disjoint_halves_of_the_range(monkeypatch, harness):
    first, second = (domains_of(monkeypatch, harness, w, 2) for w in ("gw0", "gw1"))
    assert first.isdisjoint(second)
    assert first | second == set(range(84, 102))
    assert len(first) == len(second) == 9


def test_one_process_without_xdist_uses_the_whole_range(monkeypatch, harness):
    monkeypatch.delenv("PYTEST_XDIST_WORKER_COUNT", raising=False)
    monkeypatch.delenv("PYTEST_XDIST_WORKER", raising=False)
    assert {harness.new_domain() for _ in range(18)} == set(range(84, 102))


def test_more_workers_than_domain_ids_is_refused(monkeypatch, harness):
    with pytest.raises(RuntimeError, match="19 pytest-xdist workers"):
        domains_of(monkeypatch, harness, "gw0", 19, calls=1)

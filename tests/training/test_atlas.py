"""The branch atlas: the family's frames, branches that are continuous and labelled consistently, the lowest-branch
map, storage, determinism across the pool and inline, coverage; Ray on a real two-node cluster (slow)."""

from __future__ import annotations

import dataclasses
import math
import os

import numpy as np
import pytest

from rr_env import ArmParams, Task, TaskSampler
from tests.training.small_atlas import TINY
from training.atlas.build import AtlasConfig, build_atlas, restart_node
from training.atlas.coverage import coverage
from training.atlas.family import family_of
from training.atlas.grow import SAME, continue_to, edge_error
from training.atlas.store import Atlas


def test_a_task_and_its_canonical_problem_have_the_same_target_in_every_frame():
    """The key of a sampler task plus a winding's offset is the canonical literal problem (theta1(0) = 0, T = 1)
    whose target is the task's target turned by that winding; the mirror maps the key to the half box and back."""
    fam = family_of("elbow")
    for task in TaskSampler("elbow").sample_many(20, seed=3):
        key = fam.key(task)
        for w in [(0, 0), (1, -1), (-2, 2)]:
            lit = task.literal(w)
            prob = fam.problem(key + fam.offset(w), task.N, ArmParams())
            assert prob.x0[0] == 0.0 and prob.T == 1.0 and prob.angles == "literal"
            assert math.remainder(prob.x0[1] - lit.x0[1], 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
            assert prob.xf[0] - prob.x0[0] == pytest.approx(lit.xf[0] - lit.x0[0], abs=1e-12)
            assert prob.xf[1] - prob.x0[1] == pytest.approx(lit.xf[1] - lit.x0[1], abs=1e-12)
            assert fam.winding_of(key, key + fam.offset(w)) == w
        half, sign = fam.half(key)
        assert 0.0 <= half[0] <= math.pi
        assert np.allclose(half, key if sign > 0 else fam.mirror(key))
        assert np.allclose(fam.mirror(fam.mirror(key)), key)


def test_every_branch_is_one_smooth_sheet_of_its_winding(tiny_atlas):
    """Every kept node of a branch is an optimum of the canonical problem of its key at the branch's winding; every
    grid edge inside a branch is smooth (the trapezoidal rule of the two nodes' sensitivities predicts the change,
    or the continuation along it arrives at the same optimum); no node holds one optimum in two branches."""
    a = tiny_atlas
    fam = family_of("elbow")
    nd = a.nodes
    s = a.settings()
    for b, info in enumerate(a.branches):
        rows = a.rows_of(b)
        assert np.allclose(nd["p"][rows] - nd["key"][rows], fam.offset(info.winding))
        where = {int(n): int(r) for n, r in zip(nd["node"][rows], rows)}
        checked = 0
        for n, r in where.items():
            for j in a.grid.neighbours(a.grid.unflat(n)):
                q = where.get(a.grid.flat(j))
                if q is None or q < r:
                    continue
                e = edge_error(nd["p"][r], nd["U"][r], nd["gU"][r], nd["p"][q], nd["U"][q], nd["gU"][q])
                if e > s.seam_ratio[0] and checked < 5:  # the inconclusive ones: continue along the edge
                    start = restart_node(fam, s, nd["p"][r], nd["U"][r])
                    there, _ = continue_to(fam, s, start, nd["p"][q], sensitivities=False)
                    assert there is not None
                    assert np.linalg.norm(there.u - nd["U"][q]) <= SAME * np.linalg.norm(nd["U"][q])
                    checked += 1
                assert e <= s.seam_ratio[1]
    by_node: dict[int, list[int]] = {}
    for r, n in enumerate(nd["node"]):
        by_node.setdefault(int(n), []).append(r)
    for rows in by_node.values():
        for i in rows:
            for j in rows:
                if i < j:
                    assert np.linalg.norm(nd["U"][i] - nd["U"][j]) > SAME * np.linalg.norm(nd["U"][i])


def test_a_stored_node_is_the_optimum_a_warm_resolve_returns(tiny_atlas):
    a = tiny_atlas
    fam = family_of("elbow")
    for r in (0, len(a) // 2, len(a) - 1):
        node = restart_node(fam, a.settings(), a.nodes["p"][r], a.nodes["U"][r])
        assert node is not None
        assert np.allclose(node.solution.u, a.nodes["U"][r], rtol=0, atol=1e-6 * np.abs(a.nodes["U"][r]).max())
        assert node.J == pytest.approx(a.nodes["J"][r], rel=1e-9)
        assert np.allclose(node.gU, a.nodes["gU"][r], rtol=1e-3, atol=1e-3 * np.abs(a.nodes["gU"][r]).max())


def test_the_lowest_branch_map_is_the_lowest_grown_energy_at_each_node(tiny_atlas):
    a = tiny_atlas
    g = a.grown
    assert len(a.branches) >= 2 and len({b.winding for b in a.branches}) >= 2
    for n in np.unique(g["node"]):
        here = g["node"] == n
        assert a.lowest[n] == g["branch"][here][np.argmin(g["J"][here])]
        assert a.best[n] == pytest.approx(g["J"][here].min())
    assert set(np.unique(a.lowest[a.lowest >= 0]).tolist()) == {0, 1}  # the switching surface is inside the box


def test_atlas_round_trips_through_its_file(tiny_atlas, tmp_path):
    path = tiny_atlas.save(tmp_path / "a.npz")
    b = Atlas.load(path)
    assert b.branches == tiny_atlas.branches
    for k, v in tiny_atlas.nodes.items():
        assert np.array_equal(b.nodes[k], v)
    assert np.array_equal(b.lowest, tiny_atlas.lowest) and np.array_equal(b.heldout.keys, tiny_atlas.heldout.keys)
    assert b.settings() == tiny_atlas.settings()
    assert b.params == tiny_atlas.params == ArmParams() and b.passive == "elbow" and b.N == 64
    assert b.box == tiny_atlas.box == tuple(tuple(lo_hi) for lo_hi in TINY.box)
    heavy = Atlas.load(dataclasses.replace(tiny_atlas, params=ArmParams(m2=2.0)).save(tmp_path / "heavy.npz"))
    assert heavy.params == ArmParams(m2=2.0) and heavy.settings().params == ArmParams(m2=2.0)
    (tmp_path / "bad.npz").write_bytes(b"nope")
    with pytest.raises(ValueError, match="not a readable atlas"):
        Atlas.load(tmp_path / "bad.npz")


def _same_atlas(a: Atlas, b: Atlas) -> None:
    assert a.branches == b.branches
    for k in a.nodes:
        assert np.array_equal(a.nodes[k], b.nodes[k]), k
    for k in a.grown:
        assert np.array_equal(a.grown[k], b.grown[k]), k
    assert np.array_equal(a.boundary, b.boundary) and np.array_equal(a.lowest, b.lowest)
    for k in a.heldout.rows:
        assert np.array_equal(a.heldout.rows[k], b.heldout.rows[k]), k


def test_the_process_pool_builds_the_same_atlas_as_inline(tiny_atlas):
    _same_atlas(build_atlas(TINY, workers=2), tiny_atlas)


def test_a_build_resumes_from_its_partial_file_of_the_same_settings_only(tiny_atlas, tmp_path):
    partial = tmp_path / "a.partial"
    first = build_atlas(TINY, workers=0, partial=partial)
    assert partial.exists()  # the rounds done
    said: list[str] = []
    again = build_atlas(TINY, workers=0, partial=partial, progress=said.append)
    assert any(m.startswith("resumed after round 1") for m in said)
    assert not any(m.startswith("round ") for m in said)  # no branch grown again
    assert again.meta["build_s"] >= first.meta["rounds"][-1]["seconds"]  # the resumed rounds' time counts
    _same_atlas(again, first)
    _same_atlas(first, tiny_atlas)
    said.clear()
    build_atlas(dataclasses.replace(TINY, keep=0.2), workers=0, partial=partial, progress=said.append)
    assert not any("resumed" in m for m in said)


def test_a_build_of_more_rounds_continues_the_rounds_of_a_build_of_fewer(tiny_atlas, tmp_path):
    """The partial file of a one-round build is the first round of a two-round build of the same settings (which
    grows no branch again and gives the two-round atlas); a build of fewer rounds than the file holds starts over."""
    partial = tmp_path / "a.partial"
    assert TINY.rounds == 2
    build_atlas(dataclasses.replace(TINY, rounds=1), workers=0, partial=partial)
    said: list[str] = []
    _same_atlas(build_atlas(TINY, workers=0, partial=partial, progress=said.append), tiny_atlas)
    assert any(m.startswith("resumed after round 1") for m in said)
    assert not any("branch growth" in m for m in said[: [i for i, m in enumerate(said) if "resumed" in m][0]])


def test_coverage_of_tasks_at_the_atlas_points_is_complete(tiny_atlas):
    """Tasks whose J* is the atlas's own lowest energy there are covered (the lowest branch reaches J*), and one
    whose J* is lower than any branch is not."""
    a = tiny_atlas
    fam = family_of("elbow")
    low = a.heldout.lowest()
    keys = a.heldout.keys[low >= 0]
    J = a.heldout.rows["J"][low[low >= 0]]
    tasks = [Task((0.0, float(k[0]), 0.0, 0.0), (float(k[1]), float(k[0] + k[2]), 0.0, 0.0), 1.0, 64) for k in keys]
    cov = coverage(a, tasks, list(J), workers=0)
    assert cov.summary()["covered"] == 1.0
    lower = coverage(a, tasks[:1], [J[0] * 0.9], workers=0)
    assert lower.summary()["covered"] == 0.0 and lower.ratio[0] == pytest.approx(1 / 0.9)
    assert fam.covers(tasks[0]) is None


def test_build_refuses_settings_it_cannot_use():
    with pytest.raises(ValueError, match="intervals"):
        AtlasConfig(intervals=[3, 3])
    with pytest.raises(ValueError, match="box"):
        AtlasConfig(box=[[1.0, 0.5], [0, 1], [0, 1]])
    with pytest.raises(ValueError, match="reserved"):
        AtlasConfig(seed=7_000_001)
    for name in ("rounds", "substeps", "N"):
        with pytest.raises(ValueError, match=rf"^AtlasConfig\.{name} must be an integer >= 1, got 0$"):
            AtlasConfig(**{name: 0})
    for name in ("pad", "dilate", "heldout"):
        with pytest.raises(ValueError, match=rf"^AtlasConfig\.{name} must be an integer >= 0, got -1$"):
            AtlasConfig(**{name: -1})
        with pytest.raises(ValueError, match=rf"^AtlasConfig\.{name} must be an integer >= 0, got True$"):
            AtlasConfig(**{name: True})
    with pytest.raises(ValueError, match="no solved task"):
        build_atlas(dataclasses.replace(TINY, box=[[1.0, 1.0001], [0.3, 0.3001], [0.0, 0.0001]]), workers=0)


@pytest.mark.slow
def test_ray_on_a_two_node_cluster_builds_the_same_atlas_as_the_pool(tiny_atlas):
    """A real Ray cluster of two nodes started on this machine (ray.cluster_utils.Cluster, token auth off for the
    local test head): the atlas's jobs run as Ray tasks and give the pool's atlas, bit for bit."""
    ray = pytest.importorskip("ray")
    from ray.cluster_utils import Cluster

    os.environ["RAY_AUTH_MODE"] = "disabled"
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1})
    cluster.add_node(num_cpus=1)
    cluster.wait_for_nodes()
    try:
        ray.init(address=cluster.address, log_to_driver=False)
        assert len([n for n in ray.nodes() if n["Alive"]]) == 2
        on_ray = build_atlas(TINY, ray_address=cluster.address, workers=2)
    finally:
        ray.shutdown()
        cluster.shutdown()
    _same_atlas(on_ray, tiny_atlas)

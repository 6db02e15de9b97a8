"""training.datasets: generation, Minari round trip, replay, optimality, resume after SIGKILL, determinism,
error paths, left-out accounting, the reader (demonstrations, references, the recorded env spec), and the Ray backend.

Kept small: passive-shoulder tasks (about 0.1 s per cold solve) on N = 16 steps.
"""

from __future__ import annotations

import io
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import h5py
import numpy as np
import pytest
from gymnasium import spaces
from minari.data_collector import EpisodeBuffer
from minari.dataset.minari_storage import MinariStorage

import rr_env  # noqa: F401
from expert import Problem, solve
from rr_env.tasks import Task, TaskSampler
from tests.training.small_datasets import SHOULDER as ENV  # noqa: E402
from tests.training.small_datasets import SHOULDER_DATASET as DID
from tests.training.small_datasets import SMALL as CFG
from training.common.parallel import run_tasks
from training.datasets import (
    GenerateConfig,
    dataset_spec,
    episode_metadata,
    generate,
    load_demonstrations,
    load_npz,
    load_references,
    npz_path,
    open_dataset,
)
from training.datasets.__main__ import main as datasets_main
from training.datasets.episodes import INFO_KEYS, EpisodeJob, job_solver_dict, make_episode, replay_actions
from training.datasets.hdf5 import HDF5_FILE, write_episode_attrs, write_episodes
from training.datasets.storage import (
    build_outputs,
    kept_record,
    read_record,
    record_path,
    write_record,
)

ROOT = Path(__file__).resolve().parents[2]
ARRAY_KEYS = (
    "observations",
    "actions",
    "rewards",
    "terminations",
    "truncations",
    "obs_offsets",
    "step_offsets",
    "info_energy",
    "info_final_error",
    "info_success",
    "J_star",
    "task_index",
    "x0",
    "xf",
    "T",
    "N",
)


def _in_process(capsys, *args: str) -> tuple[int, str]:
    """``python -m training.datasets ARGS`` run in this process: its exit status and stderr."""
    code = datasets_main(list(args))
    return code, capsys.readouterr().err


def _cli(*args: str, env: dict | None = None, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "training.datasets", *args],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={**os.environ, "OMP_NUM_THREADS": "1", **(env or {})},
        timeout=300,
        **kw,
    )


@pytest.fixture(scope="module")
def made(small_dataset):
    return small_dataset


def _load(out: Path):
    return open_dataset(DID, out)


def _same_arrays(a: Path, b: Path) -> None:
    za, zb = load_npz(a), load_npz(b)
    for k in ARRAY_KEYS:
        assert za[k].dtype == zb[k].dtype and za[k].tobytes() == zb[k].tobytes(), k


def test_summary_and_minari_round_trip_in_a_fresh_process(made):
    out, s = made
    assert s.kept == 4 and s.complete and s.tasks_drawn == 4 + sum(s.left_out.values())
    assert "cold" in s.optimality
    code = (
        "import json, minari\n"
        f"ds = minari.load_dataset({DID!r})\n"
        "env = ds.recover_environment()\n"
        "from training.datasets import episode_metadata\n"
        "m = episode_metadata(ds)\n"
        "ep = ds[0]\n"
        "print(json.dumps({'n': ds.total_episodes, 'env': env.spec.id, 'mt': env.unwrapped.max_torque,"
        " 'J': [x['J_star'] for x in m], 'obs': list(ep.observations.shape), 'act': list(ep.actions.shape),"
        " 'meta': sorted(ds.storage.metadata)}))\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd="/",
        env={**os.environ, "MINARI_DATASETS_PATH": str(out)},
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout.strip().splitlines()[-1])
    assert d["n"] == 4 and d["env"] == ENV and d["mt"] == 400.0
    assert d["obs"] == [17, 18] and d["act"] == [16, 1]
    for key in ("ref_max_score", "ref_min_score", "algorithm_name", "code_permalink", "requirements"):
        assert key in d["meta"]
    assert all(j > 0 for j in d["J"])


def test_dataset_files_get_the_usual_mode_not_a_temp_files_0600(made):
    from training.common.io import file_mode

    out, _ = made
    files = [p for p in out.rglob("*") if p.is_file()]
    assert files and {p.stat().st_mode & 0o777 for p in files} == {file_mode()}, {
        str(p.relative_to(out)): oct(p.stat().st_mode & 0o777) for p in files
    }


@pytest.mark.parametrize("which", ["shoulder", "elbow"])
def test_the_normalised_score_ranks_the_expert_above_twice_its_energy_above_failures(which, made, small_elbow_dataset):
    """Minari's normalised score (dataset metadata ``ref_max_score``, ``ref_min_score``) is 1 for the expert and
    0 for an agent whose return is twice the expert's: reaching every target at twice the optimal energy scores
    0 (<= 0.5), at 100 times -98 (not 0.9988, as with the zero-torque minimum the terminal penalty dominated);
    failing to reach the targets (no torque, the expert's torques cut off halfway or 10 % short) scores lower
    still.  The convention is stated in the dataset's metadata; the average is over all its episodes."""
    import minari

    out, _ = made if which == "shoulder" else small_elbow_dataset
    ds = open_dataset(DID if which == "shoulder" else "rr/passive-elbow/expert-v1", out)
    metas = episode_metadata(ds)
    meta = ds.storage.metadata
    env, mt = ds.spec.env_spec.id, 400.0
    expert = np.array([m["return"] for m in metas])
    energy = np.array([m["replay_energy"] for m in metas])
    assert meta["ref_max_score"] == pytest.approx(expert.mean()) and meta["ref_min_score"] == pytest.approx(
        2 * expert.mean()
    )
    assert meta["num_episodes_average_score"] == ds.total_episodes == len(metas)
    assert "twice" in meta["score_convention"] and meta["rr_metadata_version"] == 2

    def score(returns):
        return float(minari.get_normalized_score(ds, np.mean(returns)))

    def replayed(f):
        return [
            float(np.sum(replay_actions(env, m["task"], f(np.asarray(e.actions, np.float32)), mt)["rewards"]))
            for m, e in zip(metas, ds.iterate_episodes())
        ]

    assert score(expert) == pytest.approx(1.0)
    twice, hundred = score(expert - energy), score(expert - 99 * energy)  # the same final states, more energy
    assert twice <= 0.5 and twice == pytest.approx(0.0, abs=1e-9) and hundred == pytest.approx(-98.0, rel=1e-6)
    failures = {
        "zero torque": replayed(lambda a: 0 * a),
        "cut off halfway": replayed(lambda a: np.concatenate([a[: len(a) // 2], 0 * a[len(a) // 2 :]])),
        "10 % short": replayed(lambda a: (0.9 * a).astype(np.float32)),
    }
    for name, returns in failures.items():
        assert score(returns) < twice, (name, score(returns))
    z = load_npz(npz_path(out, ds.spec.dataset_id))["metadata"]
    assert (z["ref_max_score"], z["ref_min_score"]) == (meta["ref_max_score"], meta["ref_min_score"])
    assert z["score_convention"] == meta["score_convention"] and z["rr_metadata_version"] == 2
    assert z["zero_torque_return_mean"] == pytest.approx(np.mean(failures["zero torque"]))


def test_the_infos_keep_is_success_and_the_episodes_their_seed(made):
    """The stored infos keep the env's ``is_success`` (the key SB3 reads); every episode records the seed of its
    task stream and its place in it: an env sampling the dataset's tasks (its N), reset with that seed and then
    ``task_index`` times more, starts it."""
    from rr_env import TaskSampler

    out, _ = made
    ds = _load(out)
    metas = episode_metadata(ds)
    env = gym.make(ENV, max_torque=400.0, sampler=TaskSampler("shoulder", N=CFG.N))
    z = load_npz(npz_path(out, DID))
    for k, (ep, meta) in enumerate(zip(ds.iterate_episodes(), metas)):
        assert np.array_equal(ep.infos["is_success"], ep.infos["success"]) and ep.infos["is_success"][-1]
        assert meta["seed"] == CFG.seed and z["seed"][k] == CFG.seed
        obs, info = env.reset(seed=meta["seed"])
        for _ in range(meta["task_index"]):
            obs, info = env.reset()
        assert info["task"] == Task.from_dict(meta["task"]) and np.array_equal(obs, ep.observations[0])
    assert np.array_equal(z["info_is_success"], z["info_success"])


def test_every_stored_episode_replays_through_the_env(made):
    out, _ = made
    ds = _load(out)
    metas = episode_metadata(ds)
    env = gym.make(ENV, max_torque=400.0)
    for ep, meta in zip(ds.iterate_episodes(), metas):
        obs, _ = env.reset(options={"task": meta["task"]})
        assert np.array_equal(obs, ep.observations[0])
        for k, a in enumerate(ep.actions):
            obs, r, term, trunc, info = env.step(a)
            assert np.array_equal(obs, ep.observations[k + 1]) and r == ep.rewards[k]
        assert term and info["success"] and ep.terminations[-1]
        assert info["energy"] == pytest.approx(meta["J_star"], rel=1e-6)
        assert meta["success"] and meta["replay_max_error"] < 1e-5


def test_stored_J_star_equals_a_cold_default_solve(made):
    out, _ = made
    for meta in episode_metadata(_load(out))[:2]:
        sol = solve(Problem.from_task(Task.from_dict(meta["task"]), "shoulder"))
        assert sol.success and sol.cost == pytest.approx(meta["J_star"], rel=1e-6)


def test_npz_export_matches_minari(made):
    out, _ = made
    z = load_npz(npz_path(out, DID))
    ds = _load(out)
    for e, ep in enumerate(ds.iterate_episodes()):
        o0, o1 = z["obs_offsets"][e], z["obs_offsets"][e + 1]
        s0, s1 = z["step_offsets"][e], z["step_offsets"][e + 1]
        assert np.array_equal(z["observations"][o0:o1], ep.observations)
        assert np.array_equal(z["actions"][s0:s1], ep.actions)
        assert np.array_equal(z["rewards"][s0:s1], ep.rewards)
    assert z["metadata"]["dataset_id"] == DID and len(z["J_star"]) == 4


def test_rerun_of_a_finished_dataset_reports_it_and_other_settings_are_refused(made, tmp_path, capsys):
    out, s = made
    again = generate(CFG, out, workers=1)
    assert again.kept == s.kept and again.new_in_this_run == 0 and again.J_star == s.J_star
    before = sorted(p.relative_to(out) for p in out.rglob("*"))
    code, err = _in_process(
        capsys, "generate", "--env", ENV, "--episodes", "5", "--seed", "3", "--N", "16", "--out", str(out)
    )
    assert code == 2 and len(err.strip().splitlines()) == 1 and "of 4 episodes; one of 5 is another dataset" in err
    code, err = _in_process(
        capsys, "generate", "--env", ENV, "--episodes", "4", "--seed", "4", "--N", "16", "--out", str(out)
    )
    assert code == 2 and len(err.strip().splitlines()) == 1 and "other settings (seed differ)" in err
    assert sorted(p.relative_to(out) for p in out.rglob("*")) == before


@pytest.mark.parametrize(
    "args, text",
    [
        (["--env", "CartPole-v1"], "not an rr_env"),
        (["--env", "NoSuchEnv-v9"], "unknown env id"),
        (["--episodes", "0"], "episodes must be a positive"),
        (["--episodes", "x"], "must be an integer"),
        (["--max-torque", "-1"], "max_torque"),
    ],
)
def test_bad_arguments_exit_2_with_one_line_and_touch_nothing(tmp_path, args, text, capsys):
    out = tmp_path / "out"
    try:
        code, err = _in_process(capsys, "generate", "--out", str(out), *args)
    except SystemExit as exc:  # argparse's own errors exit
        code, err = exc.code, capsys.readouterr().err
    assert code == 2 and text in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


def test_the_module_entry_point_gives_no_traceback(tmp_path):
    r = _cli("generate", "--out", str(tmp_path / "out"), "--episodes", "0")
    assert r.returncode == 2 and "episodes must be a positive" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_sigkill_mid_run_then_same_command_finishes_without_duplicates(made, tmp_path):
    out = tmp_path / "killed"
    cmd = [
        "generate",
        "--env",
        ENV,
        "--episodes",
        "4",
        "--seed",
        "3",
        "--N",
        "16",
        "--out",
        str(out),
        "--workers",
        "1",
        "--no-progress",
    ]
    proc = subprocess.Popen(
        [sys.executable, "-m", "training.datasets", *cmd],
        cwd=ROOT,
        start_new_session=True,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    records = out / ".work" / DID.replace("/", "-") / "records"
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list(records.glob("ep_*"))) < 1 and proc.poll() is None:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (out / DID).exists(), "the run was not interrupted before finishing (too fast?)"
    n_before = len(list(records.glob("ep_*")))
    assert n_before >= 1
    r = _cli(*cmd)
    assert r.returncode == 0, r.stderr
    assert f"MINARI_DATASETS_PATH={out.resolve()}" in r.stderr  # how minari.load_dataset finds it
    s = json.loads(r.stdout.strip().splitlines()[-1])
    assert s["kept"] == 4 and s["reused_records"] >= n_before - 1 and s["new_in_this_run"] == 4 - s["reused_records"]
    assert not (out / ".work").exists()
    metas = episode_metadata(_load(out))
    assert [m["task_index"] for m in metas] == [0, 1, 2, 3]
    _same_arrays(npz_path(out, DID), npz_path(made[0], DID))


def test_same_arrays_inline_as_with_a_pool_and_left_out_counted(made, low_torque_dataset, tmp_path):
    s = generate(CFG, tmp_path / "inline", workers=0)
    _same_arrays(Path(s.npz), npz_path(made[0], DID))
    # A torque limit below some optima: those tasks are left out, counted, and replaced by later tasks.
    out, s = low_torque_dataset
    assert s.kept == 3 and s.left_out.get("torque_above_max", 0) >= 1
    assert s.tasks_drawn == 3 + sum(s.left_out.values())
    metas = episode_metadata(_load(out))
    assert all(m["max_abs_u"] <= 1.5 for m in metas)


def test_the_reader_gives_the_recorded_spec_and_leaves_the_environment_alone(made, monkeypatch):
    out, _ = made
    monkeypatch.delenv("MINARI_DATASETS_PATH", raising=False)
    demos = load_demonstrations(DID, out)
    assert "MINARI_DATASETS_PATH" not in os.environ
    assert demos.spec.env_id == ENV and demos.spec.max_torque == 400.0 and demos.spec.N == 16
    assert len(demos) == 4 * 16 and demos.n_episodes == 4
    assert dataset_spec(open_dataset(DID, out)) == demos.spec
    refs = load_references(DID, out)
    metas = episode_metadata(_load(out))
    assert [r.J_star for r in refs] == [m["J_star"] for m in metas]
    assert np.allclose(refs[0].u_star, demos.actions[:16, 0].astype(np.float64) * 400.0)
    with pytest.raises(ValueError, match="no dataset"):
        load_demonstrations("rr/passive-shoulder/expert-v9", out)


def test_tasks_that_time_out_cost_themselves_and_are_retried_by_the_same_command(made, tmp_path):
    cfg = GenerateConfig(env_id=ENV, episodes=1, seed=3, N=16)
    s = generate(cfg, tmp_path, workers=2, timeout=0.005)  # no cold solve finishes in 5 ms
    assert s.kept == 0 and not s.complete and s.path == "" and s.left_out == {"timeout": s.tasks_drawn}
    assert not (tmp_path / DID).exists()
    s = generate(cfg, tmp_path, workers=1)
    assert s.kept == 1 and s.complete and s.left_out == {}
    z = load_npz(s.npz)
    assert z["J_star"][0] == load_npz(npz_path(made[0], DID))["J_star"][0]


def test_a_failed_solve_is_left_out_with_its_reason():
    from training.datasets.episodes import EpisodeJob, make_episode

    task = Task(x0=(0.0, 0.0, 0.0, 0.0), xf=(None, 3.0, None, 0.0), T=1.0, N=16).to_dict()
    solver = {"tol": 1e-10, "max_iter": 1, "n_starts": 1, "max_starts": 1, "seed": 0, "fallback": True}
    rec = make_episode(EpisodeJob(0, task, ENV, 400.0, 0, solver))
    assert not rec["kept"] and rec["reason"] == "solver_failed" and rec["arrays"] is None
    assert rec["meta"]["solver_status"] != 0 and rec["meta"]["task"] == task


def test_ray_backend_gives_the_same_dataset(made, tmp_path):
    ray = pytest.importorskip("ray")
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        s = generate(CFG, tmp_path / "ray", workers=2, ray_address="auto")
        assert s.backend == "ray" and s.kept == 4
        _same_arrays(Path(s.npz), npz_path(made[0], DID))
        # (functions of an importable module: Ray workers cannot import this test file)
        got = dict(run_tasks(int, ["2", "x"], workers=2, ray_address="auto"))
        assert got[0].value == 2 and got[1].kind == "exception" and "ValueError" in got[1].error
        got = dict(run_tasks(time.sleep, [60], ray_address="auto", timeout=2.0))
        assert got[0].kind == "timeout"
    finally:
        ray.shutdown()


def test_records_round_trip_and_damaged_ones_are_redone(tmp_path):
    """A kept record reads back bit for bit; a truncated or foreign file reads as None (the task is redone);
    an ``.npz`` record of an earlier version still reads."""
    n = 5
    rng = np.random.default_rng(0)
    arrays = {
        "observations": rng.normal(size=(n + 1, 18)).astype(np.float32),
        "actions": rng.normal(size=(n, 1)).astype(np.float32),
        "rewards": rng.normal(size=n),
        "terminations": np.arange(n) == n - 1,
        "truncations": np.zeros(n, dtype=bool),
        "infos": {
            k: (np.full((n + 1, 4), np.nan) if k == "final_error" else rng.normal(size=n + 1)) for k in INFO_KEYS
        },
    }
    rec = {
        "index": 7,
        "kept": True,
        "reason": "",
        "meta": {"index": 7, "J_star": 1.5, "x": float("nan")},
        "arrays": arrays,
    }
    path = write_record(tmp_path, rec)
    assert path == record_path(tmp_path, 7, True) and path.suffix == ".rec"
    back = kept_record(tmp_path, 7)
    assert back["meta"] == {"index": 7, "J_star": 1.5, "x": None} and back["kept"]
    for k in ("observations", "actions", "rewards", "terminations", "truncations"):
        assert back["arrays"][k].dtype == arrays[k].dtype and np.array_equal(back["arrays"][k], arrays[k])
    for k in INFO_KEYS:
        assert np.array_equal(back["arrays"]["infos"][k], arrays["infos"][k], equal_nan=True)
    assert read_record(path)["arrays"] is None
    data = path.read_bytes()
    for bad in (data[:-3], data[:20], b"PK\x03\x04" + data[4:]):
        path.write_bytes(bad)
        assert read_record(path) is None
    path.unlink()
    flat = {k: arrays[k] for k in ("observations", "actions", "rewards", "terminations", "truncations")}
    flat.update({f"info_{k}": arrays["infos"][k] for k in INFO_KEYS})
    flat["head"] = np.array(json.dumps({"index": 7, "kept": True, "reason": "", "meta": {"index": 7}}))
    buf = io.BytesIO()
    np.savez(buf, **flat)
    record_path(tmp_path, 7, True).with_suffix(".npz").write_bytes(buf.getvalue())
    old = kept_record(tmp_path, 7)
    assert old is not None and np.array_equal(old["arrays"]["observations"], arrays["observations"])


def test_a_record_of_metadata_version_1_reads_with_is_success_from_success(tmp_path):
    """Records written before the infos kept ``is_success`` (a generation resumed across the upgrade) are not
    redone: their ``is_success`` is their ``success``."""
    from training.datasets.storage import _record_bytes

    n = 4
    old_keys = [k for k in INFO_KEYS if k != "is_success"]
    infos = {k: (np.full((n + 1, 4), np.nan) if k == "final_error" else np.zeros(n + 1)) for k in old_keys}
    infos["success"] = np.arange(n + 1) == n
    arrays = {
        "observations": np.zeros((n + 1, 18), np.float32),
        "actions": np.zeros((n, 1), np.float32),
        "rewards": np.zeros(n),
        "terminations": np.arange(n) == n - 1,
        "truncations": np.zeros(n, dtype=bool),
        **{f"info_{k}": v for k, v in infos.items()},
    }
    path = record_path(tmp_path, 3, True)
    path.write_bytes(_record_bytes({"index": 3, "kept": True, "reason": "", "meta": {"index": 3}}, arrays))
    back = kept_record(tmp_path, 3)
    assert back is not None and np.array_equal(back["arrays"]["infos"]["is_success"], infos["success"])


def test_the_dataset_files_are_minaris_own_bytes(tmp_path):
    """The Minari dataset written by training.datasets.hdf5 (h5py's low-level API) from the records (a left-out
    task among them) is, byte for byte, the one Minari's own writer (EpisodeBuffers, ``create_dataset_from_buffers``,
    ``update_episode_metadata``) makes of the same records: its HDF5 file, its metadata and the ``.npz``."""
    cfg = CFG.checked()
    tasks = TaskSampler("shoulder", N=cfg.N).sample_many(cfg.episodes + 1, cfg.seed)
    records = tmp_path / "records"
    done = {}
    for i, task in enumerate(tasks):
        rec = make_episode(EpisodeJob(i, task.to_dict(), cfg.env_id, cfg.max_torque, cfg.seed, job_solver_dict()))
        assert rec["kept"]
        if i == 1:  # as if left out
            rec = {"index": i, "kept": False, "reason": "replay_failed", "meta": rec["meta"], "arrays": None}
        write_record(records, rec)
        done[i] = rec
    kept = [i for i in done if done[i]["kept"]]
    files = {}
    for way in ("records", "reference"):
        out = tmp_path / way
        work = out / ".work" / "x"
        shutil.copytree(records, work / "records")
        ref = way == "reference"
        built = build_outputs(cfg, out, work, kept, {"replay_failed": 1}, len(tasks), True, reference_writer=ref)
        root = built["staged"]
        files[way] = {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}
        files[way]["npz"] = Path(built["npz"]).read_bytes()
    assert sorted(files["records"]) == ["data/main_data.hdf5", "data/metadata.json", "npz"]
    for name, data in files["reference"].items():
        assert files["records"][name] == data, name


def test_the_episode_writer_matches_minaris_storage_for_long_and_short_episodes(tmp_path):
    """training.datasets.hdf5 against Minari's ``HDF5Storage`` on synthetic episodes: a short one, one whose
    arrays h5py splits into several chunks, and two of the same shapes (the cached property lists), with
    attributes of every kind an episode's metadata holds; the two files are the same bytes."""
    rng = np.random.default_rng(1)

    def episode(n: int) -> dict:
        return {
            "observations": rng.normal(size=(n + 1, 18)).astype(np.float32),
            "actions": rng.normal(size=(n, 1)).astype(np.float32),
            "rewards": rng.normal(size=n),
            "terminations": np.arange(n) == n - 1,
            "truncations": np.zeros(n, dtype=bool),
            "infos": {"energy": rng.normal(size=n + 1), "final_error": np.full((n + 1, 4), np.nan)},
        }

    episodes = [episode(n) for n in (5, 40_000, 5, 64)]
    attrs = [
        {"task": json.dumps({"i": i}), "J_star": 0.5 * i, "success": i % 2 == 0, "iterations": i, "how": "cold"}
        | {"final_error": np.array([0.1, np.nan, 0.0, -1.0]), "winding": np.array([i, -i], dtype=np.int64)}
        for i in range(len(episodes))
    ]
    fast = tmp_path / "fast" / HDF5_FILE
    fast.parent.mkdir()
    fast.touch()
    assert write_episodes(fast, episodes) == (4, sum(len(e["rewards"]) for e in episodes))
    write_episode_attrs(fast, attrs)
    box = spaces.Box(-1.0, 1.0, shape=(18,))
    storage = MinariStorage.new(tmp_path / "minari", observation_space=box, action_space=spaces.Box(-1.0, 1.0, (1,)))
    storage.update_episodes([EpisodeBuffer(id=j, **{k: v for k, v in e.items()}) for j, e in enumerate(episodes)])
    storage.update_episode_metadata(attrs)
    with h5py.File(fast) as f:
        assert f["episode_1/observations"].chunks != f["episode_1/observations"].shape  # several chunks
    assert fast.read_bytes() == (tmp_path / "minari" / HDF5_FILE).read_bytes()

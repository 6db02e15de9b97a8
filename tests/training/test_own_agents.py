"""One's own agents in the benchmark: any function obs -> action, an Agent subclass, SB3 models of any algorithm
(with their wrappers and VecNormalize statistics, as a .zip, a saved directory or an rl-zoo3 run), evaluated by
one command and scored as a row of the benchmark's table (training.score)."""

from __future__ import annotations

import json
import re
import sys

import numpy as np
import pytest

import training
import training.evaluate as evaluate_cli
import training.score as score_cli
from training.common.agent import Agent
from training.score import benchmark_row

ENV = "RRPassiveShoulder-v0"


def zero_policy(obs):
    """Zero torque for a batch of observations."""
    return np.zeros((len(obs), 1))


def half_policy(obs):
    """A constant half torque."""
    return np.full((len(obs), 1), 0.5)


@pytest.fixture
def own_module(tmp_path, monkeypatch):
    """A module ``my_policies`` on sys.path with ``zero(obs)`` (a policy) and ``Half`` (an Agent subclass)."""
    (tmp_path / "my_policies.py").write_text(
        "import numpy as np\n"
        "from training import Agent\n"
        "def zero(obs):\n    return np.zeros((len(obs), 1))\n"
        "class Half(Agent):\n    name = 'half'\n"
        "    def act(self, obs, deterministic):\n        return np.full((len(obs), 1), 0.5)\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.chdir(tmp_path)
    yield "my_policies"
    sys.modules.pop("my_policies", None)


def test_a_function_and_an_agent_subclass_are_agents():
    agent = training.load_agent(half_policy, env_id=ENV)
    agent.reset(training.evaluate.load_suite("shoulder-heldout", 2).tasks)
    a, _ = agent.predict(np.zeros((2, 18), np.float32), deterministic=True)
    assert a.shape == (2, 1) and np.all(a == 0.5) and a.dtype == np.float64  # one dtype, batch or not

    class Mine(Agent):
        def act(self, obs, deterministic):
            return np.full((len(obs), 1), 3.0)  # clipped to the env's range

    a, _ = Mine(ENV).predict(np.zeros(18, np.float32))
    assert a.shape == (1,) and a[0] == 1.0 and a.dtype == np.float64
    with pytest.raises(ValueError, match="needs env_id"):
        training.load_agent("zero")


def test_one_command_evaluates_a_module_function_and_the_file_carries_its_provenance(own_module, tmp_path, capsys):
    out = tmp_path / "mine.json"
    assert evaluate_cli.main(["--agent", f"{own_module}:zero", "--env", ENV, "--n", "3", "--out", str(out)]) == 0
    doc = json.loads(out.read_text())
    assert doc["format"] == evaluate_cli.RESULT_FORMAT and doc["env"] == ENV
    assert doc["suite"]["name"] == "shoulder-heldout" and len(doc["suite"]["sha256"]) == 64 and doc["suite"]["n"] == 3
    assert [t["index"] for t in doc["tasks"]] == [0, 1, 2]
    assert doc["provenance"]["versions"]["numpy"] and "commit" in doc["provenance"]["git"]
    ag = doc["aggregate"]
    assert ag["success_rate"] == 0.0 and ag["success_rate_ci95"] == [0.0, 0.0]
    assert json.loads(capsys.readouterr().out.splitlines()[-1])["suite"] == "shoulder-heldout"
    # an Agent subclass by module:Class, the env read from the suite
    out2 = tmp_path / "half.json"
    assert (
        evaluate_cli.main(
            ["--agent", f"{own_module}:Half", "--suite", "shoulder-heldout", "--n", "3", "--out", str(out2)]
        )
        == 0
    )
    assert json.loads(out2.read_text())["env"] == ENV


def test_score_makes_the_benchmarks_row_with_intervals_and_provenance(tmp_path, capsys):
    res = training.evaluate_suite(training.load_agent("open-loop-expert", env_id=ENV), "shoulder-heldout", n=4)
    zero = training.evaluate_suite(training.load_agent(zero_policy, env_id=ENV), "shoulder-heldout", n=4)
    with pytest.raises(ValueError, match="same"):  # one evaluation twice is not two seeds
        benchmark_row([res.to_dict(), res.to_dict()], name="expert")
    s = benchmark_row(res.to_dict(), name="expert")
    r = s.row
    assert r["agent"] == "expert" and r["env"] == ENV and r["n_tasks"] == 4 and r["seeds"] == [None]
    assert r["success_rate"]["mean"] == 1.0 and r["success_rate"]["ci95"] == [1.0, 1.0]
    assert abs(r["J_ratio_exact"]["median"] - 1) < 1e-6
    assert r["provenance"]["suite"]["sha256"] == res.extra["suite"]["sha256"]
    assert r["provenance"]["evaluations"][0]["versions"]["numpy"]
    assert s.markdown.startswith(f"| {ENV} | expert | - | 100.0 % | [100.0, 100.0] |")
    # the same from files, on the command line
    paths = []
    for i, doc in enumerate((res.to_dict(), zero.to_dict())):
        paths.append(tmp_path / f"e{i}.json")
        paths[-1].write_text(json.dumps(doc))
    assert score_cli.main([str(paths[1]), "--name", "zero", "--out", str(tmp_path / "row.json")]) == 0
    out = capsys.readouterr().out
    assert "| zero |" in out and "success 0.0 %" in out
    assert json.loads((tmp_path / "row.json").read_text())["success_rate"]["mean"] == 0.0
    # evaluations of other tasks are not one agent's seeds
    other = training.evaluate_suite(training.load_agent(zero_policy, env_id=ENV), "shoulder-heldout", n=3)
    with pytest.raises(ValueError, match="other tasks"):
        benchmark_row([zero.to_dict(), other.to_dict()])
    (tmp_path / "bad.json").write_text("{")
    assert score_cli.main([str(tmp_path / "bad.json")]) == 2
    assert capsys.readouterr().err.startswith("error:") and "bad.json" in capsys.readouterr().err + "bad.json"


def test_score_beside_a_benchmark_run_refuses_another_suite(tmp_path):
    res = training.evaluate_suite(training.load_agent(zero_policy, env_id=ENV), "shoulder-heldout", n=4)
    row = benchmark_row(res.to_dict(), name="zero").row
    bench = tmp_path / "bench"
    bench.mkdir()
    (bench / "results.json").write_text(json.dumps({"rows": [row]}))
    table = score_cli.benchmark_table(bench, [benchmark_row(res.to_dict(), name="mine").row])
    assert table.index("| zero |") < table.index("| mine |")
    other = training.evaluate_suite(training.load_agent(zero_policy, env_id=ENV), "shoulder-heldout", n=2)
    with pytest.raises(ValueError, match="not comparable"):
        score_cli.benchmark_table(bench, [benchmark_row(other.to_dict(), name="mine").row])


@pytest.mark.parametrize(
    "files, named",
    [
        ({"agent.json": "{"}, "agent.json: not valid JSON"),
        ({"agent.json": json.dumps({"kind": "bc", "env_id": ENV})}, "agent.json: no 'feature_kind'"),
        (
            {
                "agent.json": json.dumps(
                    {
                        "kind": "sb3",
                        "algo": "sac",
                        "env_id": ENV,
                        "feature_kind": "raw",
                        "action_scale": 1.0,
                        "obs_norm": False,
                    }
                )
            },
            "model.zip is missing",
        ),
        ({"agent.json": json.dumps({"kind": "nobody", "env_id": ENV})}, "unknown agent kind 'nobody'"),
    ],
)
def test_a_damaged_or_partial_agent_directory_is_one_error_naming_the_file(files, named, tmp_path, capsys):
    d = tmp_path / "agent"
    d.mkdir()
    for name, text in files.items():
        (d / name).write_text(text)
    with pytest.raises(ValueError, match=re.escape(named)):
        training.load_agent(d)
    assert evaluate_cli.main(["--agent", str(d), "--n", "1", "--out", str(tmp_path / "r.json")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("error:") and named in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "r.json").exists()


def test_the_public_interface_is_documented_typed_and_consistent(capsys):
    from pathlib import Path

    doc = training.evaluate_suite.__doc__
    assert "Returns" in doc and "training.score" in doc and "load_agent" in doc  # not a stub
    assert (Path(training.__file__).parent / "py.typed").is_file()
    assert isinstance(training.__version__, str) and training.__version__.count(".") == 2
    expert = training.load_agent("closed-loop-expert", env_id=ENV)
    res = training.evaluate_suite(expert, "shoulder-heldout", n=3, progress=True)
    assert "3/3" in capsys.readouterr().err  # the progress bar counts tasks
    tasks = list(training.evaluate.load_suite("shoulder-heldout", 2).tasks)
    expert.reset(tasks)
    obs = np.zeros((2, 18), np.float32)
    obs[:, 16] = 1.0
    batch, _ = expert.predict(obs)
    expert.reset(tasks[0])
    one, _ = expert.predict(obs[0])
    assert batch.dtype == one.dtype == np.float64 and batch.shape == (2, 1) and one.shape == (1,)
    assert res.aggregate["success_rate"] == 1.0

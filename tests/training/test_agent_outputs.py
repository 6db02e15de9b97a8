"""Strict agent outputs: the evaluator takes ``(n, 1)`` or ``(n,)`` finite real numbers, nothing else; anything
else is one error naming the agent, the task and the step, with the tasks finished before kept (a partial result;
on the command line a partial file, said so in the error).  Actions beyond [-1, 1] are clipped, and counted per
task.  ``--unbatched``: a ``module:function`` of one observation.

On 429bc63 an (n, 2) output was accepted and its first column used, inf became full torque, strings and bools
passed, a scalar or (n + 1, 1) output was a reshape traceback and NaN a traceback with nothing saved."""

from __future__ import annotations

import json
import sys

import numpy as np
import pytest

import training
import training.evaluate as evaluate_cli
from training.common.agent import AgentOutputError
from training.evaluate import evaluate
from training.suites import load_suite

ENV = "RRPassiveShoulder-v0"
N = 64
BAD_STEP = 5


def _bad_from(task: int, step: int, bad):
    """A policy of zeros that returns ``bad(n)`` from step ``step`` of task ``task`` on (one task per batch)."""
    calls = {"n": 0}

    def policy(obs):
        k = calls["n"]
        calls["n"] += 1
        if k >= task * N + step:
            return bad(len(obs))
        return np.zeros((len(obs), 1))

    return policy


BAD = {
    "inf": (lambda n: np.full((n, 1), np.inf), "not finite"),
    "nan": (lambda n: np.full((n,), np.nan), "not finite"),
    "strings": (lambda n: np.array([["0.5"]] * n), "not real numbers"),
    "bools": (lambda n: np.ones((n, 1), dtype=bool), "not real numbers"),
    "two columns": (lambda n: np.zeros((n, 2)), r"shape \(1, 2\)"),
    "a scalar": (lambda n: 0.0, r"shape \(\)"),
    "one row too many": (lambda n: np.zeros((n + 1, 1)), r"shape \(2, 1\)"),
    "an object": (lambda n: [None] * n, "not real numbers"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_an_output_that_is_not_n_finite_numbers_is_one_error_naming_agent_task_and_step(case):
    bad, why = BAD[case]
    tasks = list(load_suite("shoulder-heldout", 3).tasks)
    agent = training.load_agent(_bad_from(1, BAD_STEP, bad), env_id=ENV, name="mine")
    with pytest.raises(AgentOutputError, match=why) as exc:
        evaluate(agent, ENV, tasks, J_star=[1.0] * 3, batch_size=1)
    msg = str(exc.value)
    assert "'mine'" in msg and "task 1" in msg and f"step {BAD_STEP}" in msg, msg
    assert (exc.value.agent, exc.value.task, exc.value.step) == ("mine", 1, BAD_STEP)
    part = exc.value.partial  # the task finished before, as a result of its own
    assert [t["index"] for t in part.tasks] == [0] and part.aggregate["n_tasks"] == 1
    assert part.extra["partial"]["error"] == msg


def test_an_agent_subclass_is_held_to_the_same_outputs():
    class Wide(training.Agent):
        name = "wide"

        def act(self, obs, deterministic):
            return np.zeros((len(obs), 2))

    with pytest.raises(AgentOutputError, match=r"'wide'.*task 0.*step 0.*shape \(2, 2\)"):
        evaluate(Wide(ENV), ENV, list(load_suite("shoulder-heldout", 2).tasks), J_star=[1.0, 1.0])


@pytest.fixture
def policies(tmp_path, monkeypatch):
    (tmp_path / "out_policies.py").write_text(
        "import numpy as np\n"
        "calls = []\n"
        "def nan_at_3(obs):\n"
        "    calls.append(1)\n"
        "    return np.full((len(obs), 1), np.nan if len(calls) > 3 else 0.0)\n"
        "def one(obs):\n"
        "    assert obs.shape == (18,), obs.shape\n"
        "    return 0.0\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    yield "out_policies"
    sys.modules.pop("out_policies", None)


def test_the_command_line_saves_the_finished_tasks_and_says_where(policies, tmp_path, capsys):
    out = tmp_path / "r.json"
    code = evaluate_cli.main(["--agent", f"{policies}:nan_at_3", "--env", ENV, "--n", "2", "--out", str(out)])
    lines = capsys.readouterr().err.strip().splitlines()  # the progress bar, then the error
    err = lines[-1]
    assert code == 2 and err.startswith("error:") and sum(x.startswith("error:") for x in lines) == 1, lines
    assert "Traceback" not in "".join(lines)
    partial = tmp_path / "r.partial.json"
    assert "nan_at_3" in err and "task 0" in err and "step 3" in err and str(partial) in err
    assert not out.exists()
    doc = json.loads(partial.read_text())
    assert doc["partial"]["error"] in err and doc["tasks"] == [] and doc["suite"]["name"] == "shoulder-heldout"
    assert evaluate_cli.main(["--agent", "zero", "--env", ENV, "--n", "1", "--out", str(out)]) == 0
    assert out.exists() and not partial.exists()  # a finished run leaves no earlier partial result beside it


def test_unbatched_takes_a_function_of_one_observation(policies, tmp_path, capsys):
    out = tmp_path / "r.json"
    assert (
        evaluate_cli.main(["--agent", f"{policies}:one", "--env", ENV, "--n", "2", "--out", str(out), "--unbatched"])
        == 0
    )
    assert json.loads(out.read_text())["aggregate"]["n_tasks"] == 2
    capsys.readouterr()
    for agent in ("zero", "training.agents:ZeroAgent"):  # a built-in, an Agent class: not functions
        assert evaluate_cli.main(["--agent", agent, "--env", ENV, "--n", "1", "--out", str(out), "--unbatched"]) == 2
        err = capsys.readouterr().err.strip()
        assert err.startswith("error:") and "--unbatched" in err and len(err.splitlines()) == 1, err


def test_actions_beyond_the_range_are_clipped_and_counted_per_task():
    def every_other(obs):
        k = np.round((1 - obs[:, 16]) * N).astype(int)  # the step, from the time left
        return np.select([k % 4 == 0, k % 4 == 2], [1.5, -1.5], 0.0)[:, None]  # beyond the range every other step

    tasks = list(load_suite("shoulder-heldout", 2).tasks)
    res = evaluate(training.load_agent(every_other, env_id=ENV), ENV, tasks, J_star=[1.0, 1.0])
    assert [t["steps"] for t in res.tasks] == [N, N]
    assert [t["clipped_steps"] for t in res.tasks] == [N // 2, N // 2]
    assert res.aggregate["clipped_steps"] == N and res.aggregate["clipped_task_rate"] == 1.0
    res = evaluate(training.load_agent("zero", env_id=ENV), ENV, tasks, J_star=[1.0, 1.0])
    assert [t["clipped_steps"] for t in res.tasks] == [0, 0] and res.aggregate["clipped_steps"] == 0
    # an SB3-style (actions, state) tuple counts by its actions, and a column of ints is numbers
    res = evaluate(
        training.load_agent(lambda o: (np.full((len(o), 1), 2), None), env_id=ENV), ENV, tasks, J_star=[1.0, 1.0]
    )
    assert [t["clipped_steps"] for t in res.tasks] == [t["steps"] for t in res.tasks]  # (until the overspeed)

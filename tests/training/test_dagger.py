"""DAgger end to end at tiny size: aggregated labels of the oracle, starting from a given BC agent; DART's noise."""

import json

import numpy as np
import pytest
import torch

from training import evaluate_suite, load_agent
from training.agents.experts import expert_demonstrations
from training.common.registry import make_agent
from training.common.rollout import collect
from training.learners.bc import BCConfig, train_bc
from training.learners.dagger import DAggerConfig, beta_schedule, train_dagger

ENV = "RRPassiveShoulder-v0"
torch.set_num_threads(1)


def test_dagger_aggregates_closed_loop_labels(tmp_path, shoulder_references):
    refs = shoulder_references
    demos = expert_demonstrations(ENV, refs)
    cfg = DAggerConfig(
        bc=BCConfig(env_id=ENV, hidden=(32, 32), epochs=10, patience=3),
        rounds=2,
        episodes_per_round=3,
        beta0=0.5,
        beta_decay=0.5,
        finetune_epochs=3,
    )
    assert beta_schedule(cfg) == [0.5, 0.25]
    agent, hist = train_dagger(demos, cfg, refs, tmp_path / "dagger")
    rounds = hist["rounds"]
    assert [r["round"] for r in rounds] == [0, 1, 2]
    assert rounds[1]["samples"] == len(demos) + rounds[1]["new_samples"] and rounds[2]["samples"] > rounds[1]["samples"]
    assert 0.2 < rounds[1]["expert_step_fraction"] < 0.8
    # only states inside the closed-loop expert's trusted region are labelled
    assert 0.0 < rounds[1]["label_fraction"] <= 1.0
    assert rounds[1]["new_samples"] == round(rounds[1]["label_fraction"] * 3 * 64)
    loaded = load_agent(tmp_path / "dagger", env_id=ENV)
    assert loaded.kind == "dagger"
    assert evaluate_suite(loaded, "shoulder-heldout", 3).aggregate["n_tasks"] == 3


def test_dagger_starts_from_a_given_bc_agent(tmp_path, shoulder_references):
    refs = shoulder_references
    demos = expert_demonstrations(ENV, refs)
    bc, _ = train_bc(
        demos, BCConfig(env_id=ENV, hidden=(16,), epochs=3, patience=3, feature_kind="invariant"), tmp_path / "bc"
    )
    cfg = DAggerConfig(bc=BCConfig(env_id=ENV), rounds=0, initial=str(tmp_path / "bc"))
    agent, hist = train_dagger(demos, cfg, refs, tmp_path / "dagger")
    assert hist["rounds"][0]["initial"] == str(tmp_path / "bc") and agent.kind == "dagger"
    assert agent.feature_kind == "invariant"  # the refits keep the initial network's features
    assert np.array_equal(agent.predict(demos.obs[:20])[0], bc.predict(demos.obs[:20])[0])
    with pytest.raises(ValueError, match="passive joint elbow vs shoulder"):  # demonstrations of the other arm
        train_dagger(
            demos, DAggerConfig(bc=BCConfig(env_id="RRPassiveElbow-v0"), rounds=0, initial=str(tmp_path / "bc")), refs
        )


def test_dagger_keeps_the_round_that_rolls_out_best(tmp_path, shoulder_references):
    """select_tasks: every round (BC start included) is rolled out on fresh validation tasks and the best is saved,
    so DAgger cannot end below its start on them; the validation tasks are neither held-out nor training tasks."""
    from training.common.validation import SELECT_SEED_BASE, validation_tasks
    from training.learners.bc import rollout_score
    from training.suites import RESERVED_SEEDS, load_suite

    refs = shoulder_references
    demos = expert_demonstrations(ENV, refs)
    cfg = DAggerConfig(
        bc=BCConfig(env_id=ENV, hidden=(32, 32), epochs=10, patience=3),
        rounds=2,
        episodes_per_round=3,
        finetune_epochs=3,
        select_tasks=6,
    )
    agent, hist = train_dagger(demos, cfg, refs, tmp_path / "dagger")
    rounds = hist["rounds"]
    keys = [(r["validation_success"], -r["validation_error"]) for r in rounds]
    best = max(range(len(keys)), key=lambda i: (keys[i], i))
    assert hist["selected_round"] == best == agent.meta["selected_round"]
    tasks = validation_tasks(agent.spec, 6, 0)
    assert rollout_score(agent, ENV, tasks) == (rounds[best]["validation_success"], rounds[best]["validation_error"])
    loaded = load_agent(tmp_path / "dagger", env_id=ENV)  # the saved weights are the selected round's
    assert rollout_score(loaded, ENV, tasks) == rollout_score(agent, ENV, tasks)
    assert SELECT_SEED_BASE not in RESERVED_SEEDS
    held_out = {t.x0 for t in load_suite("shoulder-heldout").tasks}
    assert not held_out & {t.x0 for t in tasks}
    with pytest.raises(ValueError, match="select_tasks"):
        DAggerConfig(select_tasks=-1)


def test_dart_rollouts_leave_the_plan_by_the_injected_noise_and_keep_the_oracles_labels(shoulder_references):
    """DART: the expert acts on every step with noise added; the visited states leave the noiseless rollout's by
    an amount that grows with the noise, and every label is the oracle's action at the state it visited."""
    refs = shoulder_references[:3]
    tasks = [r.task for r in refs]
    spread = {}
    for noise in (0.0, 0.01, 0.05):
        oracle = make_agent("open-loop-expert", ENV)
        d = collect(ENV, tasks, oracle, oracle, 1.0, refs, np.random.default_rng(3), action_noise=noise)
        assert d.source["action_noise"] == noise and d.source["expert_step_fraction"] == 1.0
        spread[noise] = d
    clean = spread[0.0]
    assert clean.source["rollout_success"] == 1.0
    dev = {s: float(np.abs(spread[s].obs - clean.obs).max()) for s in (0.01, 0.05)}
    assert 0.0 < dev[0.01] < dev[0.05]
    # the open-loop expert's label is u*_k whatever the state: the noisy rollouts carry the clean labels
    np.testing.assert_allclose(spread[0.05].actions, clean.actions)
    with pytest.raises(ValueError, match="action_noise"):
        DAggerConfig(action_noise=-0.1)


@pytest.mark.parametrize("initial", [False, True])
def test_dagger_interrupted_by_ctrl_c_resumes_after_its_last_round(
    initial, small_dataset, tmp_path, monkeypatch, capsys
):
    """``python -m training.learners.dagger`` stopped by Ctrl-C in its second round says "rerun the same command to
    resume"; the rerun continues after the first round (the rollouts of round 1 are not made again) and ends
    with the same weights and history as a run never interrupted."""
    import training.learners.dagger as dagger_module
    from training.learners.bc import main as bc_main

    out, _ = small_dataset
    data = ["--dataset", "rr/passive-shoulder/expert-v1", "--datasets-path", str(out)]
    small = ["--hidden", "16", "--epochs", "4", "--patience", "50", "--batch-size", "16"]
    argv = (
        data + small + ["--rounds", "3", "--episodes-per-round", "2", "--finetune-epochs", "2", "--select-tasks", "2"]
    )
    if initial:
        assert bc_main(data + small + ["--out", str(tmp_path / "bc")]) == 0
        argv += ["--initial", str(tmp_path / "bc")]
    assert dagger_module.main(argv + ["--out", str(tmp_path / "whole")]) == 0
    real, calls = dagger_module.collect, []

    def interrupted_in_round_2(*args, **kwargs):
        calls.append(1)
        if calls == [1, 1] and not interrupted:
            interrupted.append(True)
            raise KeyboardInterrupt
        return real(*args, **kwargs)

    interrupted: list = []

    monkeypatch.setattr(dagger_module, "collect", interrupted_in_round_2)
    capsys.readouterr()
    assert dagger_module.main(argv + ["--out", str(tmp_path / "cut")]) == 130
    assert capsys.readouterr().err.strip().splitlines()[-1] == "interrupted; rerun the same command to resume"
    calls.clear()
    assert dagger_module.main(argv + ["--out", str(tmp_path / "cut")]) == 0
    assert len(calls) == 2  # rounds 2 and 3 only
    whole, cut = (torch.load(tmp_path / d / "model.pt", weights_only=True)["state_dict"] for d in ("whole", "cut"))
    assert all(torch.equal(whole[k], cut[k]) for k in whole)
    hw, hc = (json.loads((tmp_path / d / "history.json").read_text()) for d in ("whole", "cut"))
    strip = lambda h: [{k: v for k, v in r.items() if k != "wall_s"} for r in h["rounds"]]  # noqa: E731
    assert strip(hw) == strip(hc) and hw["selected_round"] == hc["selected_round"]
    assert not (tmp_path / "cut" / "checkpoints").exists()

"""Behaviour cloning end to end at tiny size (train, save, load, evaluate), the loss weights of the last steps,
the mirrored training split."""

import json

import numpy as np
import pytest
import torch

from training import evaluate_suite, load_agent
from training.agents.experts import expert_demonstrations
from training.features import mirror_observations
from training.learners.bc import BCConfig, fit_bc, step_weights, train_bc

ENV = "RRPassiveShoulder-v0"
torch.set_num_threads(1)


def test_bc_train_save_load_evaluate(tmp_path, shoulder_references):
    refs = shoulder_references
    demos = expert_demonstrations(ENV, refs)
    assert len(demos) == 8 * 64 and demos.n_episodes == 8
    # the demonstrations are the optimal controls
    assert np.allclose(demos.actions[:64, 0] * 400.0, refs[0].u_star, rtol=1e-6, atol=1e-5)
    agent, hist = train_bc(demos, BCConfig(env_id=ENV, hidden=(32, 32), epochs=30, patience=5), tmp_path / "bc")
    assert hist["val_steps"] > 0 and hist["epochs_run"] <= 30
    assert min(hist["val_loss"]) == hist["best_val_loss"]
    loaded = load_agent(tmp_path / "bc", env_id=ENV)
    obs = demos.obs[:50]
    assert np.array_equal(agent.predict(obs)[0], loaded.predict(obs)[0])
    meta = json.loads((tmp_path / "bc" / "agent.json").read_text())
    assert meta["kind"] == "bc" and meta["feature_kind"] == "terminal"
    assert json.loads((tmp_path / "bc" / "config.json").read_text())["bc"]["hidden"] == [32, 32]
    res = evaluate_suite(loaded, "shoulder-heldout", 4)
    assert res.aggregate["n_tasks"] == 4 and res.agent["kind"] == "bc"


def test_step_weights_mark_the_last_steps_of_each_episode(shoulder_references):
    refs = shoulder_references
    demos = expert_demonstrations(ENV, refs)
    w = step_weights(demos.obs, 4, 20.0)
    per_episode = w[:, 0].reshape(8, 64)
    assert np.all(per_episode[:, -4:] == 20.0) and np.all(per_episode[:, :-4] == 1.0)
    assert np.all(step_weights(demos.obs, 4, 1.0) == 1.0)
    with pytest.raises(ValueError, match="final_steps_weight"):
        BCConfig(final_steps_weight=0.0)


def test_bc_mirror_doubles_the_training_split(shoulder_references):
    refs = shoulder_references
    demos = expert_demonstrations(ENV, refs)
    cfg = dict(env_id=ENV, hidden=(16,), epochs=2, patience=2)
    _, plain = fit_bc(demos, BCConfig(**cfg, mirror=False))
    _, mirrored = fit_bc(demos, BCConfig(**cfg, mirror=True))
    assert mirrored["train_steps"] == 2 * plain["train_steps"] and mirrored["val_steps"] == plain["val_steps"]
    with pytest.raises(ValueError, match="shape"):
        mirror_observations(demos.obs[0], demos.actions[:1])


def test_bc_keeps_the_weights_that_roll_out_best(tmp_path, shoulder_references):
    """select_tasks: the weights every select_every epochs and the best-loss ones are rolled out on validation
    tasks; the saved agent is the first with the highest (success, -median error), and turning it off leaves the
    config hash of the agents made before the option existed."""
    from training.common.provenance import settings_hash
    from training.learners.bc import bc_settings, rollout_score, validation_tasks

    demos = expert_demonstrations(ENV, shoulder_references)
    cfg = BCConfig(env_id=ENV, hidden=(32, 32), epochs=6, patience=50, select_tasks=4, select_every=2)
    agent, hist = train_bc(demos, cfg, tmp_path / "bc")
    sel = hist["selection"]
    assert [s["epoch"] for s in sel[:-1]] == [1, 3, 5]  # and the best-loss epoch last
    best = max(range(len(sel)), key=lambda i: ((sel[i]["success"], -sel[i]["median_error"]), -i))
    assert hist["selected_epoch"] == sel[best]["epoch"]
    tasks = validation_tasks(agent.spec, 4, 0)
    loaded = load_agent(tmp_path / "bc", env_id=ENV)
    assert rollout_score(loaded, ENV, tasks) == (sel[best]["success"], sel[best]["median_error"])
    off = BCConfig(env_id=ENV, hidden=(32, 32), epochs=6, patience=50)
    legacy = {k: v for k, v in bc_settings(off, demos)["bc"].items()}
    assert "select_tasks" not in legacy and settings_hash(bc_settings(off, demos)) != settings_hash(
        bc_settings(cfg, demos)
    )


class _InterruptedAt:
    """A stand-in for BC's tqdm that stops the fit with Ctrl-C (``KeyboardInterrupt``) when it reaches ``epoch``."""

    def __init__(self, epoch: int):
        self.epoch = epoch

    def __call__(self, iterable, **kwargs):
        stop = self.epoch

        class Bar:
            def __iter__(self):
                for e in iterable:
                    if e == stop:
                        raise KeyboardInterrupt
                    yield e

            def set_postfix(self, **kw):
                pass

            def close(self):
                pass

        return Bar()


@pytest.mark.parametrize("select", [0, 3])
def test_bc_interrupted_by_ctrl_c_resumes_to_the_uninterrupted_agent(
    select, small_dataset, tmp_path, monkeypatch, capsys
):
    """``python -m training.learners.bc`` stopped by Ctrl-C says "rerun the same command to resume", and the rerun continues
    from the saved state of the fit (not from scratch) and ends with the same weights, history and selection as a
    run never interrupted."""
    import training.learners.bc as bc

    out, _ = small_dataset
    argv = [
        "--dataset",
        "rr/passive-shoulder/expert-v1",
        "--datasets-path",
        str(out),
        "--hidden",
        "16",
        "16",
        "--epochs",
        "12",
        "--patience",
        "50",
        "--batch-size",
        "16",
    ]
    if select:
        argv += ["--select-tasks", str(select), "--select-every", "4"]
    assert bc.main(argv + ["--out", str(tmp_path / "whole")]) == 0
    monkeypatch.setattr(bc, "CHECKPOINT_SECONDS", 0.0)  # save at every epoch
    monkeypatch.setattr(bc, "tqdm", _InterruptedAt(7))
    capsys.readouterr()
    assert bc.main(argv + ["--out", str(tmp_path / "cut")]) == 130
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["interrupted; rerun the same command to resume"], err
    assert not (tmp_path / "cut" / "agent.json").exists() and bc.checkpoint_path(tmp_path / "cut").is_file()
    monkeypatch.setattr(bc, "tqdm", _InterruptedAt(-1))
    assert bc.main(argv + ["--out", str(tmp_path / "cut")]) == 0
    whole, cut = (torch.load(tmp_path / d / "model.pt", weights_only=True)["state_dict"] for d in ("whole", "cut"))
    assert all(torch.equal(whole[k], cut[k]) for k in whole)
    hw, hc = (json.loads((tmp_path / d / "history.json").read_text()) for d in ("whole", "cut"))
    assert hc["resumed_from_epoch"] == 7
    for key in ("train_loss", "val_loss", "best_val_loss", "epochs_run", "selection", "selected_epoch"):
        assert hw.get(key) == hc.get(key), key
    assert not (tmp_path / "cut" / "checkpoints").exists()  # removed with the agent saved
    # a checkpoint of other settings in --out is refused, not thrown away
    monkeypatch.setattr(bc, "tqdm", _InterruptedAt(3))
    assert bc.main(argv + ["--out", str(tmp_path / "other")]) == 130
    assert bc.main(argv + ["--out", str(tmp_path / "other"), "--lr", "0.002"]) == 2
    assert "unfinished BC fit of other settings" in capsys.readouterr().err

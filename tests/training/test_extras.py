"""A missing optional dependency gets an ImportError naming the extra, not a bare ModuleNotFoundError."""

import subprocess
import sys

import pytest

from training.common.extras import available, require


def test_require_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "torch", None)  # import of torch now fails, as if it were not installed
    monkeypatch.setitem(sys.modules, "minari", None)
    assert not available("torch") and available("numpy")
    require("numpy", by="x")  # present: no error
    with pytest.raises(
        ImportError,
        match=r"training.learners.bc needs torch, part of the 'train' extra: "
        r"pip install 'rr-underactuated\[train\]'",
    ):
        require("torch", "numpy", by="training.learners.bc")
    with pytest.raises(
        ImportError,
        match=r"needs torch, minari, part of the 'datasets' and 'train' extras: "
        r"pip install 'rr-underactuated\[datasets,train\]'",
    ):
        require("torch", "minari", by="training.learners.dagger")


@pytest.mark.parametrize(
    "module, blocked, extra",
    [
        ("training.learners.bc", "torch", "train"),
        ("training.learners.ppo", "stable_baselines3", "train"),
        ("training.datasets", "minari", "datasets"),
    ],
)
def test_training_modules_name_their_extra(module, blocked, extra):
    code = (
        f"import sys; sys.modules[{blocked!r}] = None\n"
        f"try:\n    import {module}\nexcept ImportError as e:\n    print(e)\nelse:\n    print('imported')"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120).stdout
    assert f"part of the '{extra}' extra" in out, out


def test_the_base_packages_the_evaluator_and_the_built_in_agents_need_no_extra():
    code = (
        "import sys\nfor m in ('torch', 'stable_baselines3', 'minari', 'h5py'): sys.modules[m] = None\n"
        "import rr_env, expert, gymnasium as gym\n"
        "env = gym.make('RRPassiveElbow-v0'); env.reset(seed=0); env.step(env.action_space.sample())\n"
        "import training\n"
        "res = training.evaluate_suite(training.load_agent('zero', env_id='RRPassiveShoulder-v0'), 'shoulder-heldout', 2)\n"
        "print('ok', res.aggregate['n_tasks'])"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.stdout.strip().endswith("ok 2"), out.stderr[-2000:]

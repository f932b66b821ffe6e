"""Smoke test of an installed pcmarl wheel, run in a fresh virtual environment that has no Rust
toolchain (python/test.sh builds the wheel and runs this): every module imports, passes
PettingZoo's API tests in both APIs, reproduces its seeded reset, and VecEnv steps."""

import shutil
import sys

import numpy as np
from pettingzoo.test import api_test, parallel_api_test

import pcmarl
from pcmarl.mpe import VecEnv, mpe_environments, mpe_environments_1_1



def main() -> int:
    assert shutil.which("cargo") is None, "the smoke test must run without a Rust toolchain"
    native = sys.modules["pcmarl._native"].__file__
    assert native.endswith(".abi3.so"), f"not an abi3 extension: {native}"
    modules = {**mpe_environments, **mpe_environments_1_1}
    for key, m in modules.items():
        name = key.split("/", 1)[1]
        parallel_api_test(m.parallel_env(), num_cycles=30)
        api_test(m.env(), num_cycles=10)
        a, _ = m.parallel_env().reset(seed=7)
        b, _ = m.parallel_env().reset(seed=7)
        assert all(np.array_equal(a[k], b[k]) for k in a), name
    envs = VecEnv("simple_spread", num_envs=8, seed=0, continuous_actions=True)
    envs.reset()
    rng = np.random.default_rng(0)
    for _ in range(30):
        envs.step(rng.random(envs.action_shape, dtype=np.float32))
    # The Trainer, stepped in Rust, and a policy loaded back from its run directory.
    import tempfile

    from pcmarl.mpe import simple_spread_v3

    with tempfile.TemporaryDirectory() as tmp:
        env = simple_spread_v3.parallel_env(continuous_actions=True)
        trainer = pcmarl.Trainer(env, "maddpg-3pc", episodes=12, batch=8, buffer=400)
        result = trainer.train(out=f"{tmp}/run", progress=False)
        assert result.status == "finished" and trainer.stepped_in_rust, result
        obs, _ = env.reset(seed=1)
        assert set(pcmarl.load_policy(f"{tmp}/run").act(obs)) == set(env.agents)
    print(f"wheel smoke test: {len(modules)} modules, VecEnv and the Trainer passed ({pcmarl.__name__}, {native})")
    return 0


if __name__ == "__main__":
    sys.exit(main())

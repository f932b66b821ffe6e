"""Python-side throughput of the Rust MPE against mpe2, VMAS and the Rust-native figure.

    python python/bench/bench.py [--scenario simple_spread] [--envs 1,64,1024] [--seconds 2]
                                 [--threads 1] [--mode continuous] [--rust-bin PATH] [--no-rust]

Everything runs random actions in 25-step episodes on one thread unless ``--threads`` says
otherwise, and counts environment steps per second (one step of one environment = 1):

- ``pcmarl VecEnv``: ``pcmarl.mpe.VecEnv(scenario, B)``, auto-reset, actions drawn beforehand
  (a pool of 64 random batches cycled through), so the figure is the environment's, not numpy's
  random generator's.
- ``pcmarl parallel_env``: the PettingZoo drop-in, one environment, dict in and out.
- ``mpe2``: ``mpe2.<module>.parallel_env``, one environment (mpe2 has no batch API; B copies
  stepped in a Python loop run at the same per-environment rate, measured for B > 1 anyway).
- ``VMAS``: ``vmas.make_env(scenario, num_envs=B, device="cpu")`` if ``vmas`` imports
  (``pip install vmas``; it is not among the test requirements, it brings torch).
- ``Rust native``: ``cargo run --release -p pcmarl -- bench env --scenario S`` (or ``--rust-bin``),
  its default 16 environments per thread, and again with ``--envs B`` for each batch size.
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import subprocess
import sys
import time
import warnings

import numpy as np

MODULE = {
    "simple": "simple_v3",
    "simple_adversary": "simple_adversary_v3",
    "simple_crypto": "simple_crypto_v3",
    "simple_push": "simple_push_v3",
    "simple_reference": "simple_reference_v3",
    "simple_speaker_listener": "simple_speaker_listener_v4",
    "simple_spread": "simple_spread_v3",
    "simple_tag": "simple_tag_v3",
    "simple_world_comm": "simple_world_comm_v3",
}
ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", ".."))


def timed(step, seconds, per_call):
    """Calls ``step`` for about ``seconds``; returns steps per second."""
    step()
    n = 0
    t0 = time.perf_counter()
    deadline = t0 + seconds
    while True:
        for _ in range(10):
            step()
        n += 10
        now = time.perf_counter()
        if now >= deadline:
            return n * per_call / (now - t0)


def bench_vec(scenario, num_envs, seconds, continuous, threads):
    from pcmarl.mpe import VecEnv

    vec = VecEnv(scenario, num_envs, seed=0, threads=threads, continuous_actions=continuous)
    vec.reset()
    rng = np.random.default_rng(0)
    pool = [vec.sample_actions(rng) for _ in range(64)]
    it = iter(range(1 << 62))

    def step():
        vec.step(pool[next(it) % 64])

    return timed(step, seconds, num_envs)


def bench_pettingzoo(make, seconds, continuous, num_envs=1):
    """A PettingZoo parallel env factory, ``num_envs`` copies stepped in a Python loop."""
    envs = [make(continuous_actions=continuous) for _ in range(num_envs)]
    rng = np.random.default_rng(0)
    for k, e in enumerate(envs):
        e.reset(seed=k)
    agents = envs[0].possible_agents
    spaces = {a: envs[0].action_space(a) for a in agents}
    if continuous:
        pool = [{a: rng.random(spaces[a].shape, dtype=np.float32) for a in agents} for _ in range(64)]
    else:
        pool = [{a: int(rng.integers(spaces[a].n)) for a in agents} for _ in range(64)]
    it = iter(range(1 << 62))

    def step():
        acts = pool[next(it) % 64]
        for e in envs:
            if not e.agents:
                e.reset()
            e.step(acts)

    return timed(step, seconds, num_envs)


def bench_vmas(scenario, num_envs, seconds, continuous):
    import torch
    import vmas

    torch.set_num_threads(1)
    name = {"simple_spread": "simple_spread"}.get(scenario, scenario)
    env = vmas.make_env(
        name, num_envs=num_envs, device="cpu", continuous_actions=continuous, max_steps=25, seed=0
    )
    env.reset()
    gen = torch.Generator().manual_seed(0)

    def draw():
        out = []
        for agent in env.agents:
            if continuous:
                out.append(torch.rand((num_envs, env.get_agent_action_size(agent)), generator=gen) * 2 - 1)
            else:
                out.append(torch.randint(0, 5, (num_envs,), generator=gen))
        return out

    pool = [draw() for _ in range(16)]
    it = iter(range(1 << 62))
    count = [0]

    def step():
        _, _, dones, _ = env.step(pool[next(it) % 16])
        count[0] += 1
        if count[0] % 25 == 0:
            env.reset()

    return timed(step, seconds, num_envs)


def rust_native(scenario, seconds, continuous, threads, binary, envs=None):
    mode = "continuous" if continuous else "discrete"
    args = ["bench", "env", "--scenario", scenario, "--seconds", str(seconds), "--mode", mode,
            "--threads", str(threads)]
    if envs is not None:
        args += ["--envs", str(max(1, envs // threads))]
    cmd = [binary] + args if binary else ["cargo", "run", "-q", "--release", "-p", "pcmarl", "--"] + args
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, check=True).stdout
    m = re.search(r"steps_per_sec:\s*([0-9.e+]+)", out)
    return float(m.group(1)) if m else float("nan"), " ".join(cmd)


def fmt(x):
    if x != x:
        return "n/a"
    if x >= 1e6:
        return f"{x / 1e6:.2f} M"
    if x >= 1e3:
        return f"{x / 1e3:.1f} k"
    return f"{x:.0f}"


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scenario", default="simple_spread", choices=sorted(MODULE))
    p.add_argument("--envs", default="1,64,1024")
    p.add_argument("--seconds", type=float, default=2.0)
    p.add_argument("--threads", type=int, default=1)
    p.add_argument("--mode", default="continuous", choices=["continuous", "discrete"])
    p.add_argument("--rust-bin", default=None, help="a built `pcmarl` binary instead of cargo run")
    p.add_argument("--no-rust", action="store_true")
    p.add_argument("--no-vmas", action="store_true")
    p.add_argument("--mpe2-envs", default="1,64", help="batch sizes run for mpe2 (a Python loop)")
    a = p.parse_args(argv)
    warnings.simplefilter("ignore")
    continuous = a.mode == "continuous"
    sizes = [int(x) for x in a.envs.split(",")]
    module = MODULE[a.scenario]
    rows = []

    native = float("nan")
    if not a.no_rust:
        native, cmd = rust_native(a.scenario, a.seconds, continuous, a.threads, a.rust_bin)
        print(f"Rust native ({cmd}): {fmt(native)} steps/s", flush=True)

    ours = importlib.import_module(f"pcmarl.mpe.{module}")
    single = bench_pettingzoo(ours.parallel_env, a.seconds, continuous)
    print(f"pcmarl parallel_env (1 env, dicts): {fmt(single)} steps/s", flush=True)

    mpe2 = {}
    try:
        ref = importlib.import_module(f"mpe2.{module}")
        for b in [int(x) for x in a.mpe2_envs.split(",") if x]:
            mpe2[b] = bench_pettingzoo(ref.parallel_env, a.seconds, continuous, b)
            print(f"mpe2 parallel_env ({b} envs): {fmt(mpe2[b])} steps/s", flush=True)
    except ImportError:
        print("mpe2 is not installed", flush=True)
    mpe2_rate = mpe2.get(1, float("nan"))

    vmas_ok = not a.no_vmas
    if vmas_ok:
        try:
            import vmas  # noqa: F401
        except ImportError as e:
            print(f"VMAS not available: {e}", flush=True)
            vmas_ok = False

    for b in sizes:
        vec = bench_vec(a.scenario, b, a.seconds, continuous, a.threads)
        nat_b = float("nan")
        if not a.no_rust:
            nat_b, _ = rust_native(a.scenario, a.seconds, continuous, a.threads, a.rust_bin, b)
        vm = bench_vmas(a.scenario, b, a.seconds, continuous) if vmas_ok else float("nan")
        rows.append((b, vec, vm, nat_b))
        print(f"pcmarl VecEnv ({b} envs): {fmt(vec)} steps/s; Rust native with {b} envs: "
              f"{fmt(nat_b)}; VMAS: {fmt(vm)}", flush=True)

    print()
    print(f"{a.scenario}, {a.mode} actions, {a.threads} thread(s); environment steps per second")
    print()
    print("| envs | pcmarl VecEnv | vs Rust native (16 envs) | Rust native (same envs) | vs it "
          "| vs mpe2 (per env) | VMAS (CPU) | mpe2 |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|")
    for b, vec, vm, nat_b in rows:
        m = mpe2.get(b, mpe2_rate)
        print(
            f"| {b} | {fmt(vec)} | {vec / native:.0%} | {fmt(nat_b)} | {vec / nat_b:.0%} "
            f"| {vec / mpe2_rate:.0f}× | {fmt(vm)} | {fmt(m)} |"
        )
    print()
    print(f"pcmarl parallel_env, 1 env: {fmt(single)} ({single / mpe2_rate:.0f}× mpe2); "
          f"Rust native: {fmt(native)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

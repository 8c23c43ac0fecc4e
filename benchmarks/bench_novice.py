"""Speed of the novice ensemble: one-observation act_and_doubt against a naive torch
loop, doubt throughput on a large batch, and training time.

    python benchmarks/bench_novice.py [--quick]

Targets: act_and_doubt on one observation <= 20 us median; doubt >= 1e6 obs/s on a
1,000,000-row batch; fitting 20,000 samples <= 5 s. Prints medians.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import torch

from hgd.novice import Ensemble, EnsembleConfig
from hgd.novice.config import input_scale

OBS_SCALE = np.array([1.5, 0.1, 5.0, 2.0, 2.0, 40.0, 40.0])  # y, theta, speed, l_l, l_r, d_l, d_r
OBS_SHIFT = np.array([0.0, 0.0, 25.0, 2.0, 2.0, 50.0, 50.0])


def synthetic(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Observations on roughly the world's scales and a smooth lane-keeping-like policy."""
    rng = np.random.default_rng(seed)
    obs = OBS_SHIFT + OBS_SCALE * rng.uniform(-1.0, 1.0, size=(n, 7))
    steer = 0.3 * np.tanh(-0.8 * obs[:, 0] - 2.0 * obs[:, 1] + 0.02 * (obs[:, 5] - obs[:, 6]))
    speed = np.clip(0.9 * obs[:, 2] + 0.05 * np.minimum(obs[:, 5], obs[:, 6]), 15.0, 35.0)
    return obs, np.stack([steer, speed], axis=1)


def per_call_us(fn, inputs: np.ndarray, calls: int) -> tuple[float, float]:
    """Median and 90th percentile of individually timed calls, in microseconds."""
    for x in inputs[:200]:  # warm caches and any lazy initialisation
        fn(x)
    times = []
    clock = time.perf_counter_ns
    for i in range(calls):
        x = inputs[i % len(inputs)]
        t0 = clock()
        fn(x)
        times.append(clock() - t0)
    times.sort()
    return times[len(times) // 2] / 1e3, times[int(0.9 * len(times))] / 1e3


def torch_loop_baseline(ensemble: Ensemble):
    """The naive design: M separate nn.Sequential MLPs with the same weights, called in
    a Python loop; normalisation, mean and ddof=1 variance done in torch."""
    act_fn = torch.nn.Tanh if ensemble.config.activation == "tanh" else torch.nn.ReLU
    nets = []
    for m in range(ensemble.members):
        layers: list[torch.nn.Module] = []
        for i, (w, b) in enumerate(zip(ensemble.weights, ensemble.biases)):
            linear = torch.nn.Linear(w.shape[1], w.shape[2])
            with torch.no_grad():
                linear.weight.copy_(torch.from_numpy(w[m].T.copy()))
                linear.bias.copy_(torch.from_numpy(b[m].copy()))
            layers.append(linear)
            if i < len(ensemble.weights) - 1:
                layers.append(act_fn())
        nets.append(torch.nn.Sequential(*layers).eval())
    norm = {k: torch.from_numpy(v.copy()) for k, v in ensemble.normalisation.items()}
    obs_scale = torch.from_numpy(input_scale(ensemble.normalisation["obs_std"]).astype(np.float32))

    def act_and_doubt(obs: np.ndarray) -> tuple[np.ndarray, float]:
        with torch.inference_mode():
            x = (torch.as_tensor(obs, dtype=torch.float32) - norm["obs_mean"]) * obs_scale
            out = torch.stack([net(x) for net in nets]) * norm["act_std"] + norm["act_mean"]
            return out.mean(0).numpy(), float(torch.linalg.vector_norm(out.var(0)))

    return act_and_doubt


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats (a smoke run)")
    args = parser.parse_args()
    calls, batch_repeats, fit_repeats = (2_000, 1, 1) if args.quick else (20_000, 5, 3)

    print(f"torch {torch.__version__}, numpy {np.__version__}, torch threads {torch.get_num_threads()}")
    config = EnsembleConfig()
    print(f"config: members={config.members} hidden={config.hidden} activation={config.activation}")

    # ---- training time
    for n in (10_000, 20_000):
        obs, actions = synthetic(n, seed=n)
        walls, report = [], None
        for _ in range(fit_repeats):
            t0 = time.perf_counter()
            ensemble, report = Ensemble.fit(obs, actions, config)
            walls.append(time.perf_counter() - t0)
        print(
            f"fit {n:>6} samples: median {statistics.median(walls):.2f} s over {fit_repeats} "
            f"(epochs {report.epochs_run}, best val MSE {max(report.best_val_loss):.2e} normalised)"
        )

    # ---- one observation
    probe, _ = synthetic(1000, seed=1)
    ours_med, ours_p90 = per_call_us(ensemble.act_and_doubt, probe, calls)
    baseline = torch_loop_baseline(ensemble)
    a_ref, d_ref = baseline(probe[0])
    a_ours, d_ours = ensemble.act_and_doubt(probe[0])
    assert np.allclose(a_ref, a_ours, rtol=1e-4, atol=1e-4), (a_ref, a_ours)
    base_med, base_p90 = per_call_us(baseline, probe, calls)
    print(f"act_and_doubt, 1 obs:        median {ours_med:7.2f} us (p90 {ours_p90:.2f})   target <= 20 us")
    print(f"torch loop baseline, 1 obs:  median {base_med:7.2f} us (p90 {base_p90:.2f})")
    print(f"speed-up over baseline:      {base_med / ours_med:.1f}x")
    print(f"  (doubt agrees: ours {d_ours:.6e}, baseline {d_ref:.6e})")

    # ---- large batch
    n = 1_000_000
    big, _ = synthetic(n, seed=2)
    ensemble.doubt(big[:10_000])  # warm-up
    walls = []
    for _ in range(batch_repeats):
        t0 = time.perf_counter()
        ensemble.doubt(big)
        walls.append(time.perf_counter() - t0)
    rate = n / statistics.median(walls)
    print(f"doubt, {n:,} obs:       median {statistics.median(walls):.3f} s = {rate / 1e6:.2f} M obs/s   target >= 1 M/s")
    t0 = time.perf_counter()
    ensemble.act_and_doubt(big)
    print(f"act_and_doubt, {n:,} obs: {time.perf_counter() - t0:.3f} s (one run)")


if __name__ == "__main__":
    main()

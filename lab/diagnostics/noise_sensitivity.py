"""What exploration noise on alpha_ddot costs a PID loop (issue 39, research; not imported
by the package): on the fitted linear plant, the tuned PID of the pivot (classical, or
tracking the applied action as the residual base law does) with AR(1) noise of std
``std`` and correlation ``rho`` added to its output, 10 Table-I single gusts
(sample_gusts(1, default_rng(i)), i < 10), 100 steps. Output: one line per (std, rho),
the mean and std of the episode reward in either form.

    .venv/bin/python lab/diagnostics/noise_sensitivity.py --pivot quarter \
        > lab/runs/quarter_single_residual_pid/noise_sensitivity.txt
    .venv/bin/python lab/diagnostics/noise_sensitivity.py --pivot mid \
        > lab/runs/mid_three_residual_pid/noise_sensitivity_mid.txt
"""

import argparse

import numpy as np

from gustctrl.controllers import controller_from_spec
from gustctrl.gusts import sample_gusts
from gustctrl.plant.linear import LinearPlant
from gustctrl.reward import episode_rewards

#: The PID of each pivot (controllers/baselines.json): at quarter chord "tuned PID
#: (IBPM)", the residual-PID run's base law; at mid chord "tuned PID, kt = 1/dt".
SPECS = {
    "quarter": ("pid:kp=5.425375041170585,ki=285.46830835943086,kd=0.04611685804459731,"
                "tf=0.03,kt=33.333333333333336"),
    "mid": ("pid:kp=32.35064822786476,ki=1924.8554025343649,kd=1.9997567895534982,"
            "tf=0.03,kt=33.333333333333336"),
}
ROWS = ((0, 0), (0.1, 0.9), (0.1, 0), (0.03, 0.9), (0.03, 0), (0.3, 0.9))


def run(pivot: str, form: str, std: float, rho: float, n: int = 10) -> tuple[float, float]:
    tot = []
    for i in range(n):
        rng = np.random.default_rng(100 + i)
        gusts = sample_gusts(1, np.random.default_rng(i))
        plant = LinearPlant(pivot=pivot, model="fitted")
        pid = controller_from_spec(SPECS[pivot] + (",track_applied=true" if form == "tracking"
                                                   else ""))
        pid.bind(plant)
        pid.reset()
        m = plant.reset(gusts)
        eps, cls, acts = 0.0, [], []
        for _ in range(100):
            u = pid(m)
            eps = rho * eps + np.sqrt(1 - rho**2) * std * rng.standard_normal()
            a = float(np.clip(u + eps, -10, 10))
            m, _ = plant.step(a)
            cls.append(m.cl)
            acts.append(a)
        tot.append(float(np.sum(episode_rewards(np.array(cls), np.array(acts), False))))
    return round(float(np.mean(tot)), 2), round(float(np.std(tot)), 2)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--pivot", choices=sorted(SPECS), required=True)
    pivot = p.parse_args().pivot
    print("std rho (tracking mean, std) (classical mean, std)")
    for std, rho in ROWS:
        print(std, rho, run(pivot, "tracking", std, rho), run(pivot, "classical", std, rho))


if __name__ == "__main__":
    main()

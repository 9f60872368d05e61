"""What exploration noise on alpha_ddot costs the mid-chord PID loop (linear plant,
fitted model): the tuned PID with kt = 1/dt of controllers/baselines.json (classical, or
tracking the applied action as the residual base law does) with AR(1) noise of std
``std`` and correlation ``rho`` added to its output, 10 Table-I single gusts
(sample_gusts(1, default_rng(i)), i < 10), 100 steps. The mid-chord twin of
lab/runs/quarter_single_residual_pid/noise_sensitivity.py. Research script, not part of
the package; output in noise_sensitivity_mid.txt.

    .venv/bin/python lab/runs/mid_three_residual_pid/noise_sensitivity_mid.py
"""

import numpy as np

from gustctrl.controllers import controller_from_spec
from gustctrl.gusts import sample_gusts
from gustctrl.plant.linear import LinearPlant
from gustctrl.reward import episode_rewards

spec = ("pid:kp=32.35064822786476,ki=1924.8554025343649,kd=1.9997567895534982,tf=0.03,"
        "kt=33.333333333333336")


def run(form, std, rho, n=10):
    tot = []
    for i in range(n):
        rng = np.random.default_rng(100 + i)
        gusts = sample_gusts(1, np.random.default_rng(i))
        plant = LinearPlant(pivot="mid", model="fitted")
        pid = controller_from_spec(spec + (",track_applied=true" if form == "tracking" else ""))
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
    return round(np.mean(tot), 2), round(np.std(tot), 2)


print("std rho (tracking mean, std) (classical mean, std)")
for std, rho in ((0, 0), (0.03, 0.9), (0.1, 0.9), (0.3, 0.9)):
    print(std, rho, run("tracking", std, rho), run("classical", std, rho))

"""The numbers the paper reports, for comparison (Liu & Eldredge, "Attention on flow
control: transformer-based reinforcement learning for lift regulation in highly disturbed
flows")."""

from __future__ import annotations

#: The paper's reported numbers (sum of rewards, mean over its cases), for comparison.
PAPER = {
    "quarter_single_p": {0: 16.64, 1: 53.71, 2: 74.29, 3: -14599.92, 4: -18998.54},
    "quarter_single_rl": (90.33, 0.64),
    "mid_single_no_control": 15.0,
    "mid_single_best_kp": 60,
    "mid_three_no_control": -175.0,
    "mid_three_best_kp": 70,
}


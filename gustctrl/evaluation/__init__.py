"""Evaluation of controllers on named, seeded gust case sets: parallel, cached, comparable.

Case sets
    ``"<name>-<count>"`` with name in single, two, ..., eight (or ``n<k>`` for k gusts):
    ``single-15`` is the paper's 15 single-gust cases, ``three-45`` its 45 three-gust
    cases. Case i of a set with k gusts is ``sample_gusts(k, rng)`` with ``rng`` seeded by
    ``SeedSequence(EVAL_ENTROPY, spawn_key=(1, k, i))``, so ``single-15`` is the first 15
    cases of ``single-100`` and no case depends on the machine, the worker count or the
    order of evaluation. ``"single-15:3"`` is case 3 (0-based) alone, ``"single-15:0,4"``
    two of them. Training cases come from `training_rng` / ``"train:single-30"`` (spawn
    key domain 2, user seed), which can never reproduce an evaluation case;
    `check_training_cases` asserts it for a given list.

Evaluation
    `evaluate` (or an `Evaluator`, which keeps its worker pool across calls) runs every
    (controller, case) pair in a spawn-safe process pool, or as Ray tasks on a cluster
    (``runner=gustctrl.cluster.RayRunner(...)``); each worker builds its own plant from a
    picklable `PlantSpec` or factory. Per-case metrics are cached on disk
    (`gustctrl.cache`: checksummed, schema-checked, locked while computed) keyed by a hash
    of (plant config, canonical controller spec and the content of files it names, the
    case's gusts, number of steps, reward config, gustctrl version, solver revision and
    `runtime_key`: machine, thread settings, developed flow), so a rerun costs nothing.
    Determinism promised: same machine, same thread settings, same inputs give
    bit-identical metrics; other thread counts agree to ~1e-12.

Paired comparison
    `paired` compares two results on the same cases case by case (mean and median
    difference, wins, a bootstrap interval, the Wilcoxon test); `load_results` reads the
    JSON that ``gustctrl evaluate --out`` and ``gustctrl sweep --out`` write.

Studies
    `sweep_kp` (the paper's ``fig:eval_single_mid``, ``fig:eval_three_mid``,
    ``tab:p_control``), `tune_pid` (Nelder-Mead on log-gains, or a seeded random search,
    maximising the mean episode reward over a training set; reports its evaluation cost).
"""

from gustctrl.evaluation.cases import (
    EVAL_ENTROPY,
    GUST_COUNT_NAMES,
    KNOWN_DIGESTS,
    Case,
    case_digest,
    case_rng,
    case_rng_gusts,
    case_set,
    check_training_cases,
    parse_cases,
    training_rng,
)
from gustctrl.evaluation.evaluator import (
    EvaluationResult,
    Evaluator,
    PlantLike,
    evaluate,
    plant_factory,
    results_table,
    runtime_key,
)
from gustctrl.evaluation.paired import PairedComparison, load_results, paired, select_result
from gustctrl.evaluation.paper import PAPER
from gustctrl.evaluation.sweeps import SweepResult, TuneResult, sweep, sweep_kp, tune_pid
from gustctrl.plant.factory import PlantSpec, make_plant

__all__ = [
    "EVAL_ENTROPY",
    "GUST_COUNT_NAMES",
    "KNOWN_DIGESTS",
    "PAPER",
    "Case",
    "EvaluationResult",
    "Evaluator",
    "PairedComparison",
    "PlantLike",
    "PlantSpec",
    "SweepResult",
    "TuneResult",
    "case_digest",
    "case_rng",
    "case_rng_gusts",
    "case_set",
    "check_training_cases",
    "evaluate",
    "load_results",
    "make_plant",
    "paired",
    "parse_cases",
    "plant_factory",
    "results_table",
    "runtime_key",
    "select_result",
    "sweep",
    "sweep_kp",
    "training_rng",
    "tune_pid",
]

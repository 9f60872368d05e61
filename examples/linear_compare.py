"""Where Theodorsen/Kussner superposition holds and where it fails: the IBPM plant against
the classical and the fitted linear models, for a small pitch manoeuvre, a weak gust and
the paper's one, three and eight gusts, on both pivots.

    OMP_NUM_THREADS=1 python examples/linear_compare.py [--coarse] \
        [--out gustctrl-out/linear_compare]

Writes compare_<pivot>.png / .csv / .json into the output folder and prints the relative
lift errors ||C_L,lin - C_L,ibpm||_2 / ||C_L,ibpm||_2. The IBPM runs take about a minute
per pivot on the paper grid the first time; they are cached on disk after that.
"""

from __future__ import annotations

import argparse

from gustctrl.flow import Grid
from gustctrl.studies.linear_compare import run_comparison, write_comparison

CASES = ("single-15:0", "three-45:0", "eight-15:0")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--coarse", action="store_true", help="coarse IBPM grid (dx = 0.03)")
    ap.add_argument("--out", default="gustctrl-out/linear_compare")
    args = ap.parse_args()
    grid = Grid((-1.395, 2.175), (-0.885, 0.885), 0.03) if args.coarse else None
    for pivot in ("mid", "quarter"):
        results = run_comparison(CASES, pivot, ("classical", "fitted"), grid, progress=True)
        paths = write_comparison(results, args.out, stem=f"compare_{pivot}")
        print(f"\n{pivot} chord: relative C_L error (classical / fitted), peak |C_L| of IBPM")
        for r in results:
            row = r.row()
            own = row.get("error_ibpm-scaled")
            print(f"  {row['input']:<22} {row['error_classical']:6.3f} / "
                  f"{row['error_fitted']:6.3f}   peak {row['peak_cl_ibpm']:.3f}"
                  + (f"   (IBPM vs its scaled weak run: {own:.3f})" if own is not None else ""))
        print(f"  figure: {paths['png']}")


if __name__ == "__main__":
    main()

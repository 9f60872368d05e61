"""Studies: runs of the viscous plant, the closed loop and plots that produce the numbers
in docs/, built on the library and never imported by it.

- `validation`: the flow-solver validation cases behind ``gustctrl validate`` (docs/validation.md).
- `responses`: recorded open-loop responses of a plant (disk-cached), the data of the fit.
- `linear_fit`: the linear model's coefficients fitted to the IBPM plant (docs/linear.md).
- `linear_compare`: where linear superposition holds against the IBPM plant, and the
  P-loop stability boundary checked on a plant (``gustctrl linear compare``).

The library layers (flow up to deploy) must not import this package; the CLI, the top
layer, imports it inside its command functions. The import contract in pyproject.toml
(``[tool.importlinter]``) enforces both.
"""

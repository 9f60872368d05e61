"""gustctrl: learned and classical lift controllers for a pitching plate in vortex gusts.

Layers, bottom up:

- `gustctrl.flow`: the 2-D immersed-boundary projection flow solver (lattice Green's
  function, integrating-factor half-explicit Runge-Kutta, body-fixed frame).
- `gustctrl.plant`: the solver and the linear (Theodorsen/Wagner/Kussner) models as
  discrete-time plants behind one interface.
- `gustctrl.gusts`: the Gaussian body-force gusts of the paper and their samplers.
"""

__version__ = "0.1.0"

"""The plants a controller closes the loop on, one concept a module.

- `base`: the `Plant` interface, `Measurement`, the batch interface (`PlantBatch`,
  `PlantList`) and the checks a trained policy makes of the plant it is bound to;
- `observation`: the observation contract (vector layout, extras, window, the plant record
  a policy keeps, feature table);
- `ibpm`, `ibpm_config`: the viscous IBPM plant (single and batched) and its settings;
- `linear`: the state-space plate models as a plant;
- `decomposition`: the lift split into added-mass, gust and circulatory parts;
- `factory`: plants by kind name (`make_plant`, `make_plant_batch`).

Importing this package loads none of its modules (the IBPM plant brings torch).
"""

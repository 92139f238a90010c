"""The seed-stream tags of the jobs: each generator is ``default_rng([seed, TAG, ...])`` with a tag named here.

The values are the ones the jobs have always used, so every result stays as it was. A tag only
separates streams drawn from the same root ``seed``; two tags with the same value draw the same
numbers, and that is intended in one place only:

- :data:`TABULAR_DATA` is the sampled demonstrator data of the tabular bounds stage
  (:func:`causalnav.experiments.bounds_stage.compute_bounds`: ``tables``, ``reproduce``, ``sweep``)
  and of the floor study's tabular inputs. These are meant to coincide: the floor study bounds the
  very data that ``reproduce`` bounds.
- :data:`MC_LIFT` (the simulator run's Monte Carlo lifted model) has the same value as
  :data:`TABULAR_DATA`. The two never feed one computation, so nothing depends on that.
- :data:`COLLECT` (``causalnav collect``, tabular or MuJoCo source) has the same value as
  :data:`SIM_DEMO` (the demonstrator stage of ``causalnav run``). Nothing depends on that either.
  ``collect --source mujoco`` plans its demonstrator on the tabular model, and ``run`` plans on
  the lifted one, so the two datasets differ even though they use the same generator: ``collect``
  does not reproduce ``run``'s ``dataset.csv``.

Streams that carry more words: ``datasize`` draws ``[seed, DATASIZE, n, repeat]`` (``[seed, DATASIZE_SUBSET, n, repeat]``
for subsets of a user's dataset).
``reproduce``'s recorded demonstrator episodes draw ``[seed, crc32(key), RECORDING]``. A
learner trial draws ``[seed, crc32(key), trial]`` (its environment) and ``[seed, crc32(key), method,
trial]`` (its agent), with :data:`TUNE` appended for a tuning trial
(:meth:`causalnav.experiments.trials.TrialSpec.seeds`). A comparison's bootstrap
draws ``[seed, BOOTSTRAP, crc32(key), ...]``.
"""

from __future__ import annotations

import zlib

TABULAR_DATA = 1
"""The tabular bounds stage's sampled demonstrator data (and the floor study's tabular inputs)."""
COLLECT = 2
"""``causalnav collect``: the demonstrator's dataset, from the tabular model or the simulator."""
MC_LIFT = 1
"""``causalnav run`` stage 1: the Monte Carlo lifted model's rollouts."""
SIM_DEMO = 2
"""``causalnav run`` stage 2: the demonstrator in the simulator (``dataset.csv``)."""
SIM_RECORDING = 3
"""``causalnav run``: demonstrator episodes drawn afresh for the Rerun recording (shown, never learnt from)."""
DATASIZE = 7
"""``causalnav datasize``: the datasets of each size and repeat."""
DATASIZE_SUBSET = 8
"""``causalnav datasize --dataset``: the random subsets of the user's records, per size and repeat."""
RECORDING = zlib.crc32(b"recording")
"""``causalnav reproduce``: the demonstrator episodes drawn for the recordings (shown, never learnt from)."""
MEASURE, TUNE = 0, 1
"""Trial purposes: hyperparameters are screened on seeds the measurement never uses, so the choice is not fitted to the
measured trials' noise (:data:`TUNE` is appended to a tuning trial's seed words; :data:`MEASURE` appends nothing)."""
BOOTSTRAP = 0xB007
"""The bootstrap of a paired comparison (:func:`causalnav.experiments.scoring.comparison_rng`)."""

"""Rerun recordings (``.rrd``) of runs, laid out so that a reviewer can read them the moment they open.

rerun is imported inside the functions only. The default blueprint opens on the
``episode`` timeline (the learners' episodes), at its end; every panel has content there
(rerun queries every view on the one active timeline, so what is not on ``episode`` is
static or sits under a static still):

- *Demonstrator's paths*: the arena and a few of the demonstrator's episodes (static),
  each step coloured by the hidden context it was taken under, so that the confounding
  shows: the route depends on a context the data do not hold. In a simulator run the
  robot also moves along those paths on the ``sim_time`` timeline (simulated seconds, the
  episodes one after another, each chosen so that every context appears).
- *Top-down camera* (simulator runs): MuJoCo frames of those episodes at
  :data:`CAMERA_FPS` frames per simulated second on ``sim_time`` (JPEG), over a static
  still of the first episode's last frame.
- *The hidden context*: a text panel: the contexts, their prior and colour, what they
  change, where the drawn episodes ended under each; ``context/u`` and ``context/log``
  hold it per macro-step on ``sim_time``.
- *Causal bounds*: per cell ``V_hi`` over ``V_lo`` as labels, coloured by the width, with
  a colour bar; per cell and action the width of ``[Q_lo, Q_hi]``, actions the bounds rule
  out (``Q_hi(s, a) < max_b Q_lo(s, b)``) dark, vacuous intervals (a cell the data never
  reached) pink, off the colour scale.
- *Greedy policies*: per learner, the majority greedy action over trials in every cell as
  arrows on ``episode`` (snapshots kept by ``train(policy_every=...)``); coloured: an
  optimal action under ``Q*``, grey: not; longer: more trials agree.
- *Curves*: mean ``V_hat(s0)`` over trials per episode for each pair of learners, with
  ``V*(s0)`` and the value bounds at ``s0``, and the greedy policies' true values. Each
  panel's y-range holds the reference lines and the curves' settled parts (see
  :func:`readable_range`), so an optimistic start (UCB-Q's is about ``r_max / (1 - gamma)``)
  does not flatten the rest; a clipped curve says so in the panel title and its legend.

Entities: ``arena/floor`` (image), ``arena/goals/<name>``, ``arena/start``, ``arena/wind``,
``demonstrator/<context>``, ``legend/context/**``, ``bounds/value/**``, ``bounds/q/**``,
``context/about`` (all static); ``policy/<method>``, ``curves/<pair>/<line>``,
``policy_value/<line>`` (``episode``); in simulator runs ``arena/robot``, ``camera/replay``,
``context/u``, ``context/log`` (``sim_time``) and ``camera/still`` (static).

Live viewing: :class:`LiveViewing` makes a recording also go to a running viewer
(connect mode) or to a web viewer this process serves (serve mode) while it is written;
the file is always written (atomically, when the recording closes).

Modules, one per part of a recording (each imports only those listed above it):

- :mod:`~causalnav.experiments.recording.style`: the colours, names and coordinates every panel shares.
- :mod:`~causalnav.experiments.recording.layout`: the default blueprint as data (:class:`Panel`, :class:`Split`) and in rerun.
- :mod:`~causalnav.experiments.recording.sinks`: the ``.rrd`` written atomically, and live viewing.
- :mod:`~causalnav.experiments.recording.scene`: the static scene: arena, demonstrator's paths, causal bounds.
- :mod:`~causalnav.experiments.recording.learners`: greedy policies and curves on ``episode``.
- :mod:`~causalnav.experiments.recording.context_panel`: the hidden-context panel's text.
- :mod:`~causalnav.experiments.recording.progress`: the ``progress-<key>`` stream while a job runs.
- :mod:`~causalnav.experiments.recording.runs`: :func:`record_tabular_run` and :func:`record_sim_run`, which put them together.

The names below are the package's public face; import them from here.
"""

from causalnav.experiments.recording.layout import Panel, Split, blueprint, panel_rects, panels, recording_layout
from causalnav.experiments.recording.learners import PAIRS, readable_range
from causalnav.experiments.recording.progress import LiveProgress, progress_hook, sim_progress, streamed_trials, tabular_progress
from causalnav.experiments.recording.runs import CAMERA_FPS, layout_for, record_sim_run, record_tabular_run
from causalnav.experiments.recording.scene import TABULAR_DEMO_EPISODES, Demonstrations, tabular_demonstrations
from causalnav.experiments.recording.sinks import LiveViewing, open_recording, rerun_cli, serve_web_viewer, stop_serving
from causalnav.experiments.recording.style import CONTEXT_COLOURS, METHOD_COLOURS, METHOD_NAMES, context_colour

__all__ = [
    "CAMERA_FPS", "CONTEXT_COLOURS", "METHOD_COLOURS", "METHOD_NAMES", "PAIRS", "TABULAR_DEMO_EPISODES",
    "context_colour", "Panel", "Split", "panel_rects", "panels", "blueprint", "recording_layout",
    "LiveViewing", "rerun_cli", "serve_web_viewer", "stop_serving", "open_recording",
    "LiveProgress", "tabular_progress", "sim_progress", "streamed_trials", "progress_hook",
    "Demonstrations", "tabular_demonstrations", "readable_range", "layout_for", "record_tabular_run", "record_sim_run",
]

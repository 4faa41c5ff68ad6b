"""cProfile of one pipeline run with in-loop FDIR, the 30 functions with the most own time.

    python benchmarks/studies/prof_fdi.py

A study (not maintained, no tests): ``runner.run`` of ``paper-input-fault`` (100 s) with
``[fdir] enabled``, once to warm up (imports, the kernels' cache), then once profiled.

It showed (with ``benchmarks/studies/onboard_glue.py`` and a line profile): the residual step's
own Python glue (the calls around the GENISA, pose and parallel-model kernels, the saturation
and stiction estimates, the stiction's difference band integrated by the generic
``saturation.step_stages`` in CPython on a third of the ticks), ``held_at``'s array views
(about six calls a tick from FDIR) and the tick's copies of its lists. Decided: the usual
tick's arithmetic in one compiled call (``analytic_model.onboard.kernel.fdi_tick``), the held
flags as a list, the lists handed over uncopied (``OnboardFDI.take``); docs/performance.md,
"Where a tick of the pipeline with FDIR goes". Under cProfile a numba call's time is its
caller's or shown under the kernel's Python name; read the kernels' cost off
``onboard_glue.py``, not here.
"""

import cProfile
import dataclasses
import pstats

from mujoco_rover import runner, scenario as sc

s = dataclasses.replace(sc.bundled("paper-input-fault"), fdir=True)
runner.run(s)
pr = cProfile.Profile()
pr.enable()
runner.run(s)
pr.disable()
pstats.Stats(pr).sort_stats("tottime").print_stats(30)

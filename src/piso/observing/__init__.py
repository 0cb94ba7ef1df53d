"""The observing block, step by step (paper flowchart step 8).

A block is made in four steps, each in its own module, and the steps are driven by
:func:`piso.schedule.schedule_plan`:

1. **order** the pointings (:mod:`piso.ordering`: earliest-setting start, nearest
   neighbour + local search, setting times as hard deadlines);
2. **insert calibrators** (:mod:`piso.calibrators.schedule`: targets grouped around their
   phase calibrator, visits at most one cycle apart, flux/bandpass scans);
3. **time** every scan (:mod:`piso.observing.timeline`: slews, waits, set-up, az/el on
   the real sky) into one list of :class:`~piso.observing.scans.Scan`;
4. **cut** whole pointings when the block overruns (:mod:`piso.observing.cut`: the
   pointings of least probability per second of block they use), then order and time
   again.

:class:`~piso.observing.scans.Scan` is the one timeline model: the plan files, the
telescope exports, the console report and the plots all read it.

This package imports nothing at import time, so any module may import its parts.
"""

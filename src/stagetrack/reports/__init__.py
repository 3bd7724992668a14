"""Result tables and plots of a benchmark run.

``results.csv`` (:func:`summarise`) is the stable summary format. One row per task, condition and
method; scores are per-trial :func:`stagetrack.metrics.trial_metrics`, first averaged over the test
trials (and noise seeds) of each split seed, then over the split seeds. Columns, in this order:

==================  =====================================================================
``task``            task name, e.g. ``lack_side_table``
``dataset``         ``ha4m``, ``ikea_asm``, or ``synthetic-…`` for generated trials
``condition``       the input: a noise level (``"0.0"``, ``"0.3"``) or a recognizer name
``noise``           the noise level as a number; empty for recognizer input
``method``          tracker name (:data:`stagetrack.trackers.TRACKERS`)
``online``          ``False`` for reference decoders that look at the whole trial
``acc``, ``f1``     frame accuracy and macro F1 over steps (%)
``edit``            segmental edit score (%)
``f1_10`` …         segmental F1 at IoU 0.10, 0.25, 0.50 (%): ``f1_10``, ``f1_25``, ``f1_50``
``delay_s``         mean delay of the detected step starts (s); trials with none detected
                    are left out of the mean
``detected``        percent of true step starts detected
``backward_jumps``  frames per trial at which the estimate goes back to an earlier step
``<metric>_std``    for each metric above, in the same order: sample std over split seeds;
                    empty when there is a single split seed
``n_trials``        test trials per split seed
``n_splits``        number of split seeds
==================  =====================================================================

Rows are ordered by task, then noise level (recognizer conditions last), then condition, then
method in the order the methods first appear in the per-trial results.
"""

from stagetrack.reports.plots import confusion_figure, example_trial_figure, f1_vs_noise_figure, save_figure
from stagetrack.reports.tables import (
    METRICS,
    SUMMARY_COLUMNS,
    paper_table,
    paper_table_frame,
    segment_table,
    summarise,
)

__all__ = [
    "METRICS",
    "SUMMARY_COLUMNS",
    "confusion_figure",
    "example_trial_figure",
    "f1_vs_noise_figure",
    "paper_table",
    "paper_table_frame",
    "save_figure",
    "segment_table",
    "summarise",
]

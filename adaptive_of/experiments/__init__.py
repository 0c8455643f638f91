"""Experiments over designs: baselines compared, Monte Carlo campaigns, tuning, benchmarks.

The interface other packages import (``from adaptive_of.experiments import NAME``; the architecture test forbids
reaching into a module from outside):

- ``Bench``: Every measurement of ``adaptive-of bench``, in the order ``--json`` writes them.
- ``bench``: Every measurement of ``adaptive-of bench`` (about a minute on 2 cores).
- ``campaign_text``: The campaign's few lines for a terminal.
- ``CampaignSpec``: What a campaign runs.
- ``compare``: Run the design and its class's baselines (same plant, encoder, DAC, reference) for ``t_end`` s.
- ``parse_vary``: ``KEY=P%`` (or ``KEY=P``, percent too) -> ``(KEY, P)``.
- ``run_campaign``: Run a Monte Carlo campaign on Dask and compute its summary and files.
- ``table``: The README table.
- ``tune``: Search the design numbers of a spec to meet its requirements on the quantised C loop.
- ``TuneSpec``: What a tuning searches.
- ``tuning_text``: The tuning's few lines for a terminal: the numbers and each requirement before and after.
"""

# --- the interface: each name imported from its module on first use (PEP 562), so importing the package
# costs nothing and no import cycle can form through it; not cached, so a test's monkeypatch is seen
_LAZY = {
    "Bench": "benchmarks",
    "CampaignSpec": "montecarlo",
    "TuneSpec": "tuning",
    "bench": "benchmarks",
    "campaign_text": "montecarlo:text",
    "compare": "comparison",
    "parse_vary": "montecarlo",
    "run_campaign": "montecarlo",
    "table": "benchmarks",
    "tune": "tuning",
    "tuning_text": "tuning:text",
}


from ..core import lazy_names  # noqa: E402 - after the table it serves

__getattr__, __dir__ = lazy_names(__name__, _LAZY, globals())


__all__ = [
    "Bench",
    "CampaignSpec",
    "TuneSpec",
    "bench",
    "campaign_text",
    "compare",
    "parse_vary",
    "run_campaign",
    "table",
    "tune",
    "tuning_text",
]

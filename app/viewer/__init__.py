"""``anticipate view``: a run as one self-contained HTML page (scene, tree, blackboard, events over time).

- :mod:`.data`: a run directory as a JSON-ready timeline (the tick recording through
  :mod:`anticipate.app.replay`, the scene through :mod:`.scene`);
- :mod:`.scene`, :mod:`.shapes`: ``run.mcap`` sampled into the streams the page draws;
- :mod:`.page`: the HTML file (the timeline and the ``assets/`` inlined: no network);
- :mod:`.browser`: headless Chromium for a picture of the page.
"""

"""The frozen benchmark suite: build it once (:mod:`~evoplan_cli.suite.frozen`), score any policy on it
(:mod:`~evoplan_cli.suite.score`), one task per transfer (:mod:`~evoplan_cli.suite.executor`)."""

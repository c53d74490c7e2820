"""The learning stage (paper III-B, III-D): an LSTM-Q policy trained on simulated RRT transfers.

``evoplan_cli.learning.train.train(cell, run_dir)`` runs it (``evoplan train``);
``evoplan_cli.learning.policy.LearnedPolicy.load(run_dir)`` reads the result for the evaluation.
Modules: ``transfers`` (the cached RRT pool), ``preview`` (the optional plan preview), ``env``
(episodes, rewards, lock-step environments), ``agent`` (Q-network, replay, loss), ``train``,
``policy``. Nothing is imported here, so simulation worker processes do not load torch.
"""

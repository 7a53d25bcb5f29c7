"""Training the learned safety monitor: SAC on the discounted safety Bellman equation.

``config`` holds the hyperparameters, ``phases`` the paper's warmup and initialization phases,
``buffer`` the replay buffer, ``sac`` the learner and the training loop, ``checkpoint`` the
checkpoint files, ``logs`` the CSV log and HTML report, ``evaluate`` the monitor evaluation.
"""

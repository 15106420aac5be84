"""Figures and tables read from finished runs: the value figure, the instruments, rendered frames, plots.

May import every layer below it (distributed for checkpoint names, the model, the sim) and MLflow to read a
run's store; never the experiment layer that writes runs."""

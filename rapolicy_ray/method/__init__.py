"""The paper's method in tensors: the losses of SPEC §4 (one pure function per equation), the chunk critic,
flow matching on the actor, the learning instruments.

Imports the model and torch; never Ray, MLflow or the simulator."""

"""What a policy does with a robot outside online learning: record demos, pretrain the encoder, SFT,
evaluate, seed a replay from offline demos.

Imports the model, the sim, the demos and the method's losses; never Ray or MLflow."""

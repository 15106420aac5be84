"""The model: the frozen encoder (state or vision + language), the one-step flow actor, the Policy that
bundles them and its checkpoint format (the VLAPolicy seam).

Imports torch and core only: no simulator, Ray or MLflow."""

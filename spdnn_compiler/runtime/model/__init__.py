"""The model floor, under both training and inference: which model (plan), how it is built and
loaded (spec, model file, checkpoint, shipped name), the checkpoint and init formats and their
safe reader, device and precision choice, the settings and their enums."""

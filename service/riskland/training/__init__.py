"""Training: datasets and their label encodings, training, self-supervised pretraining,
pseudo-labels and segmentation scores. It builds on the emulator (synthetic scenes, the scene
camera) and on perception; flight imports none of it."""

"""Training: datasets and their label encodings, training, self-supervised pretraining,
pseudo-labels and segmentation scores. It may import the foundations, `perception/` and
`emulation/` (synthetic scenes, the scene camera); flight imports none of it."""

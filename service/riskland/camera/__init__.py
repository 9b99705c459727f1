"""Camera sources. The scene camera renders views of an emulated scene."""

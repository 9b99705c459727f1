"""The risk pipeline: memory, expansion, selection, stabilizer. numpy + OpenCV, no torch, no I/O.
It may import the foundations only."""

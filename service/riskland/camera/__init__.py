"""The daemon's frame sources: where flight frames come from. Emulation renders its own views."""

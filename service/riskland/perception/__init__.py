"""Perception: class set, class→risk tables and segmenters."""

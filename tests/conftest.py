import os

from hypothesis import HealthCheck, settings

# Shared CI machines are slow and noisy: no per-example deadline, and a fixed seed in CI so a
# failure there can be replayed.
settings.register_profile("default", deadline=None, suppress_health_check=[HealthCheck.too_slow])
settings.register_profile("ci", parent=settings.get_profile("default"), derandomize=True)
settings.load_profile("ci" if os.environ.get("CI") else "default")

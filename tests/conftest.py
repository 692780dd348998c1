"""Test-suite configuration.

Under CI (``CI`` set), Hypothesis runs derandomized: the same examples on every run, so that a
submission's result does not depend on the draw. Locally it keeps exploring new examples (and
its example database replays any failure it found).
"""

import os

from hypothesis import settings

settings.register_profile("ci", derandomize=True, deadline=None, print_blob=True)
if os.environ.get("CI"):
    settings.load_profile("ci")

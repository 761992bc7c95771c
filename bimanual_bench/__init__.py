"""bimanual-bench: a benchmark for bimanual action recognition from scene graphs.

The KIT Bimanual Actions dataset (real, from a KIT folder, or simulated) as scene graphs per frame, fixed
leave-one-subject-out splits, and one official scorer. See the README for the commands.
"""

from __future__ import annotations

__version__ = "0.1.0"

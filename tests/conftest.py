"""Test configuration: headless SDL and single-threaded torch (docs/dependencies.md).

Without a display, SDL would load its offscreen (Mesa/LLVM) driver when Gymnasium's
``check_env`` opens the 'human' render mode; importing torch's dynamo afterwards segfaults.
The dummy driver avoids it, and must be set before pygame is imported.
"""

from __future__ import annotations

import os

os.environ["SDL_VIDEODRIVER"] = "dummy"
os.environ.setdefault("SDL_AUDIODRIVER", "dummy")
os.environ.setdefault("PYGAME_HIDE_SUPPORT_PROMPT", "1")

try:  # torch's default 2 threads collapse under load (docs/dependencies.md#torch)
    import torch

    torch.set_num_threads(1)
except ImportError:  # pragma: no cover
    pass

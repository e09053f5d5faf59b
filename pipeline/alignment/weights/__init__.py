"""The built-in behaviour recogniser's weights, made by our own code (recipe in the README). Where they are is
known without loading the network's code, so the control plane and the stage contract name them without torch."""

from pathlib import Path

DEFAULT_RECOGNISER = Path(__file__).parent / "behaviour_recogniser.pt"

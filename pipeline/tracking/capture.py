"""One CUDA graph for a whole env step: torch's tensor work and warp's physics captured together.

A step is ~1,000 small kernels (physics, rewards, observations, resets); launched one by one from
Python they cost far more than the arithmetic. Captured once and replayed, they cost one launch.
What is captured must work on persistent buffers in place and never wait on the GPU (no ``.item()``,
no boolean indexing, no ``nonzero``); the env and its sampler are written that way, so the same
function runs eagerly on the CPU, and on the GPU if capture is off or fails.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Generic, TypeVar

import torch
import warp as wp

T = TypeVar("T")


class CapturedStep(Generic[T]):
    """Calls ``fn`` eagerly for its first ``warmup`` calls (kernels compile, allocators settle), then
    captures it into one CUDA graph and replays that graph on every later call. A replay returns the
    tensors the capture produced, rewritten in place each time: copy what must outlive the next call.
    ``generators`` are the torch generators ``fn`` draws from (their state advances with each replay).
    """

    def __init__(
        self,
        fn: Callable[[], T],
        device: torch.device,
        generators: tuple[torch.Generator, ...] = (),
        enabled: bool = True,
        warmup: int = 3,
    ):
        self.fn, self.device, self.generators = fn, device, generators
        self.enabled = enabled and device.type == "cuda"
        self.warmup = warmup
        self._calls = 0
        self._graph: torch.cuda.CUDAGraph | None = None
        self._outputs: T | None = None
        self._warp_capture = None  # kept alive: it owns the physics' conditional nodes

    @property
    def captured(self) -> bool:
        return self._graph is not None

    def __call__(self) -> T:
        if self._graph is not None:
            self._graph.replay()
            return self._outputs
        self._calls += 1
        if not self.enabled or self._calls <= self.warmup:
            return self.fn()
        # A failed capture leaves a registered generator in capture mode: keep its state to put back.
        saved = [g.clone_state() for g in self.generators]
        try:
            self._capture()
        except RuntimeError as exc:  # still correct without the graph, only slower
            warnings.warn(f"CUDA graph capture of the env step failed ({exc}); stepping eagerly",
                          RuntimeWarning, stacklevel=2)  # fmt: skip
            for g, state in zip(self.generators, saved, strict=True):
                g.graphsafe_set_state(state)
            self.enabled, self._graph = False, None
            return self.fn()
        self._graph.replay()  # capturing records the step without running it
        return self._outputs

    def _capture(self) -> None:
        torch.cuda.synchronize(self.device)
        graph = torch.cuda.CUDAGraph()
        if self.generators and not hasattr(graph, "register_generator_state"):
            raise RuntimeError("this torch cannot capture draws from a generator of one's own")
        for generator in self.generators:
            graph.register_generator_state(generator)
        stream = torch.cuda.Stream(self.device)
        # Wrapped once, before capturing (registering a stream with warp is no work to capture). This one
        # object is where warp records the open capture; the sim launches on it (``TrackingSim._torch_stream``).
        wp_stream = wp.stream_from_torch(stream)
        with torch.cuda.graph(graph, stream=stream):
            # warp joins torch's capture, which torch opens in global mode.
            mode = {"capture_mode": wp.CaptureMode.GLOBAL} if hasattr(wp, "CaptureMode") else {}
            # sync_enter=False: a wait on warp's previous stream would tie the capture to uncaptured work.
            with (
                wp.ScopedStream(wp_stream, sync_enter=False),
                wp.ScopedCapture(stream=wp_stream, external=True, **mode) as capture,
            ):
                outputs = self.fn()
        self._graph, self._outputs, self._warp_capture = graph, outputs, capture

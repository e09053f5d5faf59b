"""The built-in universal tracker's weights (``config.UNIVERSAL_WEIGHTS``): trained by
pipeline.tracking.universal on its own choreographed corpus (recipe in the README, "Tracking"), float16 on disk;
a package so that an installed unimo carries them."""

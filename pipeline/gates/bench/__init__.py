"""The gate benchmark: a labelled corpus of known defects, judged by every gate (``unimo gates bench``)."""

"""Running the pipeline: the cached stage graph (``stages``) and the comparison with the committed
reference (``compare``). Imports every layer below; only ``pipeline.cli`` sits above."""

"""The runtime: data (``data/``), training, evaluation, prediction, export, benchmarks and
studies of emitted models. This side may import torch; the compiler never imports it."""

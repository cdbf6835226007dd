"""The runtime: data, training and evaluation of emitted models. This side may import torch."""

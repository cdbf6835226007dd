"""spdnn_compiler: merge candidate networks written in the SPDNN paper's labels into one model.

The compiler pipeline is spec -> ir -> contract -> shapes -> emit (and render); none of it imports
torch. The training/evaluation runtime lives in :mod:`spdnn_compiler.runtime`.
"""

__version__ = "0.1.0"

"""Bounds of the data commands' numeric options, without heavy imports (the CLI loads them).

Every numeric input has a bound so that a typo or a hostile script fails at once with a usage
message, not after filling the memory or deep inside NumPy.
"""

MAX_COUNT = 1_000_000  # samples per synth folder: the manifest lists every name (~16 MB)
MIN_SIZE = (16, 32)  # (H, W) of a synth render
MAX_SIZE = (1024, 2048)  # 2 megapixels, above KITTI's 375x1242; the sensor-noise bank holds 4M
MAX_SEED = 2**63 - 1
MAX_DISP = 1024  # SGBM disparity range; KITTI needs up to 256
# Versions of the synthesiser that ``data synth`` can still render (docs/data.md, "Seeds and
# streams"), oldest first; the last is what a new folder gets.
SYNTH_VERSIONS = (2, 3, 4)

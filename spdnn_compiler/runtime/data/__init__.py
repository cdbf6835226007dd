"""Data side of the runtime: synthetic KITTI-like scenes, KITTI readers, stereo targets, Dataset.

Nothing heavy is imported here so that ``spdnnc`` can load the CLI group without numpy or torch;
import the submodules (``scene``, ``kitti``, ``stereo``, ``dataset`` ...) directly.
"""

"""``python -m spdnn_compiler`` is ``spdnnc``: ``torchrun -m spdnn_compiler train ...`` works."""

from .cli import main

if __name__ == "__main__":
    main(prog_name="spdnnc")
